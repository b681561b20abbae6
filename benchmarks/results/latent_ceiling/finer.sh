#!/usr/bin/env bash
# Would a finer latent keep what the 4 x 8 x 8 one loses (stacking)? Two autoencoders trained as the shipped one was
# (robodreamer-train-autoencoder, 32 px frames, 1,200 steps at batch 32, 20,000 frames, seed 0), here on the fourth
# stage's demonstrations (outputs/detour_push/data, rebuilt by world_model_push_stage_cpu.sh): 4 x 16 x 16 latents
# (channels 32,64) and 8 x 8 x 8 (channels 32,64,64, 8 latent channels); one per core, ~20 min. Then the shipped
# composed checkpoint's loop on oracle plans through each (`tabletop_oracle_plans.py --degrade autoencoder:DIR`), as
# run.sh does through its own autoencoder: both sets, lookahead 7 and 0, 3 episodes, seeds from 1000. ~9 min.
# TRAIN=0 skips the training (the autoencoders are in outputs/ae16/ae and outputs/ae8c8/ae).
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/latent_ceiling
DATA=${DATA:-outputs/detour_push/data}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
declare -A CHANNELS=([ae16]="32,64 4" [ae8c8]="32,64,64 8")
if [ "${TRAIN:-1}" = 1 ]; then
  core=0
  for name in ae16 ae8c8; do
    read -r channels latent <<< "${CHANNELS[$name]}"
    mkdir -p "outputs/$name"
    taskset -c $core $BIN/robodreamer-train-autoencoder --dataset.root "$DATA" --output "outputs/$name/ae" --image-size 32 \
      --channels "$channels" --latent-channels "$latent" --steps 1200 --batch-size 32 --frames 20000 --seed 0 \
      > "outputs/$name/train.log" 2>&1 &
    core=$((1 - core))
  done
  wait
fi
run() {  # CORE NAME SET LOOKAHEAD
  taskset -c "$1" $BIN/python benchmarks/tabletop_oracle_plans.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
    --plans --degrade "autoencoder:outputs/$2/ae" --instructions "$3" --episodes-per-instruction 3 --seed 1000 \
    --replan-every 32 --track-plan --plan-lookahead "$4" --out "$R/oracle_$2_$3_r32_L$4.json" > "outputs/latent_ceiling_$2_$3_L$4.log" 2>&1
}
{ for set in test_unseen test_seen; do for L in 7 0; do run 0 ae16 $set $L; done; done; } &
{ for set in test_unseen test_seen; do for L in 7 0; do run 1 ae8c8 $set $L; done; done; } &
wait
