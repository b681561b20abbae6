#!/usr/bin/env bash
# The latent world model of the CPU recipe (issue 18; the latent space is not in the paper), on one core:
#   1. the demonstrations of benchmarks/recipes/idm_cpu.sh (2,000 episodes), unless DATA already holds them;
#   2. the frozen frame autoencoder (robodreamer-train-autoencoder: 32 px frames -> 4 x 8 x 8 latents), unless AE
#      already holds one;
#   3. lerobot-train of the world model alone from the shipped checkpoint: the world model is replaced by a latent
#      one at the decoder's plan layout (8 frames every 4 steps), language components only; the checkpoint's
#      inverse dynamics (and its text encoder, whose shapes still fit) are kept. A checkpoint every SAVE steps,
#      for the learning curve (benchmarks/world_model_curve.py).
#   4. the checkpoints get FROM's action and state statistics back (the inverse dynamics is FROM's).
# Usage: bash benchmarks/recipes/world_model_cpu.sh OUT STEPS [COMPOSITION=compositional] [SEED=0] [SAVE=STEPS] [ARGS...]
#   COMPOSITION=monolithic trains the paper's baseline: the same network conditioned on the whole sentence.
#   ARGS are more lerobot-train flags, e.g. --policy.motion_loss_weight=2.0 --policy.attention_levels=[true,true].
# Environment: DATA (default outputs/idm/data), AE (default outputs/latent/ae), FROM (the checkpoint to start from,
#   default checkpoints/robodreamer_tabletop_cpu; its world model is kept where the shapes fit, so starting from the
#   shipped latent model continues it). The shipped world models started from the pixel checkpoint of commit
#   940ee86: `git archive 940ee86 checkpoints/robodreamer_tabletop_cpu | tar -x -C outputs/pixel_start`, then
#   FROM=outputs/pixel_start/checkpoints/robodreamer_tabletop_cpu. BIN (default .venv/bin): where python and the
#   console scripts are. TRAIN_TIMEOUT (seconds, default none): stop lerobot-train then and keep the checkpoints saved
#   so far (an equal wall-clock budget, benchmarks/recipes/gpu/run_h100.sh). STOP_AFTER (a step, default none): stop
#   lerobot-train once that step's checkpoint is saved, so that the cosine schedule still spans STEPS (the shipped
#   stages 1 and 2 ran 3,000 steps of 4,000-step schedules).
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:?usage: world_model_cpu.sh OUT STEPS [COMPOSITION] [SEED] [SAVE]}
STEPS=${2:?usage: world_model_cpu.sh OUT STEPS [COMPOSITION] [SEED] [SAVE]}
COMPOSITION=${3:-compositional}
SEED=${4:-0}
SAVE=${5:-$STEPS}
DATA=${DATA:-outputs/idm/data}
AE=${AE:-outputs/latent/ae}
FROM=${FROM:-checkpoints/robodreamer_tabletop_cpu}
BIN=${BIN:-.venv/bin}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
export MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736
mkdir -p "$OUT"
bash benchmarks/recipes/demos_cpu.sh "$DATA"
# Step 4 gives the checkpoints FROM's state statistics back. A stage whose new parts read the normalised state
# (--policy.plan_states=true) must then train with the same ones, or they learn in other units (session 24).
if [[ " ${*:6} " == *"plan_states=true"* ]]; then
  $BIN/python - "$DATA" "$FROM" <<'PY'
import glob, json, sys
import torch
from safetensors.torch import load_file
data, start = sys.argv[1:]
stats = json.load(open(f"{data}/meta/stats.json"))["observation.state"]
files = glob.glob(f"{start}/policy_preprocessor_step_*_normalizer_processor.safetensors")
if not files:
    sys.exit(f"FROM={start!r} has no normaliser (policy_preprocessor_step_*_normalizer_processor.safetensors)")
saved = load_file(files[0])
for key in ("mean", "std"):
    if not torch.allclose(torch.tensor(stats[key], dtype=torch.float32), saved[f"observation.state.{key}"], rtol=1e-4, atol=1e-6):
        sys.exit(f"--policy.plan_states=true: DATA={data!r} has other observation.state statistics ({key} {stats[key]}) than "
                 f"FROM={start!r} ({saved[f'observation.state.{key}'].tolist()}), whose normaliser the checkpoints keep. "
                 "Train on the demonstrations FROM's statistics came from (for the shipped checkpoints: outputs/idm/data).")
PY
fi
if [ ! -f "$AE/latent_stats.json" ]; then
  $BIN/robodreamer-train-autoencoder --dataset.root "$DATA" --output "$AE" --image-size 32 --channels 32,64,64 \
    --latent-channels 4 --steps 1200 --batch-size 32 --frames 20000 --seed 0 2>&1 | tee "$OUT/autoencoder.log"
fi
{ ${TRAIN_TIMEOUT:+timeout "$TRAIN_TIMEOUT"} $BIN/lerobot-train --policy.path="$FROM" --policy.train_parts=[world_model] \
  --policy.latent_world_model=true --policy.autoencoder_path="$AE" --policy.autoencoder_channels=[32,64,64] \
  --policy.autoencoder_latent_channels=4 --policy.unet_channels=[32,64] --policy.attention_levels=[false,true] \
  --policy.plan_frames=8 --policy.frame_stride=4 --policy.replan_every=4 \
  --policy.goal_modalities=[] --policy.plan_with=[language] --policy.composition="$COMPOSITION" \
  --policy.scheduler_warmup_steps=100 \
  --dataset.repo_id=local/robodreamer_tabletop --dataset.root="$DATA" --dataset.video_backend=pyav \
  --policy.device=cpu --num_workers=1 --log_freq=50 --wandb.enable=false --policy.push_to_hub=false \
  --output_dir="$OUT/train" --steps="$STEPS" --batch_size=16 --save_freq="$SAVE" --seed="$SEED" "${@:6}" &
  train=$!
  # STOP_AFTER: stop once that step's checkpoint is saved (lerobot-train points `last` at a checkpoint once it is
  # written; with save_freq dividing STOP_AFTER, the first one at or past it is STOP_AFTER's).
  while [ -n "${STOP_AFTER:-}" ] && kill -0 "$train" 2>/dev/null; do
    saved=$(readlink "$OUT/train/checkpoints/last" 2>/dev/null || echo 0)
    if [ $((10#$saved)) -ge "$STOP_AFTER" ]; then
      echo "STOP_AFTER=$STOP_AFTER: checkpoint $saved saved, stopping lerobot-train"; kill "$train"; break; fi
    sleep 5
  done
  wait "$train" || { rc=$?; [ $rc = 124 ] || [ $rc = 143 ]; }; } 2>&1 | tee "$OUT/train.log"
# A world-model-only stage keeps FROM's inverse dynamics, so its checkpoints keep FROM's action and state statistics:
# lerobot-train recomputed them from DATA, and on other demonstrations than the IDM's (the detour stage) the IDM's
# actions would be unnormalized with statistics it was not trained with (docs/results.md, session 19).
for ckpt in "$OUT"/train/checkpoints/*/pretrained_model; do
  for f in "$FROM"/policy_*processor_step_*.safetensors; do
    if [ -f "$ckpt/$(basename "$f")" ]; then cp "$f" "$ckpt/"; fi
  done
done
