#!/usr/bin/env bash
# The gripper prior per verb (not in the paper; lerobot_robodreamer.gripper_prior) on the three shipped checkpoints:
# copies of them get the prior read off the fourth stage's demonstrations (outputs/detour_push/data, made by
# world_model_push_stage_cpu.sh; any tabletop demonstrations give the same: push holds the gripper closed in every
# step), then the shipped rows' full evaluation (every instruction, 3 episodes, seeds from 1000; test_unseen also from
# 2000), the same command for every policy. ~30 min on two cores.
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/gripper_prior
DATA=${DATA:-outputs/detour_push/data}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
mkdir -p outputs/gp
for c in robodreamer_tabletop_cpu monolithic_tabletop_cpu image_bc_tabletop_cpu; do
  rm -rf "outputs/gp/$c" && cp -r "checkpoints/$c" "outputs/gp/$c"
done
$BIN/python benchmarks/recipes/gripper_prior.py "$DATA" outputs/gp/robodreamer_tabletop_cpu outputs/gp/monolithic_tabletop_cpu \
  outputs/gp/image_bc_tabletop_cpu | tee "$R/gripper_prior.txt"
ev() {  # CORE CHECKPOINT NAME [ENV...]: the full evaluation of one prior-holding copy on one core
  env RESULTS=$R "${@:4}" taskset -c "$1" bash benchmarks/recipes/full_eval_cpu.sh "outputs/gp/$2" "$3" 3
}
{ ev 0 robodreamer_tabletop_cpu composed_held_gripper
  ev 0 robodreamer_tabletop_cpu composed_held_gripper_unseen_seed2000 SEED=2000 SETS=test_unseen; } &
{ ev 1 monolithic_tabletop_cpu monolithic_held_gripper
  ev 1 monolithic_tabletop_cpu monolithic_held_gripper_unseen_seed2000 SEED=2000 SETS=test_unseen; } &
wait
ev 0 image_bc_tabletop_cpu image_bc_held_gripper_unseen SETS=test_unseen &
ev 1 image_bc_tabletop_cpu image_bc_held_gripper_seen SETS=test_seen &
wait
