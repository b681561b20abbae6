#!/usr/bin/env bash
# The policy-recovery IDM stage (DAgger-style, not in the paper), after the goal-gap IDM stage is shipped:
#   1. DEMOS recovery demonstrations (default 500): the shipped composed checkpoint's own closed loop (every 32 steps,
#      the plan's last frame read, the gripper prior) on oracle plans for 0-48 steps, then the expert finishing from
#      there (policy_recovery_demos.py; demonstration seed DEMO_SEED, default 7). Oracle plans leave only the inverse dynamics and the loop to act, which
#      both shipped RoboDreamer checkpoints share, so the demonstrations are the same for either (~9 min on one core);
#   2. the stage trains on them alone (MIX=0, the default: the shipped stage); MIX=1 merges them with the IDM's own
#      2,000 demonstrations first (IDM_DATA, default outputs/idm3/data, rebuilt by demos_cpu.sh if absent; screened in
#      docs/results.md, not shipped), the merge carrying the checkpoint's state and action statistics;
#   3. idm_cpu.sh from the checkpoint: STEPS (default 500) of the inverse dynamics alone at goal gap 8, seed SEED
#      (default 7) (10.0 min on one core of an AMD EPYC).
# Usage: bash benchmarks/recipes/idm_policy_recovery_cpu.sh [OUT=outputs/idm_recovery] [STEPS=500] [SEED=7]
#   (the shipped stage: OUT=outputs/idm_recovery, its defaults; a second training seed: DEMO_SEED=8 ... OUT2 500 8)
# Then ship it into both RoboDreamer checkpoints, with the loop that reads it:
#   for name in robodreamer_tabletop_cpu monolithic_tabletop_cpu; do
#     bash benchmarks/recipes/idm_ship.sh OUT $name track_plan=true replan_every=32 plan_lookahead=7; done
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-outputs/idm_recovery}
STEPS=${2:-500}
SEED=${3:-7}
DEMOS=${DEMOS:-500}
MIX=${MIX:-0}
IDM_DATA=${IDM_DATA:-outputs/idm3/data}
FROM=${FROM:-checkpoints/robodreamer_tabletop_cpu}
BIN=.venv/bin
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
mkdir -p "$OUT"
if [ ! -f "$OUT/recovery/meta/info.json" ]; then
  rm -rf "$OUT/recovery" "$OUT/recovery.work"
  $BIN/python benchmarks/recipes/policy_recovery_demos.py --checkpoint "$FROM" --plans oracle --episodes "$DEMOS" \
    --seed "${DEMO_SEED:-7}" --output "$OUT/recovery"
fi
if [ "$MIX" = 1 ] && [ ! -f "$OUT/data/meta/info.json" ]; then
  bash benchmarks/recipes/demos_cpu.sh "$IDM_DATA"
  rm -rf "$OUT/data"
  $BIN/python benchmarks/recipes/merge_demos.py "$OUT/data" "$IDM_DATA" "$OUT/recovery" --statistics-from "$FROM"
elif [ "$MIX" != 1 ]; then
  ln -sfn recovery "$OUT/data"
fi
FROM="$FROM" bash benchmarks/recipes/idm_cpu.sh "$OUT" "$STEPS" "$SEED" --policy.idm_goal_gap=8
