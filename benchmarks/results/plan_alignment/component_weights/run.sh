#!/usr/bin/env bash
# The language experts' relative weights at sampling (`component_weights`, session 33, not in the paper), read on
# the shipped composed checkpoint's first plans: tabletop_plan_alignment.py --set component_weights=(V,R) (V: the
# verb phrase, R: the relation), every instruction, 3 episodes, seeds from SEED (default 1000), one set per core
# -> <name>[_seed<SEED>]_<set>.json. ~45 s a set. The sweep ran at seeds 1000; base and w21 also at 2000 and 3000.
#   bash benchmarks/results/plan_alignment/component_weights/run.sh            # the sweep
#   SEED=2000 WEIGHTS="base w21" bash benchmarks/results/plan_alignment/component_weights/run.sh
set -euo pipefail
cd "$(dirname "$0")/../../../.."
R=benchmarks/results/plan_alignment/component_weights
SEED=${SEED:-1000}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
declare -A W=([base]="" [w12]="(1,2)" [w21]="(2,1)" [w31]="(3,1)" [w41]="(4,1)" [w32]="(3,2)")
suffix=$([ "$SEED" = 1000 ] && echo "" || echo "_seed$SEED")
for name in ${WEIGHTS:-base w12 w21 w31 w41 w32}; do
  core=0
  for set in test_seen test_unseen; do
    taskset -c $core .venv/bin/python benchmarks/tabletop_plan_alignment.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
      --instructions $set --episodes-per-instruction 3 --seed "$SEED" ${W[$name]:+--set component_weights=${W[$name]}} \
      --out "$R/${name}${suffix}_$set.json" > /dev/null &
    core=$((1 - core))
  done
  wait
done
