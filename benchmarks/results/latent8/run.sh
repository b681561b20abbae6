#!/usr/bin/env bash
# The 8 x 8 x 8 latent world model (benchmarks/recipes/world_model_latent8_cpu.sh) read against the shipped 4 x 8 x 8
# chain, stage by stage and in the closed loop (session 31). Every read is on the same episodes as the shipped
# chain's own numbers: every instruction, 3 episodes, seeds from 1000.
#   align STAGE...   first-plan alignment (tabletop_plan_alignment.py) of a stage's checkpoint, both sets, one per
#                    core -> align_<stage>_<set>.json. Stages: s1 s2 (their step-3000 checkpoints), s3c s3m s4c s4m
#                    (last), and the assembled robodreamer_tabletop_cpu / monolithic_tabletop_cpu (outputs/l8/NAME).
#                    The 4 x 8 x 8 chain's: stage 1 11/96 seen, 12/93 unseen (plan_alignment/latent_mono_3000_*);
#                    stage 2 39/96, 33/93 (plan_alignment/mono_roles2_tf_3000_*); stage 3 composed 50/96, 42/93
#                    (commit e8f8c84); shipped (stage 4) 62/96, 43/93 (wm_push/plan_alignment_robodreamer_tabletop_cpu_*).
#   paired NAME      the closed loop, shipped checkpoints/NAME (A) against outputs/l8/NAME (B), paired
#                    (tabletop_paired_loop.py --checkpoint-b), both sets, one per core -> paired_<NAME>[_seedS]_<set>.json
#                    (SEED, default 1000).
# CORES (default "0 1"): the cores of the two sets' runs; CORES="1 1" reads a stage on core 1 while core 0 trains.
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/latent8
SEED=${SEED:-1000}
read -r -a CORE <<< "${CORES:-0 1}"
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
checkpoint() {  # STAGE -> its checkpoint folder
  case $1 in
    s1|s2) echo "outputs/l8/$1/train/checkpoints/003000/pretrained_model" ;;
    s3c|s3m|s4c|s4m) echo "outputs/l8/$1/train/checkpoints/last/pretrained_model" ;;
    *) echo "outputs/l8/$1" ;;
  esac
}
mode=${1:?usage: run.sh align STAGE... | run.sh paired NAME}
shift
if [ "$mode" = align ]; then
  for stage in "$@"; do
    i=0
    for set in test_seen test_unseen; do
      taskset -c "${CORE[$i]}" $BIN/python benchmarks/tabletop_plan_alignment.py --checkpoint "$(checkpoint "$stage")" \
        --instructions $set --episodes-per-instruction 3 --seed 1000 --out "$R/align_${stage}_$set.json" \
        > "outputs/l8/align_${stage}_$set.log" 2>&1 &
      i=1
    done
    wait
  done
elif [ "$mode" = paired ]; then
  suffix=$([ "$SEED" = 1000 ] && echo "" || echo "_seed$SEED")
  i=0
  for set in test_seen test_unseen; do
    taskset -c "${CORE[$i]}" $BIN/python benchmarks/tabletop_paired_loop.py --checkpoint "checkpoints/$1" \
      --checkpoint-b "outputs/l8/$1" --instructions $set --episodes-per-instruction 3 --seed "$SEED" \
      --out "$R/paired_$1${suffix}_$set.json" > "outputs/l8/paired_$1${suffix}_$set.log" 2>&1 &
    i=1
  done
  wait
else
  echo "unknown mode $mode: align or paired" >&2; exit 2
fi
