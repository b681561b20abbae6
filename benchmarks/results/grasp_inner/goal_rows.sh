#!/usr/bin/env bash
# The goal rows (t, t + goal image, t + goal sketch) on the shipped loop again, under the corrected grasp rule
# (session 42): goal_rows_shipped_loop.sh at seeds from 1000 and 2000, one per core, into grasp_inner/goal_rows/.
# Training seed 0 of the goal stage (the committed goal checkpoint); the seed-1 stage is rebuilt by
# benchmarks/results/goal_rows/train_seed.sh, then GOAL=<it> here with another RESULTS.
# Usage: bash benchmarks/results/grasp_inner/goal_rows.sh   (about 25 min on the 2 cores; 36 min with a test run beside it)
# Pooled by python benchmarks/full_eval_pooled.py goal_rows_language goal_rows_goal_image goal_rows_goal_sketch \
#   --by-type --sets 1000 2000 --results benchmarks/results/grasp_inner/goal_rows
set -euo pipefail
cd "$(dirname "$0")/../../.."
source benchmarks/recipes/jobs.sh
R=${R:-benchmarks/results/grasp_inner/goal_rows}
export OMP_NUM_THREADS=1
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 EVAL_DIR=outputs/full_eval/goal_rows_inner
SEED=1000 RESULTS=$R taskset -c 0 bash benchmarks/recipes/goal_rows_shipped_loop.sh outputs/goal_rows_inner_1000 \
  > outputs/goal_rows_inner_1000.log 2>&1 &
SEED=2000 RESULTS=$R/seed2000 taskset -c 1 bash benchmarks/recipes/goal_rows_shipped_loop.sh outputs/goal_rows_inner_2000 \
  > outputs/goal_rows_inner_2000.log 2>&1 &  # each its own copy of the checkpoint, so that neither waits for a build
wait_jobs outputs/goal_rows_inner_1000.log outputs/goal_rows_inner_2000.log
