#!/usr/bin/env bash
# Stacking demonstrations in the fourth world-model stage (session 28). The shipped model's first plans never align on
# "put"/"place" (0 of 36 over both sets, plan_alignment: the block moves the oracle's way, cosine ~0.97, but is drawn
# beside the reference, not on it), while perfect plans read near stack 15/18 and 17/18. So the stage's demonstrations
# gain 500 of the 26 training put/place instructions (seed 3, the same demonstration flags, ~4 min on one core), merged
# with its detour and push demonstrations; the stage itself is unchanged in steps and wall clock.
# Two composed screens, one per core, from the same start (outputs/wm_start), training seed 0:
#   paper  the paper's hybrid objective, 700 steps (the shipped stage's);
#   one    one component per clip (--policy.max_training_components=1), 925 steps (equal wall clock, one_component/).
# Each is evaluated as the shipped rows are (gripper prior from the stage's data, the shipped loop, every instruction,
# 3 episodes, seeds from 1000) and by first-plan alignment on both sets. METHODS (default "paper one") picks screens;
# the monolithic stage on the same data: METHODS=mono (mono_start, 700 steps). ~40 min on two cores.
# Needs the outputs of world_model_push_stage_cpu.sh (outputs/wm_start, outputs/mono_start, outputs/detour_push/data).
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/stack_stage
SEED=${SEED:-0}
METHODS=${METHODS:-paper one}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
STACKS=$($BIN/python -c "from lerobot_robodreamer.envs.split import split_instructions as s; print(','.join(i.text for i in s('train') if i.verb in ('put', 'place')))")
# shellcheck disable=SC2086  # STAGE4_DEMOS is a list of flags
[ -f outputs/stackdemos/data/meta/info.json ] || taskset -c 1 $BIN/robodreamer-make-demos --split "$STACKS" --episodes 500 --seed 3 $STAGE4_DEMOS --output outputs/stackdemos/data
DATA=outputs/detour_push_stack/data
[ -f $DATA/meta/info.json ] || $BIN/python benchmarks/recipes/merge_demos.py $DATA outputs/detour_push/data outputs/stackdemos/data
SFX=""; [ "$SEED" = 0 ] || SFX=_s$SEED
core=0
declare -A RUN
for m in $METHODS; do
  case $m in
    paper) out=outputs/wm_stack$SFX steps=700 args=(compositional --policy.grounding_shared=true) ;;
    one) out=outputs/wm_stack_one$SFX steps=925 args=(compositional --policy.grounding_shared=true --policy.max_training_components=1) ;;
    mono) out=outputs/wm_stack_m$SFX steps=700 args=(monolithic) ;;
    *) echo "unknown method $m (expected paper, one or mono)" >&2; exit 2 ;;
  esac
  from=outputs/wm_start; [ "$m" = mono ] && from=outputs/mono_start
  RUN[$m]="$out $steps $core"
  if [ "${TRAIN:-1}" = 1 ]; then
    # shellcheck disable=SC2086  # STAGE4_FLAGS is a list of flags
    FROM=$from DATA=$DATA taskset -c $core bash benchmarks/recipes/world_model_cpu.sh "$out" "$steps" "${args[0]}" "$SEED" \
      "$steps" $STAGE4_FLAGS "${args[@]:1}" > "$out.log" 2>&1 &
  fi
  core=$((1 - core))
done
wait
for m in $METHODS; do
  read -r out steps core <<< "${RUN[$m]}"
  name=stack_${m}_seed$SEED
  ckpt=outputs/gp/$name
  rm -rf "$ckpt" && cp -r "$out/train/checkpoints/$(printf %06d "$steps")/pretrained_model" "$ckpt"
  $BIN/python benchmarks/recipes/gripper_prior.py $DATA "$ckpt"
  {
    for set in test_unseen test_seen; do
      taskset -c "$core" $BIN/python benchmarks/tabletop_plan_alignment.py --checkpoint "$ckpt" --instructions $set \
        --episodes-per-instruction 3 --seed 1000 --out "$R/plan_alignment_${name}_$set.json"
    done
    # shellcheck disable=SC2086  # SHIPPED_LOOP is a list of flags
    RESULTS=$R taskset -c "$core" bash benchmarks/recipes/full_eval_cpu.sh "$ckpt" "${name}_held_gripper" 3 $SHIPPED_LOOP
  } &
done
wait
