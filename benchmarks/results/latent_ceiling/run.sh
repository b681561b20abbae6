#!/usr/bin/env bash
# Is the 8 x 8 latent what makes the plans' end positions imprecise (session 30)? The shipped composed checkpoint's
# loop on the expert's look-ahead plans after a round trip through its own frozen autoencoder (encode to 4 x 8 x 8,
# decode: `tabletop_oracle_plans.py --degrade autoencoder`), in the shipped loop with the gripper prior, reading the
# plan's last frame (lookahead 7) and its next frame (0), both sets, 3 episodes per instruction, seeds from 1000.
# Compare with benchmarks/results/gripper_prior/oracle_held_gripper_*.json (the same runs on exact oracle plans).
# ~6 min on two cores.
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/latent_ceiling
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
run() {  # CORE SET LOOKAHEAD
  taskset -c "$1" $BIN/python benchmarks/tabletop_oracle_plans.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
    --plans --degrade autoencoder --instructions "$2" --episodes-per-instruction 3 --seed 1000 --replan-every 32 \
    --track-plan --plan-lookahead "$3" --out "$R/oracle_autoencoder_$2_r32_L$3.json" > "outputs/latent_ceiling_$2_L$3.log" 2>&1
}
{ run 0 test_unseen 7; run 0 test_unseen 0; } &
{ run 1 test_seen 7; run 1 test_seen 0; } &
wait
