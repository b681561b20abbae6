#!/usr/bin/env bash
# Hover demonstrations in the fourth world-model stage (session 28, not in the paper). Carries fail by hovering: the
# block held still over its goal, and the world model asked from there draws the hover again
# (docs/results.md, session 28). So the stage's demonstrations gain 1,000 hover demonstrations of the 74 training
# carries (robodreamer-make-demos --hover-steps 12: the expert lowering and releasing after the gripper held the block
# still over its goal for 1-12 unrecorded steps; seed 4, ~4 min on one core), merged with its detour and push
# demonstrations; the stage is otherwise the shipped one (the same start, flags, 700 steps, seed 0), one model per core.
# Then each copy gets the gripper prior and is compared with the shipped checkpoint on the same episodes with the same
# plan noise (benchmarks/tabletop_paired_loop.py --checkpoint-b): every instruction, 3 episodes, seeds from 1000.
# METHODS (default "composed monolithic"): which models; PAIRED (default the same): which get the paired runs.
# Needs the outputs of world_model_push_stage_cpu.sh (outputs/wm_start, outputs/mono_start, outputs/detour_push/data).
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/hover_stage
METHODS=${METHODS:-composed monolithic}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
CARRIES=$($BIN/python -c "from lerobot_robodreamer.envs.split import split_instructions as s; print(','.join(i.text for i in s('train') if i.verb in ('move', 'put', 'place')))")
[ -f outputs/hoverdemos/data/meta/info.json ] || taskset -c 1 $BIN/robodreamer-make-demos --split "$CARRIES" \
  --episodes 1000 --seed 4 --no-video --image-size 64 --hover-steps 12 --output outputs/hoverdemos/data
DATA=outputs/detour_push_hover/data
[ -f $DATA/meta/info.json ] || $BIN/python benchmarks/recipes/merge_demos.py $DATA outputs/detour_push/data outputs/hoverdemos/data
if [ "${TRAIN:-1}" = 1 ]; then
  for m in $METHODS; do
    if [ "$m" = composed ]; then
      # shellcheck disable=SC2086  # STAGE4_FLAGS is a list of flags
      FROM=outputs/wm_start DATA=$DATA taskset -c 0 bash benchmarks/recipes/world_model_cpu.sh outputs/wm_hover 700 \
        compositional 0 700 $STAGE4_FLAGS --policy.grounding_shared=true > outputs/wm_hover.log 2>&1 &
    else
      # shellcheck disable=SC2086
      FROM=outputs/mono_start DATA=$DATA taskset -c 1 bash benchmarks/recipes/world_model_cpu.sh outputs/wm_hover_m 700 \
        monolithic 0 700 $STAGE4_FLAGS > outputs/wm_hover_m.log 2>&1 &
    fi
  done
  wait
fi
for m in ${PAIRED:-$METHODS}; do
  run=outputs/wm_hover; shipped=checkpoints/robodreamer_tabletop_cpu
  [ "$m" = composed ] || { run=outputs/wm_hover_m; shipped=checkpoints/monolithic_tabletop_cpu; }
  copy=outputs/gp/hover_$m
  rm -rf "$copy" && cp -r "$run/train/checkpoints/000700/pretrained_model" "$copy"
  $BIN/python benchmarks/recipes/gripper_prior.py $DATA "$copy"
  ship_loop "$copy"  # the shipped closed loop (the training checkpoint's config still has the training loop)
  core=0
  for set in test_seen test_unseen; do
    taskset -c $core $BIN/python benchmarks/tabletop_paired_loop.py --checkpoint $shipped --checkpoint-b "$copy" \
      --instructions $set --episodes-per-instruction 3 --seed 1000 --out "$R/paired_${m}_$set.json" > "outputs/paired_hover_${m}_$set.log" &
    core=$((1 - core))
  done
  wait
done
