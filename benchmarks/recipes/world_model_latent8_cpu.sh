#!/usr/bin/env bash
# The shipped checkpoints' four world-model stages rebuilt on the 8 x 8 x 8 latent (session 31; not in the paper).
# The decoder's ceiling on oracle plans through the shipped 4 x 8 x 8 autoencoder loses stacking (1/9 seen, 8/18
# unseen, read near) and an 8-channel one keeps it (7/9, 15/18; benchmarks/results/latent_ceiling/), at the same
# training-step cost (benchmarks/results/world_model_throughput_latent8.json). The U-Net keeps its 8 x 8 grid; only
# its input and output channels change. Every stage is docs/reproduce.md's, with --policy.autoencoder_latent_channels=8:
#   1. monolithic, from the pixel checkpoint of commit 940ee86, 3,000 steps of a 4,000-step schedule (STOP_AFTER);
#   2. monolithic with role maps, from stage 1, 3,000 of 4,000 steps;
#   3. from stage 2, composed (shared canvas) on core 0 and monolithic on core 1, 1,000 steps each;
#   4. from each stage 3, the detour + push demonstrations with the motion-weighted loss, 700 steps each.
#   Then each shipped checkpoint is copied to outputs/l8/NAME with its world model (every tensor but the inverse
#   dynamics') and its autoencoder replaced by the new ones: its inverse dynamics, statistics, closed loop, gripper
#   prior and guidance scale stay the shipped ones. lerobot-eval on 8 unseen instructions x 2 episodes -> eval_info.json.
# Stages 1-3 train on the 2,000 demonstrations of demos_cpu.sh (DATA, default outputs/idm3/data, 8.5 min on one core
# if absent), stage 4 on outputs/detour_push/data (world_model_push_stage_cpu.sh builds it). AE (default
# outputs/ae8c8/ae) is the 8-channel autoencoder of benchmarks/results/latent_ceiling/finer.sh. 86.5 min of
# world-model training on core 0 (session 31, AMD EPYC); core 1 is free until stage 3.
# Usage: bash benchmarks/recipes/world_model_latent8_cpu.sh. STAGES (default "1 2 3 4 ship") runs only those named,
#   e.g. STAGES="4 ship" after a session ended. To ship: cp outputs/l8/NAME/* checkpoints/NAME/.
#   A variant of stage 4 from the same stage 3: TAG (a suffix: outputs/l8/s4c$TAG, outputs/l8/NAME$TAG), S4_DATA (its
#   demonstrations), S4_SEED (its training seed, default 0), COMPOSED_ONLY=1 (the composed model alone, on core CORE, default 0).
#   Session 31's screens: TAG=_stack S4_DATA=outputs/detour_push_stack/data (benchmarks/results/stack_stage/run.sh
#   builds it) and TAG=_s1 S4_SEED=1, each STAGES="4 ship" COMPOSED_ONLY=1, the second with CORE=1.
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN=.venv/bin
DATA=${DATA:-outputs/idm3/data}
export AE=${AE:-outputs/ae8c8/ae}
STAGES=${STAGES:-1 2 3 4 ship}
S4_DATA=${S4_DATA:-outputs/detour_push/data}
S4_SEED=${S4_SEED:-0}
TAG=${TAG:-}
COMPOSED_ONLY=${COMPOSED_ONLY:-0}
CORE=${CORE:-0}  # the composed model's core (the monolithic one trains on core 1)
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
L8="--policy.autoencoder_latent_channels=8"
F="--policy.grounding_channels=4 --policy.grounding_target=roles --policy.grounding_teacher_forcing=0.5"
W=benchmarks/recipes/world_model_cpu.sh
has() { [[ " $STAGES " == *" $1 "* ]]; }
mkdir -p outputs/l8
if has 1; then
  [ -d outputs/pixel_start/checkpoints ] || { mkdir -p outputs/pixel_start && git archive 940ee86 checkpoints/robodreamer_tabletop_cpu | tar -x -C outputs/pixel_start; }
  FROM=outputs/pixel_start/checkpoints/robodreamer_tabletop_cpu DATA=$DATA STOP_AFTER=3000 taskset -c 0 bash $W \
    outputs/l8/s1 4000 monolithic 0 500 $L8
fi
if has 2; then
  # shellcheck disable=SC2086  # F is a list of flags
  FROM=outputs/l8/s1/train/checkpoints/003000/pretrained_model DATA=$DATA STOP_AFTER=3000 taskset -c 0 bash $W \
    outputs/l8/s2 4000 monolithic 0 500 $F $L8
fi
S2=outputs/l8/s2/train/checkpoints/003000/pretrained_model
if has 3; then
  # shellcheck disable=SC2086
  FROM=$S2 DATA=$DATA taskset -c 0 bash $W outputs/l8/s3c 1000 compositional 0 250 $F --policy.grounding_shared=true $L8 &
  # shellcheck disable=SC2086
  FROM=$S2 DATA=$DATA taskset -c 1 bash $W outputs/l8/s3m 1000 monolithic 0 250 $F $L8 &
  wait
fi
if has 4; then
  # shellcheck disable=SC2086
  FROM=outputs/l8/s3c/train/checkpoints/last/pretrained_model DATA=$S4_DATA taskset -c "$CORE" bash $W \
    "outputs/l8/s4c$TAG" 700 compositional "$S4_SEED" 700 $STAGE4_FLAGS --policy.grounding_shared=true $L8 &
  if [ "$COMPOSED_ONLY" = 0 ]; then
    # shellcheck disable=SC2086
    FROM=outputs/l8/s3m/train/checkpoints/last/pretrained_model DATA=$S4_DATA taskset -c 1 bash $W \
      "outputs/l8/s4m$TAG" 700 monolithic "$S4_SEED" 700 $STAGE4_FLAGS $L8 &
  fi
  wait
fi
has ship || exit 0
TASKS=$($BIN/python -c "import importlib.util as u; s=u.spec_from_file_location('t','benchmarks/tabletop_results.py'); m=u.module_from_spec(s); s.loader.exec_module(m); print(','.join(m.eval_instructions(m.load_recipe('cpu'), 'test_unseen')))")
ship() {  # NAME M CORE: checkpoints/NAME with the world model of stage 4 (s4M$TAG), in outputs/l8/NAME$TAG
  local dest=outputs/l8/$1$TAG src=outputs/l8/s4$2$TAG/train/checkpoints/last/pretrained_model
  rm -rf "$dest" && cp -r "checkpoints/$1" "$dest"
  cp "$src/model.safetensors" "$dest/"  # the new world model and autoencoder; the shipped inverse dynamics goes back below
  sed "s#$PWD/##g" "$src/train_config.json" > "$dest/train_config.json"  # the last stage's lerobot-train config
  { echo "# session 31: the world model above was rebuilt on an 8 x 8 x 8 latent (benchmarks/recipes/world_model_latent8_cpu.sh, autoencoder $AE); the inverse dynamics, statistics and closed loop are the ones above. Its four stages:"
    for stage in s1 s2 "s3$2" "s4$2$TAG"; do
      echo "# world-model stage: outputs/l8/$stage (benchmarks/recipes/world_model_cpu.sh, latent world model only)"
      tr '\r' '\n' < "outputs/l8/$stage/train.log" | sed -n 's/.*\(INFO.*\)/\1/p'
    done; } >> "$dest/training_log.txt"
  $BIN/python benchmarks/recipes/swap_inverse_dynamics.py --into "$dest" --from "checkpoints/$1"
  $BIN/python benchmarks/recipes/checkpoint_files.py "$dest" --set autoencoder_latent_channels=8
  rm -rf "outputs/l8/eval_$1$TAG"
  taskset -c "$3" $BIN/lerobot-eval --policy.path="$dest" --policy.device=cpu --env.type=robodreamer_tabletop \
    --env.task="$TASKS" --eval.n_episodes=2 --eval.batch_size=2 --eval.use_async_envs=false \
    --output_dir="outputs/l8/eval_$1$TAG" --seed=1000 --env.reward_type=progress > "outputs/l8/eval_$1$TAG.log" 2>&1
  sed "s#$PWD/##g" "outputs/l8/eval_$1$TAG/eval_info.json" > "$dest/eval_info.json"
}
ship robodreamer_tabletop_cpu c "$CORE" &
[ "$COMPOSED_ONLY" = 1 ] || ship monolithic_tabletop_cpu m 1 &
wait
