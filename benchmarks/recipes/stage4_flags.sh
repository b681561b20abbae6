# Sourced (not run) by the recipes that train or evaluate the shipped checkpoints' fourth world-model stage
# (world_model_push_stage_cpu.sh, world_model_goal_stage_cpu.sh, gpu/run_h100.sh, gpu/unpack.sh and
# benchmarks/results/seed_stage4/run.sh), so that its flags live in one place:
#   STAGE4_DEMOS   the robodreamer-make-demos flags of its detour and push demonstrations;
#   STAGE4_FLAGS   its lerobot-train flags, on top of world_model_cpu.sh's (the composed model adds
#                  --policy.grounding_shared=true);
#   GOAL_STAGE_FLAGS the goal rows' fourth stage adds (world_model_goal_stage_cpu.sh and its second training seed,
#                  benchmarks/results/goal_rows/train_seed.sh): the goal image and the goal sketch as components;
#   SHIPPED_LOOP   the closed loop the shipped checkpoints' configs hold (world_model_cpu_ship.sh with REPLAN=32), for
#                  evaluating a training checkpoint, whose config still has the training loop;
#   ship_loop      writes SHIPPED_LOOP into copies of checkpoints' configs (checkpoint_files.py --set; needs BIN);
#   stage4_pushes  prints the training split's push instructions, comma-separated (needs BIN);
#   stage4_demos   builds its demonstrations where absent: 1,000 detour ones (seed 1, core 0) and 500 of the training
#                  pushes (seed 2, core 1), merged into outputs/detour_push/data (needs BIN).
STAGE4_DEMOS="--no-video --image-size 64 --perturb-steps 8 --perturb-fraction 0.5 --detour-steps 12 --detour-fraction 0.5"
STAGE4_FLAGS="--policy.grounding_channels=4 --policy.grounding_target=roles --policy.grounding_teacher_forcing=0.5 --policy.motion_loss_weight=10.0"
GOAL_STAGE_FLAGS="--policy.goal_modalities=[goal_image,goal_sketch] --policy.goal_image_channels=true --policy.plan_with=[language,goal_image,goal_sketch]"
SHIPPED_LOOP="--policy.track_plan=true --policy.replan_every=32 --policy.plan_lookahead=7"
stage4_pushes() {
  "$BIN/python" -c "from lerobot_robodreamer.envs.split import split_instructions as s; print(','.join(i.text for i in s('train') if i.verb == 'push'))"
}
ship_loop() {  # CHECKPOINT...: the same fields as SHIPPED_LOOP's flags, in each config.json
  # shellcheck disable=SC2086  # one --set per flag
  "$BIN/python" benchmarks/recipes/checkpoint_files.py "$@" ${SHIPPED_LOOP//--policy./--set }
}
stage4_demos() {
  local pushes first second
  pushes=$(stage4_pushes)
  # shellcheck disable=SC2086  # STAGE4_DEMOS is a list of flags
  { [ -f outputs/detour/data/meta/info.json ] || taskset -c 0 "$BIN/robodreamer-make-demos" --split train --episodes 1000 --seed 1 $STAGE4_DEMOS --output outputs/detour/data; } &
  first=$!
  # shellcheck disable=SC2086
  { [ -f outputs/pushdemos/data/meta/info.json ] || taskset -c 1 "$BIN/robodreamer-make-demos" --split "$pushes" --episodes 500 --seed 2 $STAGE4_DEMOS --output outputs/pushdemos/data; } &
  second=$!
  wait $first; wait $second  # each under set -e: a failed build stops the caller
  [ -f outputs/detour_push/data/meta/info.json ] || "$BIN/python" benchmarks/recipes/merge_demos.py outputs/detour_push/data outputs/detour/data outputs/pushdemos/data
}
