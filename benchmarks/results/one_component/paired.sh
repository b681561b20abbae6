#!/usr/bin/env bash
# The one-component fourth stage (training seed SEED, default 0, run.sh; with the gripper prior, run_prior.sh) against the shipped composed
# checkpoint (the paper's hybrid objective, seed 0), paired: the same episodes with the same per-episode plan noise
# (benchmarks/tabletop_paired_loop.py --checkpoint-b), in the shipped loop, every instruction, 3 episodes, seeds from
# 1000. ~8 min on two cores. Needs outputs/gp/one_component_seedSEED (run_prior.sh). HYBRID=1 reads the paper's
# objective's other seeds the same way instead (outputs/gp/composed_seedSEED of gripper_prior/run_seeds.sh, SEED 1 or 2).
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/one_component
SEED=${SEED:-0}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
NAME=one_component_seed$SEED; [ "${HYBRID:-0}" = 1 ] && NAME=composed_seed$SEED
copy=outputs/gp/${NAME}_shipped_loop
rm -rf $copy && cp -r outputs/gp/$NAME $copy
ship_loop "$copy"
core=0
for set in test_seen test_unseen; do
  taskset -c $core $BIN/python benchmarks/tabletop_paired_loop.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
    --checkpoint-b $copy --instructions $set --episodes-per-instruction 3 --seed 1000 \
    --out "$R/paired_${NAME}_$set.json" > "outputs/paired_${NAME}_$set.log" &
  core=$((1 - core))
done
wait
