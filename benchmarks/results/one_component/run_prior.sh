#!/usr/bin/env bash
# The one-component stage's two seeds (run.sh) with the gripper prior (gripper_prior.py, the same demonstrations as
# benchmarks/results/gripper_prior/run.sh), in the shipped loop: every instruction, 3 episodes, seeds from 1000. The
# paper's objective with the prior is gripper_prior/summary.py's rows. ~16 min on two cores.
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/one_component
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
for s in 0 1; do
  rm -rf "outputs/gp/one_component_seed$s"
  cp -r "outputs/wm_one_s$s/train/checkpoints/000925/pretrained_model" "outputs/gp/one_component_seed$s"
  $BIN/python benchmarks/recipes/gripper_prior.py "${DATA:-outputs/detour_push/data}" "outputs/gp/one_component_seed$s"
  # shellcheck disable=SC2086  # SHIPPED_LOOP is a list of flags
  RESULTS=$R taskset -c "$s" bash benchmarks/recipes/full_eval_cpu.sh "outputs/gp/one_component_seed$s" \
    "one_component_seed${s}_held_gripper" 3 $SHIPPED_LOOP &
done
wait
