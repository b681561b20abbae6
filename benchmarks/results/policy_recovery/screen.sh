#!/usr/bin/env bash
# Screen an IDM stage on policy-recovery demonstrations (benchmarks/recipes/policy_recovery_demos.py): its inverse
# dynamics swapped into a copy of the shipped composed checkpoint (world model, loop and prior kept), then
#   1. the decoder's ceiling at the shipped reading: oracle plans, every 32 steps, lookahead 7, both sets;
#   2. the closed loop paired with the shipped checkpoint on the same episodes and plan noise, both sets.
# 3 episodes per instruction, seeds from 1000, one set per core (~8 min on two cores).
# Usage: bash benchmarks/results/policy_recovery/screen.sh NAME IDM_OUT   (IDM_OUT: an idm_cpu.sh output folder)
set -euo pipefail
cd "$(dirname "$0")/../../.."
NAME=${1:?usage: screen.sh NAME IDM_OUT}
IDM_OUT=${2:?usage: screen.sh NAME IDM_OUT}
R=benchmarks/results/policy_recovery
C=outputs/policy_recovery/$NAME
BIN=.venv/bin
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
if [ ! -f "$C/model.safetensors" ]; then
  mkdir -p "$(dirname "$C")" && cp -r checkpoints/robodreamer_tabletop_cpu "$C"
  $BIN/python benchmarks/recipes/swap_inverse_dynamics.py --into "$C" --from "$IDM_OUT/train/checkpoints/last/pretrained_model"
fi
run() {  # CORE SET
  taskset -c "$1" $BIN/python benchmarks/tabletop_oracle_plans.py --checkpoint "$C" --plans oracle --instructions "$2" \
    --episodes-per-instruction 3 --seed 1000 --replan-every 32 --track-plan --plan-lookahead 7 \
    --out "$R/${NAME}_oracle_$2_r32_L7.json"
  taskset -c "$1" $BIN/python benchmarks/tabletop_paired_loop.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
    --checkpoint-b "$C" --instructions "$2" --episodes-per-instruction 3 --seed 1000 --out "$R/${NAME}_paired_$2.json"
}
run ${CORE_SEEN:-0} test_seen > "$C.seen.log" 2>&1 &
run ${CORE_UNSEEN:-1} test_unseen > "$C.unseen.log" 2>&1 &
wait
tail -n 1 "$C.seen.log" "$C.unseen.log"
