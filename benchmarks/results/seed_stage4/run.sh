#!/usr/bin/env bash
# More training seeds of the shipped checkpoints' fourth world-model stage (issue 19 asks for >= 2 training seeds):
# the same stage as world_model_push_stage_cpu.sh (the same three-stage starts, data, 700 steps and flags) with another
# --seed: the monolithic model's seeds 1 and 2 and the composed model's seed 2 (its seed 1 was run in session 23:
# benchmarks/results/wm_push/full_eval_push_motion10_stage_seed1.json). Then the same full evaluation as the shipped
# rows (3 episodes per instruction, seeds from 1000, the shipped closed loop), and test_unseen again with seeds from
# 2000, one model per core. The first three stages and the inverse dynamics are not re-seeded: this measures the
# spread of the stage that the two shipped checkpoints differ in last, not of the whole 2.5 h recipe.
# Usage: bash benchmarks/results/seed_stage4/run.sh   (about 80 min; session 26 ran the same stages and evaluations
#   as the world_model_cpu.sh and full_eval_cpu.sh calls below make them, one per core at a time)
set -euo pipefail
cd "$(dirname "$0")/../../.."
SEED=1 METHODS=monolithic bash benchmarks/recipes/world_model_push_stage_cpu.sh
SEED=2 bash benchmarks/recipes/world_model_push_stage_cpu.sh   # composed on core 0, monolithic on core 1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
LOOP=$SHIPPED_LOOP
ev() {  # CORE CHECKPOINT NAME [ENV...]: the full evaluation of one checkpoint on one core
  env RESULTS=benchmarks/results/seed_stage4 "${@:4}" taskset -c "$1" bash benchmarks/recipes/full_eval_cpu.sh \
    "outputs/$2/train/checkpoints/000700/pretrained_model" "$3" 3 $LOOP
}
# shellcheck disable=SC2086  # LOOP is a list of flags
{ ev 0 wm_push_motion10_s2 composed_stage4_seed2
  ev 0 wm_push_motion10_s2 composed_stage4_seed2_unseen_seed2000 SEED=2000 SETS=test_unseen
  ev 0 wm_push_motion10_m_s1 monolithic_stage4_seed1_unseen_seed2000 SEED=2000 SETS=test_unseen; } &
{ ev 1 wm_push_motion10_m_s1 monolithic_stage4_seed1
  ev 1 wm_push_motion10_m_s2 monolithic_stage4_seed2
  ev 1 wm_push_motion10_m_s2 monolithic_stage4_seed2_unseen_seed2000 SEED=2000 SETS=test_unseen; } &
wait
