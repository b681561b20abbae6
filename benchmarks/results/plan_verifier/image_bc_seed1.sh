#!/usr/bin/env bash
# Image-BC's second training seed (issue 19, session 38): the shipped recipe with seed 1 on the same 2,000
# demonstrations (20,000 steps, 75 min on one core of the AMD EPYC machine), the gripper prior read off the same
# demonstrations, then the README's four lerobot-eval sets into benchmarks/results/plan_verifier/seed1, named as the
# shipped checkpoint so that `full_eval_pooled.py image_bc_tabletop_cpu --results benchmarks/results/plan_verifier
# benchmarks/results/plan_verifier/seed1` pools both training seeds.
# Usage: bash benchmarks/results/plan_verifier/image_bc_seed1.sh [OUT=outputs/image_bc_s1]   (TRAIN=0: evaluate only)
set -euo pipefail
cd "$(dirname "$0")/../../.."
OUT=${1:-outputs/image_bc_s1}
CK=$OUT/train/checkpoints/last/pretrained_model
R=benchmarks/results/plan_verifier/seed1
n=image_bc_tabletop_cpu
DATA=${DATA:-outputs/idm3/data}
export EVAL_DIR=${EVAL_DIR:-outputs/full_eval_image_bc_seed1}
if [ "${TRAIN:-1}" = 1 ]; then
  DATA=$DATA bash benchmarks/recipes/image_bc_cpu.sh "$OUT" 20000 1 2000
  .venv/bin/python benchmarks/recipes/gripper_prior.py "$DATA" "$CK"
  { echo "# Image-BC, training seed 1: bash benchmarks/results/plan_verifier/image_bc_seed1.sh (image_bc_cpu.sh $OUT 20000 1 2000, lerobot-train, one core, $(lscpu | sed -n "s/^Model name: *//p"))"
    tr '\r' '\n' < "$OUT/train.log" | sed -n 's/.*\(INFO .*\)/\1/p'; } > $R/image_bc_training_log.txt  # its loss and timing lines
fi
bash benchmarks/recipes/full_eval_four_sets.sh "$CK" $n $R
