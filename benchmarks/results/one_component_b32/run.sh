#!/usr/bin/env bash
# The one-component fourth stage (--policy.max_training_components=1, not in the paper) at batch 32 instead of 16, for
# the throughput target (session 29): at batch 32 a clip costs 7 % less CPU time (bench_world_model_throughput.py's
# latent_stage4_one_component_b32 row). At equal wall clock and equal data against one_component/run.sh's batch-16
# stage: the same start (outputs/wm_start), demonstrations (outputs/detour_push/data) and flags, 490 steps (683 and
# 686 s, two seeds side by side, one per core; the batch-16 stage took 696 and 702 s for 925 steps). Then first-plan
# alignment on both sets (every instruction, 3 episodes, seeds from 1000) -> plan_alignment_b32_seed<S>_<set>.json,
# and, with PAIRED=1, the closed loop read paired against the shipped composed checkpoint (the checkpoint's copy
# gets the shipped loop and the gripper prior) -> paired_b32_seed<S>_<set>.json.
# Needs the outputs of world_model_push_stage_cpu.sh (the start and the demonstrations). ~15 min on two cores.
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/one_component_b32
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
ckpt() { echo "outputs/wm_one_b32_s$1/train/checkpoints/000490/pretrained_model"; }
if [ "${TRAIN:-1}" = 1 ]; then
  for s in 0 1; do
    # shellcheck disable=SC2086  # STAGE4_FLAGS is a list of flags
    FROM=outputs/wm_start DATA=outputs/detour_push/data taskset -c "$s" bash benchmarks/recipes/world_model_cpu.sh \
      "outputs/wm_one_b32_s$s" 490 compositional "$s" 490 $STAGE4_FLAGS --policy.grounding_shared=true \
      --policy.max_training_components=1 --batch_size=32 > "outputs/wm_one_b32_s$s.log" 2>&1 &
  done
  wait
fi
for s in 0 1; do
  for set in test_unseen test_seen; do
    taskset -c "$s" $BIN/python benchmarks/tabletop_plan_alignment.py --checkpoint "$(ckpt "$s")" --instructions $set \
      --episodes-per-instruction 3 --seed 1000 --out "$R/plan_alignment_b32_seed${s}_$set.json"
  done &
done
wait
if [ "${PAIRED:-0}" = 1 ]; then
  for s in 0 1; do
    copy=outputs/gp/one_b32_s$s
    rm -rf "$copy" && cp -r "$(ckpt "$s")" "$copy"
    # the shipped composed checkpoint's loop (SHIPPED_LOOP) and gripper prior, on the copy's config
    held=$($BIN/python -c "import json; print(json.dumps(json.load(open('checkpoints/robodreamer_tabletop_cpu/config.json'))['held_gripper']))")
    ship_loop "$copy"
    $BIN/python benchmarks/recipes/checkpoint_files.py "$copy" --set "held_gripper=$held"
    core=0
    for set in test_seen test_unseen; do
      taskset -c $core $BIN/python benchmarks/tabletop_paired_loop.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
        --checkpoint-b "$copy" --instructions $set --episodes-per-instruction 3 --seed 1000 \
        --out "$R/paired_b32_seed${s}_$set.json" > "outputs/paired_b32_s${s}_$set.log" 2>&1 &
      core=$((1 - core))
    done
    wait
  done
fi
