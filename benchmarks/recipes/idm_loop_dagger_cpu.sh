#!/usr/bin/env bash
# The loop-DAgger IDM stage (not in the paper): the inverse dynamics learns the scripted expert's action from what the
# shipped closed loop reads at its own states (the real frame and the plan frame it heads for), session 34.
#   1. DEMOS episodes (default 600) of the checkpoint's closed loop on training instructions, labelled by the expert at
#      every step (loop_dagger_demos.py: ORACLE of them follow the expert's look-ahead, EXPERT of the 4-step chunks
#      execute the expert's actions), half on each core with demonstration seeds DEMO_SEED and DEMO_SEED + 1, merged;
#   2. idm_cpu.sh's lerobot-train from the checkpoint: STEPS (default 500) of the inverse dynamics alone on those pairs
#      (--policy.idm_plan_target_key=observation.plan_target), seed SEED, on both cores.
# Usage: bash benchmarks/recipes/idm_loop_dagger_cpu.sh [OUT=outputs/idm_loop_dagger] [STEPS=500] [SEED=34]
# Then swap it into a copy and pair it with the checkpoint (benchmarks/results/loop_dagger/README.md).
set -euo pipefail
cd "$(dirname "$0")/../.."
# shellcheck source=benchmarks/recipes/jobs.sh
source benchmarks/recipes/jobs.sh
OUT=${1:-outputs/idm_loop_dagger}
STEPS=${2:-500}
SEED=${3:-34}
DEMOS=${DEMOS:-600}
DEMO_SEED=${DEMO_SEED:-34}
ORACLE=${ORACLE:-0.3}
EXPERT=${EXPERT:-0.25}
FROM=${FROM:-checkpoints/robodreamer_tabletop_cpu}
BIN=.venv/bin
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
mkdir -p "$OUT"
if [ ! -f "$OUT/data/meta/info.json" ]; then
  rm -rf "$OUT/part0" "$OUT/part0.work" "$OUT/part1" "$OUT/part1.work" "$OUT/data"
  for k in 0 1; do
    taskset -c $k $BIN/python benchmarks/recipes/loop_dagger_demos.py --checkpoint "$FROM" --episodes $((DEMOS / 2)) \
      --seed $((DEMO_SEED + k)) --oracle-fraction "$ORACLE" --expert-fraction "$EXPERT" --output "$OUT/part$k" \
      > "$OUT/part$k.log" 2>&1 &
  done
  wait_jobs "$OUT/part0.log" "$OUT/part1.log"
  tail -n 1 "$OUT/part0.log" "$OUT/part1.log"
  $BIN/python benchmarks/recipes/merge_demos.py "$OUT/data" "$OUT/part0" "$OUT/part1" --statistics-from "$FROM"
fi
OMP_NUM_THREADS=2 $BIN/lerobot-train --policy.path="$FROM" --policy.train_parts=[inverse_dynamics] \
  --policy.idm_plan_target_key=observation.plan_target \
  --dataset.repo_id=local/robodreamer_tabletop --dataset.root="$OUT/data" --dataset.video_backend=pyav \
  --policy.device=cpu --num_workers=2 --log_freq=100 --wandb.enable=false --policy.push_to_hub=false \
  --output_dir="$OUT/train" --steps="$STEPS" --batch_size=64 --save_freq="$STEPS" --seed="$SEED" "${@:4}" 2>&1 | tee "$OUT/train.log"
