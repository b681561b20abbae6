#!/usr/bin/env bash
# Image-BC at RoboDreamer's wall clock AND on its data (session 40, prepared, not run). run.sh trains Image-BC on the
# IDM's 2,000 demonstrations, which every RoboDreamer stage starts from; the composed chain's later stages also saw
# 2,000 more episodes. This merges all 4,000 (107,527 frames) and runs run.sh on them:
#   outputs/idm3/data              2,000 expert + recovery demos (demos_cpu.sh; the IDM and world-model stages 1-3)
#   outputs/detour/data            1,000 detour demos (stage4_demos in stage4_flags.sh; world-model stage 4)
#   outputs/pushdemos/data         500 push demos (the same; world-model stages 4 and 5)
#   outputs/idm_recovery/recovery  500 lead-ins from the loop's own states (idm_policy_recovery_cpu.sh; the recovery
#                                  IDM stage and world-model stage 5)
# Usage: bash benchmarks/results/image_bc_budget/union.sh   (about 2 h 50 min: the merge, then run.sh's 2 h 45 min)
#   Split over two sessions where a fresh machine must first rebuild the four sets (~11 min on both cores, session 41):
#   EVAL=0 KEEP=1 bash .../union.sh trains and keeps the checkpoints in RESULTS; later TRAIN=0 bash .../union.sh evaluates.
# Environment: UNION (the merged dataset, default outputs/image_bc_union/data), RESULTS (default
#   benchmarks/results/image_bc_budget/union), OUT (default outputs/image_bc_union); the rest goes to run.sh.
set -euo pipefail
cd "$(dirname "$0")/../../.."
UNION=${UNION:-outputs/image_bc_union/data}
ROOTS=(outputs/idm3/data outputs/detour/data outputs/pushdemos/data outputs/idm_recovery/recovery)
MADE_BY=("bash benchmarks/recipes/demos_cpu.sh outputs/idm3/data" "stage4_demos (benchmarks/recipes/stage4_flags.sh)"
         "stage4_demos (benchmarks/recipes/stage4_flags.sh)" "bash benchmarks/recipes/idm_policy_recovery_cpu.sh")
if [ "${TRAIN:-1}" = 1 ] && [ ! -f "$UNION/meta/info.json" ]; then  # TRAIN=0 (run.sh) evaluates only: no data needed
  for i in "${!ROOTS[@]}"; do
    [ -f "${ROOTS[$i]}/meta/info.json" ] || { echo "${ROOTS[$i]}: no LeRobotDataset there (no meta/info.json); it is made by ${MADE_BY[$i]}" >&2; exit 2; }
  done
  mkdir -p "$(dirname "$UNION")"
  .venv/bin/python benchmarks/recipes/merge_demos.py "$UNION" "${ROOTS[@]}"
fi
DATA=$UNION RESULTS=${RESULTS:-benchmarks/results/image_bc_budget/union} OUT=${OUT:-outputs/image_bc_union} \
  bash benchmarks/results/image_bc_budget/run.sh
