#!/usr/bin/env bash
# The goal rows of issue 19 (session 24): the composed checkpoint's fourth world-model stage trained with goal
# components as well, on the same budget, then evaluated three ways (t, t + goal image, t + goal sketch):
#   1. from the three-stage composed world model (outputs/wm_start) on the same merged detour + push demonstrations
#      (outputs/detour_push/data) with the same flags as the shipped language-only fourth stage, plus the paper's goal
#      image and goal sketch components (the episode's last frame and its Canny edges; goal_condition_prob 0.5), each
#      also on the goal condition's input channels, area-averaged to the 8 x 8 latent grid (goal_image_channels, not in
#      the paper). 530 steps: the shipped fourth stage's 11.1 min at 0.95 s a step, where this one takes 1.24 s
#      (more conditions per sample). Equal wall clock and data, not equal steps;
#   2. shipped as checkpoints/robodreamer_goal_tabletop_cpu (world_model_cpu_ship.sh; the inverse dynamics kept);
#   3. the full evaluation of each row (full_eval_cpu.sh), the goal image from the env (--env.goal_image=true: the
#      expert's final frame of the episode) -> benchmarks/results/wm_goal/full_eval_goal_stage_*.json.
# Usage: bash benchmarks/recipes/world_model_goal_stage_cpu.sh, after world_model_push_stage_cpu.sh (which builds the
#   start and the demonstrations). STAGE=0 skips 1-2 (evaluate the committed checkpoint).
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
NAME=robodreamer_goal_tabletop_cpu
if [ "${STAGE:-1}" = 1 ]; then
  for need in outputs/wm_start/model.safetensors outputs/detour_push/data/meta/info.json; do
    [ -e "$need" ] || { echo "missing $need: run bash benchmarks/recipes/world_model_push_stage_cpu.sh first" >&2; exit 1; }
  done
  F=$STAGE4_FLAGS
  # shellcheck disable=SC2086  # F is a list of flags
  FROM=outputs/wm_start DATA=outputs/detour_push/data taskset -c 0 bash benchmarks/recipes/world_model_cpu.sh \
    outputs/wm_goal 530 compositional 0 530 $F --policy.grounding_shared=true $GOAL_STAGE_FLAGS
  ORACLE=0 REPLAN=32 LOG_FROM=outputs/wm_start/log_from.txt bash benchmarks/recipes/world_model_cpu_ship.sh outputs/wm_goal keep $NAME
fi
L=$SHIPPED_LOOP
GOAL=(--env.goal_image=true '--rename_map={"observation.images.image": "observation.image"}')
# shellcheck disable=SC2086  # L is a list of flags
{ RESULTS=benchmarks/results/wm_goal taskset -c 0 bash benchmarks/recipes/full_eval_cpu.sh checkpoints/$NAME goal_stage_goal_image 3 \
    $L "${GOAL[@]}" "--policy.plan_with=[language,goal_image]"
  RESULTS=benchmarks/results/wm_goal SETS=test_unseen taskset -c 0 bash benchmarks/recipes/full_eval_cpu.sh checkpoints/$NAME \
    goal_stage_language_unseen 3 $L "--policy.plan_with=[language]"; } &
# shellcheck disable=SC2086
{ RESULTS=benchmarks/results/wm_goal taskset -c 1 bash benchmarks/recipes/full_eval_cpu.sh checkpoints/$NAME goal_stage_goal_sketch 3 \
    $L "${GOAL[@]}" "--policy.plan_with=[language,goal_sketch]"
  RESULTS=benchmarks/results/wm_goal SETS=test_seen taskset -c 1 bash benchmarks/recipes/full_eval_cpu.sh checkpoints/$NAME \
    goal_stage_language_seen 3 $L "--policy.plan_with=[language]"; } &
wait
