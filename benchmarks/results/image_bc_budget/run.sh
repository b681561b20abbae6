#!/usr/bin/env bash
# Image-BC at RoboDreamer's wall clock (issue 19: "the same wall-clock budget", not equal steps; session 39, not yet run).
# The shipped Image-BC trained 106 min (seed 0, session 15) and its second seed 75 min (session 38), where the composed
# RoboDreamer's stages take about 150 min on the 2 cores. Its learning curve is flat from 27 min on
# (benchmarks/results/image_bc_curve/), but the issue asks for equal time. This trains both seeds at once, one per
# core, each for BUDGET seconds of lerobot-train:
#   1. image_bc_cpu.sh OUT_sSEED STEPS SEED SAVE with TRAIN_TIMEOUT=BUDGET. STEPS (default 50,000; session 40 reached 38,000) outlasts 150 min at the
#      step rate of session 38's AMD EPYC (20,000 steps in 75.2 min), so the cosine schedule ends with the budget; on a
#      slower machine the timeout stops it and the last saved checkpoint counts (a checkpoint every SAVE steps);
#   2. the gripper prior read off the same demonstrations (gripper_prior.py), as for the shipped one;
#   3. the README's four lerobot-eval sets, into RESULTS/seedSEED, named as the shipped checkpoint, so that
#      `full_eval_pooled.py image_bc_tabletop_cpu --by-type --results RESULTS/seed0 RESULTS/seed1` pools them.
# Usage: bash benchmarks/results/image_bc_budget/run.sh   (about 2 h 45 min: 150 min of training, then the evaluations)
# Environment: BUDGET (seconds, default 9000), STEPS, SAVE (default 2000), SEEDS (default "0 1", one core each),
#   DATA (default outputs/idm3/data: the shipped checkpoints' 2,000 demonstrations), RESULTS (default
#   benchmarks/results/image_bc_budget), OUT (default outputs/image_bc_budget), TRAIN=0 evaluates only, EVAL=0 trains
#   only, KEEP=1 copies each seed's last checkpoint into RESULTS/seedSEED/checkpoint (small enough to commit, so that a
#   later session on another machine evaluates it with TRAIN=0 when OUT is gone).
set -euo pipefail
cd "$(dirname "$0")/../../.."
BUDGET=${BUDGET:-9000}
STEPS=${STEPS:-50000}
SAVE=${SAVE:-2000}
DATA=${DATA:-outputs/idm3/data}
RESULTS=${RESULTS:-benchmarks/results/image_bc_budget}
OUT=${OUT:-outputs/image_bc_budget}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
n=image_bc_tabletop_cpu
mkdir -p "$(dirname "$OUT")"
[ "${TRAIN:-1}" != 1 ] || bash benchmarks/recipes/demos_cpu.sh "$DATA"  # before the seeds start, so that they do not both build it
one_seed() {  # SEED CORE
  local seed=$1 core=$2 run=${OUT}_s$1 r=$RESULTS/seed$1
  local ck=$run/train/checkpoints/last/pretrained_model
  mkdir -p "$r"
  if [ "${TRAIN:-1}" = 1 ]; then
    DATA=$DATA TRAIN_TIMEOUT=$BUDGET taskset -c "$core" bash benchmarks/recipes/image_bc_cpu.sh "$run" "$STEPS" "$seed" "$SAVE"
    taskset -c "$core" .venv/bin/python benchmarks/recipes/gripper_prior.py "$DATA" "$ck"
    { echo "# Image-BC, training seed $seed at a ${BUDGET} s budget: bash benchmarks/results/image_bc_budget/run.sh (image_bc_cpu.sh $run $STEPS $seed $SAVE, one core, $(lscpu | sed -n "s/^Model name: *//p"); the last checkpoint: step $(readlink "$run/train/checkpoints/last"))"
      tr '\r' '\n' < "$run/train.log" | sed -n 's/.*\(INFO .*\)/\1/p'; } > "$r/image_bc_training_log.txt"
    if [ "${KEEP:-0}" = 1 ]; then rm -rf "$r/checkpoint"; cp -r "$ck" "$r/checkpoint"; fi
  fi
  [ "${EVAL:-1}" = 1 ] || return 0
  [ -d "$ck" ] || ck=$r/checkpoint  # TRAIN=0 on a machine without OUT: the copy KEEP=1 left
  [ -f "$ck/config.json" ] || { echo "seed $seed: no checkpoint to evaluate at $run/train/checkpoints/last/pretrained_model or $r/checkpoint" >&2; return 2; }
  export EVAL_DIR=outputs/full_eval_image_bc_budget_s$seed
  taskset -c "$core" bash benchmarks/recipes/full_eval_four_sets.sh "$ck" $n "$r"
}
pids=()
core=0
for seed in ${SEEDS:-0 1}; do
  one_seed "$seed" $((core % 2)) > "${OUT}_s$seed.log" 2>&1 &
  pids+=($!)
  core=$((core + 1))
done
for pid in "${pids[@]}"; do wait "$pid"; done  # any seed's failure fails the script (set -e)
