#!/usr/bin/env bash
# Model soups of the fourth world-model stage (not in the paper): the training seeds of that stage all start from the
# same three-stage world model, so their weights can be averaged (average_checkpoints.py; the inverse dynamics is
# the shipped one in all of them). Composed: the shipped checkpoint (seed 0) with seeds 1 and 2; monolithic: the
# shipped one with seeds 1 and 2 (benchmarks/results/seed_stage4/run.sh trains them; composed seed 1 again with
# SEED=1 METHODS=composed). Then the shipped rows' full evaluation, one soup per core.
# Usage: bash benchmarks/results/soup/run.sh   (after seed_stage4/run.sh; about 30 min)
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=${BIN:-.venv/bin}
S=train/checkpoints/000700/pretrained_model
[ -d "outputs/wm_push_motion10_s1/$S" ] || SEED=1 METHODS=composed bash benchmarks/recipes/world_model_push_stage_cpu.sh
rm -rf outputs/soup_composed outputs/soup_composed_seeds02 outputs/soup_monolithic
$BIN/python benchmarks/recipes/average_checkpoints.py outputs/soup_composed_seeds02 checkpoints/robodreamer_tabletop_cpu \
  "outputs/wm_push_motion10_s2/$S"   # the two seeds at hand first (session 26, while seed 1 trained again)
$BIN/python benchmarks/recipes/average_checkpoints.py outputs/soup_composed checkpoints/robodreamer_tabletop_cpu \
  "outputs/wm_push_motion10_s1/$S" "outputs/wm_push_motion10_s2/$S"
$BIN/python benchmarks/recipes/average_checkpoints.py outputs/soup_monolithic checkpoints/monolithic_tabletop_cpu \
  "outputs/wm_push_motion10_m_s1/$S" "outputs/wm_push_motion10_m_s2/$S"
RESULTS=benchmarks/results/soup taskset -c 0 bash benchmarks/recipes/full_eval_cpu.sh outputs/soup_composed soup_composed 3 &
{ RESULTS=benchmarks/results/soup taskset -c 1 bash benchmarks/recipes/full_eval_cpu.sh outputs/soup_monolithic soup_monolithic 3
  RESULTS=benchmarks/results/soup taskset -c 1 bash benchmarks/recipes/full_eval_cpu.sh outputs/soup_composed_seeds02 soup_composed_seeds02 3; } &
wait
