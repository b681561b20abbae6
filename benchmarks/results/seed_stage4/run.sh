#!/usr/bin/env bash
# More training seeds of the shipped checkpoints' fourth world-model stage (issue 19 asks for >= 2 training seeds):
# the same stage as world_model_push_stage_cpu.sh (the same three-stage starts, data, 700 steps and flags) with another
# --seed: the monolithic model's seed 1 and the composed model's seed 2 (its seed 1 was run in session 23:
# benchmarks/results/wm_push/full_eval_push_motion10_stage_seed1.json). Then the same full evaluation as the shipped
# rows (3 episodes per instruction, seeds from 1000, the shipped closed loop), one model per core. The first three
# stages and the inverse dynamics are not re-seeded: this measures the spread of the stage that the two shipped
# checkpoints differ in last, not of the whole 2.5 h recipe.
# Usage: bash benchmarks/results/seed_stage4/run.sh   (about 55 min: demos 7 min, the two stages one after the other
#   (session 26 ran them at once, one per core, as the two world_model_cpu.sh calls the stage script makes), evaluations)
set -euo pipefail
cd "$(dirname "$0")/../../.."
SEED=1 METHODS=monolithic bash benchmarks/recipes/world_model_push_stage_cpu.sh
SEED=2 METHODS=composed bash benchmarks/recipes/world_model_push_stage_cpu.sh
LOOP="--policy.track_plan=true --policy.replan_every=32 --policy.plan_lookahead=7"
# shellcheck disable=SC2086  # LOOP is a list of flags
RESULTS=benchmarks/results/seed_stage4 taskset -c 0 bash benchmarks/recipes/full_eval_cpu.sh \
  outputs/wm_push_motion10_s2/train/checkpoints/000700/pretrained_model composed_stage4_seed2 3 $LOOP &
# shellcheck disable=SC2086
RESULTS=benchmarks/results/seed_stage4 taskset -c 1 bash benchmarks/recipes/full_eval_cpu.sh \
  outputs/wm_push_motion10_m_s1/train/checkpoints/000700/pretrained_model monolithic_stage4_seed1 3 $LOOP &
wait
