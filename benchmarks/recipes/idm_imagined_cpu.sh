#!/usr/bin/env bash
# An inverse-dynamics stage on the world model's own plans (idm_imagined_plan_weight; not in the paper), on one core:
#   1. the demonstrations of benchmarks/recipes/demos_cpu.sh, unless DATA already holds them;
#   2. lerobot-train of the inverse dynamics alone from FROM (the world model is frozen): each step the world model
#      imagines a plan from every sample's current frame, as at inference, and the IDM learns the dataset's next 4
#      actions from (current frame, the plan's first frame), beside its usual loss on the dataset's real frames;
#   3. the action agreement of the result (benchmarks/tabletop_action_agreement.py) on test_unseen -> OUT.
# Usage: bash benchmarks/recipes/idm_imagined_cpu.sh OUT STEPS [SEED=0] [ARGS...]
#   ARGS are more lerobot-train flags. About 6 s a step at batch 16 on one core (one plan per sample).
# Environment: DATA (default outputs/idm/data), FROM (default checkpoints/robodreamer_tabletop_cpu; the monolithic
#   checkpoint learns its own plans the same way), WEIGHT (idm_imagined_plan_weight, default 1.0), BATCH (16).
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:?usage: idm_imagined_cpu.sh OUT STEPS [SEED] [ARGS...]}
STEPS=${2:?usage: idm_imagined_cpu.sh OUT STEPS [SEED] [ARGS...]}
SEED=${3:-0}
DATA=${DATA:-outputs/idm/data}
FROM=${FROM:-checkpoints/robodreamer_tabletop_cpu}
WEIGHT=${WEIGHT:-1.0}
BATCH=${BATCH:-16}
BIN=.venv/bin
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
export MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736
mkdir -p "$OUT"
bash benchmarks/recipes/demos_cpu.sh "$DATA"
$BIN/lerobot-train --policy.path="$FROM" --policy.train_parts=[inverse_dynamics] \
  --policy.idm_imagined_plan_weight="$WEIGHT" --policy.scheduler_warmup_steps=10 \
  --dataset.repo_id=local/robodreamer_tabletop --dataset.root="$DATA" --dataset.video_backend=pyav \
  --policy.device=cpu --num_workers=1 --log_freq=10 --wandb.enable=false --policy.push_to_hub=false \
  --output_dir="$OUT/train" --steps="$STEPS" --batch_size="$BATCH" --save_freq="$STEPS" --seed="$SEED" "${@:4}" \
  2>&1 | tee "$OUT/train.log"
$BIN/python benchmarks/tabletop_action_agreement.py --checkpoint "$OUT/train/checkpoints/last/pretrained_model" \
  --instructions test_unseen --episodes-per-instruction 2 --seed 1000 --every 12 --samples 1 \
  --out "$OUT/action_agreement_test_unseen.json"
