#!/usr/bin/env bash
# Open the gripper at a stall after a carry (session 30, not in the paper): the stall re-plan of session 28 plus a
# release where the stall follows a carry (the tool centre moved at least the demonstrations' 5 % quantile of
# close-to-release distance since the gripper closed), read off the fourth stage's demonstrations by
# benchmarks/recipes/stall_replan.py --release into a copy of the checkpoint (outputs/gp/release_<name>), then read
# paired (benchmarks/tabletop_paired_loop.py --checkpoint-b): the checkpoint as shipped (A) against the copy (B), the
# same episodes and per-episode plan noise, every instruction, 3 episodes, seeds from SEED (default 1000), one set
# per core -> paired_<name>[_seed<SEED>]_<set>.json. ~12 min on two cores per checkpoint.
# NAMES (default the composed checkpoint) picks checkpoints under checkpoints/ or any folder path.
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/stall_release
DATA=${DATA:-outputs/detour_push/data}
SEED=${SEED:-1000}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
suffix=$([ "$SEED" = 1000 ] && echo "" || echo "_seed$SEED")
for name in ${NAMES:-robodreamer_tabletop_cpu}; do
  src=$([ -d "$name" ] && echo "$name" || echo "checkpoints/$name")
  tag=$(basename "$src")
  copy=outputs/gp/release_$tag
  rm -rf "$copy" && cp -r "$src" "$copy"
  $BIN/python benchmarks/recipes/stall_replan.py "$DATA" "$copy" --release
  core=0
  for set in test_seen test_unseen; do
    taskset -c $core $BIN/python benchmarks/tabletop_paired_loop.py --checkpoint "$src" --checkpoint-b "$copy" \
      --instructions $set --episodes-per-instruction 3 --seed "$SEED" \
      --out "$R/paired_${tag}${suffix}_$set.json" > "outputs/release_${tag}${suffix}_$set.log" 2>&1 &
    core=$((1 - core))
  done
  wait
done
