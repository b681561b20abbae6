#!/usr/bin/env bash
# The inverse-dynamics stage of the shipped CPU checkpoint (issue 17), start to finish on 2 CPU cores:
#   1. 2,000 expert demonstrations, half of them recovery demonstrations (the expert finishing from a state
#      left by up to 8 random actions), about 10 min on one core;
#   2. lerobot-train of the inverse dynamics alone (the world model is kept and never run) at the new plan
#      layout, frame_stride 4 (4 actions per frame pair, re-planning every 4 steps), <= 60 min;
#   3. the closed loop on oracle plans (a perfect world model), 8 instructions x 4 episodes per set.
# Usage: bash benchmarks/recipes/idm_cpu.sh [OUT=outputs/idm] [STEPS=2000] [SEED=0] [FLAGS...]
#   FLAGS: more lerobot-train flags, e.g. --policy.idm_goal_gap=8 (pairs up to 8 frames apart, not in the paper).
# It starts from FROM (default: the shipped checkpoint), so a second run continues the shipped IDM (use another
# SEED, so that it does not replay the first run's batches). The shipped IDM's single timed run started from the
# checkpoint of commit a16a375, as the first stage did:
#   git archive a16a375 checkpoints/robodreamer_tabletop_cpu | tar -x -C outputs/joint_start
#   FROM=outputs/joint_start/checkpoints/robodreamer_tabletop_cpu bash benchmarks/recipes/idm_cpu.sh outputs/idm3 3600
# Then, to ship it: copy OUT/train/checkpoints/last/pretrained_model/* into checkpoints/robodreamer_tabletop_cpu/.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-outputs/idm}
STEPS=${2:-2000}
SEED=${3:-0}
FROM=${FROM:-checkpoints/robodreamer_tabletop_cpu}
# Two data workers: the stage decodes 16 rows per sample (LeRobot decodes whole rows per queried index), so one
# worker kept the training process waiting (data_s 0.69 s against updt_s 0.47 s per step at batch 64).
NUM_WORKERS=${NUM_WORKERS:-2}
BIN=.venv/bin
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
export MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736
mkdir -p "$OUT"
bash benchmarks/recipes/demos_cpu.sh "$OUT/data"
$BIN/lerobot-train --policy.path="$FROM" --policy.train_parts=[inverse_dynamics] \
  --policy.frame_stride=4 --policy.replan_every=4 \
  --dataset.repo_id=local/robodreamer_tabletop --dataset.root="$OUT/data" --dataset.video_backend=pyav \
  --policy.device=cpu --num_workers="$NUM_WORKERS" --log_freq=100 --wandb.enable=false --policy.push_to_hub=false \
  --output_dir="$OUT/train" --steps="$STEPS" --batch_size=64 --save_freq="$STEPS" --seed="$SEED" "${@:4}" 2>&1 | tee "$OUT/train.log"
$BIN/python benchmarks/tabletop_oracle_plans.py --checkpoint "$OUT/train/checkpoints/last/pretrained_model" \
  --plans oracle --episodes-per-instruction 4 --out "$OUT/oracle_plans.json"
