#!/usr/bin/env bash
# The decoder's ceiling with the gripper prior: the shipped composed checkpoint (which holds the prior) on the expert's
# look-ahead plans instead of its own, in the shipped loop (every 32 steps) reading the plan's last frame (lookahead 7)
# and its next frame (lookahead 0), both sets, 3 episodes per instruction, seeds from 1000. Compare with
# benchmarks/results/lookahead/shipped_oracle_*_r32_L{0,7}.json (the same runs before the prior). ~6 min on two cores.
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/gripper_prior
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
run() {  # CORE SET LOOKAHEAD
  taskset -c "$1" $BIN/python benchmarks/tabletop_oracle_plans.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
    --plans oracle --instructions "$2" --episodes-per-instruction 3 --seed 1000 --replan-every 32 --track-plan \
    --plan-lookahead "$3" --out "$R/oracle_held_gripper_$2_r32_L$3.json"
}
{ run 0 test_unseen 7; run 0 test_unseen 0; } &
{ run 1 test_seen 7; run 1 test_seen 0; } &
wait
