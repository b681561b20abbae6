#!/usr/bin/env bash
# Issue 18's first-plan alignment of the shipped checkpoints after the loop-states stage (sessions 35 and 36):
# tabletop_plan_alignment.py on every instruction, 3 episodes, seeds in SEEDS (default 1000 2000 3000; the default
# layouts), for the checkpoints in NAMES (default composed and monolithic), on one core (CORE, default 1), ~45 s a set
# -> alignment_shipped_<name>_seed<seed>_<set>.json, then the pooled fraction of the oracle's. GUIDANCE=G samples at guidance scale G instead of the
# checkpoint's (-> alignment_shipped_<name>_w<G>_seed<seed>_<set>.json). The composed checkpoint was read at 3.0 (its
# guidance before session 35 shipped 2.0) and at 2.0; the monolithic one without GUIDANCE (it ships at 2.0).
#   NAMES=monolithic_tabletop_cpu bash benchmarks/results/wm_loop_states/alignment.sh
#   GUIDANCE=3.0 NAMES=robodreamer_tabletop_cpu bash benchmarks/results/wm_loop_states/alignment.sh
#   GUIDANCE=2.0 NAMES=robodreamer_tabletop_cpu SEEDS=1000 bash benchmarks/results/wm_loop_states/alignment.sh
# STEPS=N samples with N DDIM steps instead of the checkpoint's (-> ..._w<G>_s<N>_...; session 36's sampler screen, read
# at 10 steps, which the checkpoints then shipped; they ship 5 since: GUIDANCE=2.0 STEPS=5 names the shipped reading).
set -euo pipefail
cd "$(dirname "$0")/../../.."
R=benchmarks/results/wm_loop_states
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
TAG=${GUIDANCE:+_w$GUIDANCE}${STEPS:+_s$STEPS}
for name in ${NAMES:-robodreamer_tabletop_cpu monolithic_tabletop_cpu}; do
  for seed in ${SEEDS:-1000 2000 3000}; do
    for set in test_seen test_unseen; do
      taskset -c "${CORE:-1}" .venv/bin/python benchmarks/tabletop_plan_alignment.py --checkpoint checkpoints/$name \
        --instructions $set --episodes-per-instruction 3 --seed $seed ${GUIDANCE:+--set guidance_scale=$GUIDANCE} ${STEPS:+--set num_inference_steps=$STEPS} \
        --out "$R/alignment_shipped_${name}${TAG}_seed${seed}_$set.json" > /dev/null
    done
  done
done
# The pooled reading (issue 18's number): first plans aligned over the oracle's aligned ones, per checkpoint and set.
for name in ${NAMES:-robodreamer_tabletop_cpu monolithic_tabletop_cpu}; do
  for set in test_unseen test_seen; do
    .venv/bin/python - "$name" "$set" "$TAG" ${SEEDS:-1000 2000 3000} <<'PY'
import json, sys
name, split, tag, *seeds = sys.argv[1:]
r = [json.load(open(f"benchmarks/results/wm_loop_states/alignment_shipped_{name}{tag}_seed{s}_{split}.json")) for s in seeds]
k, o, k0, n = (sum(x[f] for x in r) for f in ("aligned", "oracle_aligned", "reference_aligned", "plans"))
print(f"{name}{tag} {split}: {k}/{n} aligned, oracle {o}/{n}, no-change {k0}/{n}: {k / o:.2f} of the oracle's (seeds {' '.join(seeds)})")
PY
  done
done
