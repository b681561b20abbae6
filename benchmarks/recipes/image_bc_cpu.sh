#!/usr/bin/env bash
# The Image-BC baseline of the CPU recipe (issue 19): the paper's "Image-BC" row (current image + instruction
# + state -> a chunk of 4 actions, no video), trained with lerobot-train on the same 2,000 demonstrations as the
# shipped RoboDreamer's world model and inverse dynamics (benchmarks/recipes/demos_cpu.sh), on one core.
# Equal wall-clock budget, not equal steps: STEPS is chosen from the measured step rate so that the run fills the
# budget (docs/results.md, "Image-BC at an equal budget"); checkpoints every SAVE steps.
# Usage: bash benchmarks/recipes/image_bc_cpu.sh OUT STEPS [SEED=0] [SAVE=STEPS] [ARGS...] (more lerobot-train flags)
# Environment: DATA (default outputs/idm/data), NUM_WORKERS (default 1), BIN (default .venv/bin), FROM (a checkpoint to
#   continue instead of a new policy), TRAIN_TIMEOUT (seconds: stop then, keeping the checkpoints saved so far).
# Then, to ship it: copy OUT/train/checkpoints/last/pretrained_model/* into checkpoints/image_bc_tabletop_cpu/.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:?usage: image_bc_cpu.sh OUT STEPS [SEED] [SAVE]}
STEPS=${2:?usage: image_bc_cpu.sh OUT STEPS [SEED] [SAVE]}
SEED=${3:-0}
SAVE=${4:-$STEPS}
DATA=${DATA:-outputs/idm/data}
NUM_WORKERS=${NUM_WORKERS:-1}
BIN=${BIN:-.venv/bin}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
export MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736
mkdir -p "$OUT"
bash benchmarks/recipes/demos_cpu.sh "$DATA"
START=(--policy.type=robodreamer_image_bc); [ -z "${FROM:-}" ] || START=(--policy.path="$FROM")
{ ${TRAIN_TIMEOUT:+timeout "$TRAIN_TIMEOUT"} $BIN/lerobot-train "${START[@]}" --policy.image_size=32 --policy.image_backbone=small_cnn \
  --policy.chunk_size=4 --policy.optimizer_lr=1e-3 \
  --dataset.repo_id=local/robodreamer_tabletop --dataset.root="$DATA" --dataset.video_backend=pyav \
  --policy.device=cpu --num_workers="$NUM_WORKERS" --log_freq=200 --wandb.enable=false --policy.push_to_hub=false \
  --output_dir="$OUT/train" --steps="$STEPS" --batch_size=64 --save_freq="$SAVE" --seed="$SEED" "${@:5}" || [ $? = 124 ]; } 2>&1 | tee "$OUT/train.log"
