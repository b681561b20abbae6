#!/usr/bin/env bash
# The gripper prior on the fourth stage's other training seeds (seed_stage4/run.sh and session 23's composed seed 1,
# under outputs/), so that the rows with the prior pool over training seeds as the shipped rows do: copies of each
# 700-step checkpoint get the prior (gripper_prior.py, the same demonstrations as run.sh), then the full evaluation in
# the shipped loop (every instruction, 3 episodes, seeds from 1000). ~35 min on two cores.
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/gripper_prior
DATA=${DATA:-outputs/detour_push/data}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
prep() {  # RUN NAME: a prior-holding copy of outputs/RUN's 700-step checkpoint at outputs/gp/NAME
  rm -rf "outputs/gp/$2" && cp -r "outputs/$1/train/checkpoints/000700/pretrained_model" "outputs/gp/$2"
  $BIN/python benchmarks/recipes/gripper_prior.py "$DATA" "outputs/gp/$2" >> "$R/gripper_prior_seeds.txt"
}
: > "$R/gripper_prior_seeds.txt"
prep wm_push_motion10_s1 composed_seed1; prep wm_push_motion10_s2 composed_seed2
prep wm_push_motion10_m_s1 monolithic_seed1; prep wm_push_motion10_m_s2 monolithic_seed2
ev() {  # CORE NAME
  # shellcheck disable=SC2086  # SHIPPED_LOOP is a list of flags
  RESULTS=$R taskset -c "$1" bash benchmarks/recipes/full_eval_cpu.sh "outputs/gp/$2" "${2}_held_gripper" 3 $SHIPPED_LOOP
}
{ ev 0 composed_seed1; ev 0 monolithic_seed1; } &
{ ev 1 composed_seed2; ev 1 monolithic_seed2; } &
wait
