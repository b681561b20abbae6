#!/usr/bin/env bash
# The README's four lerobot-eval sets again under the env's corrected grasp rule (session 42): a block is grasped only
# between the fingers' inner faces where they are now (`--env.grasp_rule=inner_faces`, the default since then). Under
# the old rule ("open_gap") a closed paddle pushed into a block from outside welded it to the hand, and the next lift
# failed the push: 25 of 34 failed pushes of the shipped composed loop (69 push episodes, seeds from 1000, own layouts;
# `tabletop_oracle_plans.py --plans model`, docs/results.md). Every row is evaluated again by the same command:
#   core 0: the shipped composed checkpoint (training seed 0), then Image-BC training seed 0 (its kept checkpoint);
#   core 1: the shipped monolithic checkpoint (training seed 0), then Image-BC training seed 1.
# Writes benchmarks/results/grasp_inner/{,seed2000/,seed3000/,layout_seed/}full_eval_<name>*.json and
# benchmarks/results/grasp_inner/image_bc_seed{0,1}/...; pooled by
#   python benchmarks/full_eval_pooled.py robodreamer_tabletop_cpu monolithic_tabletop_cpu --by-type \
#     --results benchmarks/results/grasp_inner --results-of image_bc_tabletop_cpu \
#     benchmarks/results/grasp_inner/image_bc_seed0 benchmarks/results/grasp_inner/image_bc_seed1
# Usage: bash benchmarks/results/grasp_inner/run.sh   (about 55 min on the 2 cores, AMD EPYC)
set -euo pipefail
cd "$(dirname "$0")/../../.."
source benchmarks/recipes/jobs.sh
R=benchmarks/results/grasp_inner
IB=benchmarks/results/image_bc_budget/union
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
four() {  # CORE CHECKPOINT NAME RESULTS
  EVAL_DIR=outputs/full_eval/grasp_inner_$3_$(basename "$4") taskset -c "$1" \
    bash benchmarks/recipes/full_eval_four_sets.sh "$2" "$3" "$4"
}
( four 0 checkpoints/robodreamer_tabletop_cpu robodreamer_tabletop_cpu $R
  four 0 $IB/seed0/checkpoint image_bc_tabletop_cpu $R/image_bc_seed0 ) > outputs/grasp_inner_core0.log 2>&1 &
( four 1 checkpoints/monolithic_tabletop_cpu monolithic_tabletop_cpu $R
  four 1 $IB/seed1/checkpoint image_bc_tabletop_cpu $R/image_bc_seed1 ) > outputs/grasp_inner_core1.log 2>&1 &
wait_jobs outputs/grasp_inner_core0.log outputs/grasp_inner_core1.log
