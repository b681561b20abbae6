#!/usr/bin/env bash
# A loop-DAgger IDM stage read paired against the shipped composed checkpoint (session 34): a copy of the checkpoint
# with the stage's inverse dynamics swapped in (B) against the checkpoint as shipped (A), on the same episodes and plan
# noise, each instruction with its own layouts (--layout-seed instruction), every instruction, 3 episodes, for each
# seed in SEEDS (default 1000 2000), one set per core -> NAME_layouts_seed<seed>_<set>.json.
# Usage: bash benchmarks/results/loop_dagger/screen.sh NAME IDM_OUT   (IDM_OUT: idm_loop_dagger_cpu.sh's OUT)
set -euo pipefail
cd "$(dirname "$0")/../../.."
NAME=$1
IDM_OUT=$2
CHECKPOINT=${CHECKPOINT:-checkpoints/robodreamer_tabletop_cpu}
R=benchmarks/results/loop_dagger
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
B=outputs/loop_dagger/$NAME
rm -rf "$B" && mkdir -p outputs/loop_dagger && cp -r "$CHECKPOINT" "$B"
.venv/bin/python benchmarks/recipes/swap_inverse_dynamics.py --into "$B" --from "$IDM_OUT/train/checkpoints/last/pretrained_model"
for seed in ${SEEDS:-1000 2000}; do
  core=0
  for set in test_seen test_unseen; do
    taskset -c $core .venv/bin/python benchmarks/tabletop_paired_loop.py --checkpoint "$CHECKPOINT" --checkpoint-b "$B" \
      --layout-seed instruction --instructions $set --episodes-per-instruction 3 --seed "$seed" \
      --out "$R/${NAME}_layouts_seed${seed}_$set.json" > "outputs/loop_dagger/${NAME}_${seed}_$set.log" 2>&1 &
    core=$((1 - core))
  done
  wait
done
