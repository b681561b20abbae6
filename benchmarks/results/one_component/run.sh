#!/usr/bin/env bash
# One component per training clip (--policy.max_training_components=1, not in the paper) against the paper's hybrid
# objective, in the shipped composed checkpoint's fourth world-model stage, at equal wall clock and equal data:
#   the same start (outputs/wm_start), demonstrations (outputs/detour_push) and flags as world_model_push_stage_cpu.sh,
#   925 steps instead of 700, because one pass per clip makes a step 1.32x faster (0.49 against 0.65 s at batch 16,
#   one thread, interleaved in one process: bench_world_model_throughput.py's latent_stage4 rows). Seeds 0 and 1, one
#   per core. Then, for each, the shipped rows' full evaluation (every instruction, 3 episodes, seeds from 1000, the
#   shipped loop) and first-plan alignment on both sets; and the hybrid stage's seeds 1 and 2 (seed_stage4/run.sh)
#   get the same alignment, so that both objectives are compared over seeds.
# Needs the outputs of world_model_push_stage_cpu.sh (the start and the demonstrations). ~40 min on two cores.
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/one_component
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
if [ "${TRAIN:-1}" = 1 ]; then
  for s in 0 1; do
    # shellcheck disable=SC2086  # STAGE4_FLAGS is a list of flags
    FROM=outputs/wm_start DATA=outputs/detour_push/data taskset -c "$s" bash benchmarks/recipes/world_model_cpu.sh \
      "outputs/wm_one_s$s" 925 compositional "$s" 925 $STAGE4_FLAGS --policy.grounding_shared=true \
      --policy.max_training_components=1 > "outputs/wm_one_s$s.log" 2>&1 &
  done
  wait
fi
align() {  # CORE CHECKPOINT NAME
  for set in test_unseen test_seen; do
    taskset -c "$1" $BIN/python benchmarks/tabletop_plan_alignment.py --checkpoint "$2" --instructions $set \
      --episodes-per-instruction 3 --seed 1000 --out "$R/plan_alignment_${3}_$set.json"
  done
}
ckpt() { echo "outputs/$1/train/checkpoints/$2/pretrained_model"; }
# shellcheck disable=SC2086  # SHIPPED_LOOP is a list of flags
{ align 0 "$(ckpt wm_one_s0 000925)" one_component_seed0
  RESULTS=$R taskset -c 0 bash benchmarks/recipes/full_eval_cpu.sh "$(ckpt wm_one_s0 000925)" one_component_seed0 3 $SHIPPED_LOOP
  align 0 "$(ckpt wm_push_motion10_s1 000700)" hybrid_seed1; } &
# shellcheck disable=SC2086
{ align 1 "$(ckpt wm_one_s1 000925)" one_component_seed1
  RESULTS=$R taskset -c 1 bash benchmarks/recipes/full_eval_cpu.sh "$(ckpt wm_one_s1 000925)" one_component_seed1 3 $SHIPPED_LOOP
  align 1 "$(ckpt wm_push_motion10_s2 000700)" hybrid_seed2; } &
wait
$BIN/python $R/summary.py
