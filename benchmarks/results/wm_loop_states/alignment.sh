#!/usr/bin/env bash
# Issue 18's first-plan alignment of the shipped checkpoints after the loop-states stage (session 35):
# tabletop_plan_alignment.py on every instruction, 3 episodes, seeds in SEEDS (default 1000 2000 3000; the default
# layouts), for the checkpoints in NAMES (default composed and monolithic), on one core (CORE, default 1), ~45 s a set
# -> alignment_shipped_<name>_seed<seed>_<set>.json. GUIDANCE=G samples at guidance scale G instead of the
# checkpoint's (-> alignment_shipped_<name>_w<G>_seed<seed>_<set>.json). The composed checkpoint was read at 3.0 (its
# guidance before session 35 shipped 2.0) and at 2.0; the monolithic one without GUIDANCE (it ships at 2.0).
#   NAMES=monolithic_tabletop_cpu bash benchmarks/results/wm_loop_states/alignment.sh
#   GUIDANCE=3.0 NAMES=robodreamer_tabletop_cpu bash benchmarks/results/wm_loop_states/alignment.sh
#   GUIDANCE=2.0 NAMES=robodreamer_tabletop_cpu SEEDS=1000 bash benchmarks/results/wm_loop_states/alignment.sh
set -euo pipefail
cd "$(dirname "$0")/../../.."
R=benchmarks/results/wm_loop_states
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
TAG=${GUIDANCE:+_w$GUIDANCE}
for name in ${NAMES:-robodreamer_tabletop_cpu monolithic_tabletop_cpu}; do
  for seed in ${SEEDS:-1000 2000 3000}; do
    for set in test_seen test_unseen; do
      taskset -c "${CORE:-1}" .venv/bin/python benchmarks/tabletop_plan_alignment.py --checkpoint checkpoints/$name \
        --instructions $set --episodes-per-instruction 3 --seed $seed ${GUIDANCE:+--set guidance_scale=$GUIDANCE} \
        --out "$R/alignment_shipped_${name}${TAG}_seed${seed}_$set.json" > /dev/null
    done
  done
done
