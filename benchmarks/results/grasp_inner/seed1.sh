#!/usr/bin/env bash
# The second training seed of both RoboDreamer rows under the corrected grasp rule (session 42). The seed-1 checkpoints
# of session 37 went with their machine's outputs/, so the seed-1 loop-states stage (world-model stage 5) is trained
# again by its committed recipe, from the checkpoints before that stage (commit 6d1c50c), on the lead-ins, IDM and push
# demonstrations of outputs/ (rebuilt in session 41 by their recipes; see image_bc_budget/union.sh), then both are
# evaluated on the four sets by wm_loop_states/seed1/run.sh (the shipped checkpoint with the stage's world model).
# Usage: bash benchmarks/results/grasp_inner/seed1.sh   (about 50 min on the 2 cores: two 600-step stages, 2 x 4 sets)
# Writes benchmarks/results/grasp_inner/seed1/...; pooled with training seed 0 by
#   python benchmarks/full_eval_pooled.py robodreamer_tabletop_cpu monolithic_tabletop_cpu --by-type \
#     --results benchmarks/results/grasp_inner benchmarks/results/grasp_inner/seed1
set -euo pipefail
cd "$(dirname "$0")/../../.."
B=outputs/s42/before
R=benchmarks/results/grasp_inner/seed1
LEADINS=${LEADINS:-outputs/idm_recovery/recovery}
[ -f "$LEADINS/meta/info.json" ] || { echo "LEADINS=$LEADINS: no LeRobotDataset there; it is made by bash benchmarks/recipes/idm_policy_recovery_cpu.sh" >&2; exit 2; }
rm -rf "$B" && mkdir -p "$B"
git archive 6d1c50c checkpoints/robodreamer_tabletop_cpu checkpoints/monolithic_tabletop_cpu | tar -x -C "$B"
LEADINS=$LEADINS FROM=$B/checkpoints/robodreamer_tabletop_cpu PUSHES=1 \
  bash benchmarks/recipes/world_model_loop_states_cpu.sh outputs/wm_leadins_c1 600 1
mkdir -p outputs/wm_leadins_m1 && ln -sfn ../wm_leadins_c1/data outputs/wm_leadins_m1/data  # the same data for the baseline
FROM=$B/checkpoints/monolithic_tabletop_cpu COMPOSITION=monolithic LEADINS=$LEADINS PUSHES=1 \
  bash benchmarks/recipes/world_model_loop_states_cpu.sh outputs/wm_leadins_m1 600 1
R=$R bash benchmarks/results/wm_loop_states/seed1/run.sh
R=$R KIND=monolithic bash benchmarks/results/wm_loop_states/seed1/run.sh
