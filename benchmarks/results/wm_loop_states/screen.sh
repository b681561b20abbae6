#!/usr/bin/env bash
# The world-model stage on the loop's own states (benchmarks/recipes/world_model_loop_states_cpu.sh) read paired
# against the shipped composed checkpoint: its last checkpoint (B, with the shipped loop: SHIPPED_LOOP of
# stage4_flags.sh) against the checkpoint as shipped (A), on the same episodes and plan noise, each instruction with its
# own layouts, every instruction, 3 episodes, seeds in SEEDS (default 1000 2000), one set per core.
# A: the checkpoint the stage continued (default checkpoints/robodreamer_tabletop_cpu; the monolithic stage's is
# checkpoints/monolithic_tabletop_cpu). The session-34 screens read A before the stage was shipped into it (commit 0eab2d7).
# Usage: [A=CHECKPOINT] bash benchmarks/results/wm_loop_states/screen.sh NAME STAGE_OUT -> NAME_layouts_seed<seed>_<set>.json
set -euo pipefail
cd "$(dirname "$0")/../../.."
NAME=$1
B=$2/train/checkpoints/last/pretrained_model
A=${A:-checkpoints/robodreamer_tabletop_cpu}
R=benchmarks/results/wm_loop_states
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
LOOP=${SHIPPED_LOOP//--policy./--set }
mkdir -p outputs/wm_loop_states_screen
for seed in ${SEEDS:-1000 2000}; do
  core=0
  for set in test_seen test_unseen; do
    # shellcheck disable=SC2086  # LOOP is a list of flags
    taskset -c $core .venv/bin/python benchmarks/tabletop_paired_loop.py --checkpoint "$A" \
      --checkpoint-b "$B" $LOOP --layout-seed instruction --instructions $set --episodes-per-instruction 3 --seed "$seed" \
      --out "$R/${NAME}_layouts_seed${seed}_$set.json" > "outputs/wm_loop_states_screen/${NAME}_${seed}_$set.log" 2>&1 &
    core=$((1 - core))
  done
  wait
done
