#!/usr/bin/env bash
# The learned plan verifier (session 37, not in the paper): train it from the IDM's demonstrations into copies of
# both shipped checkpoints, then read it where it counts.
#   bash benchmarks/results/plan_verifier/run.sh train   # copies of both checkpoints in OUT + the verifier (~9 min, one core)
#   bash benchmarks/results/plan_verifier/run.sh align   # issue 18: first plans of both copies, three sets (two cores)
#   SEED=1000 bash benchmarks/results/plan_verifier/run.sh paired   # the closed loop, paired against the shipped checkpoint
# OUT (default outputs/plan_verifier) holds the copies (OUT=checkpoints reads the shipped ones with align); DATA (default outputs/idm3/data, demos_cpu.sh's 2,000
# demonstrations) the demonstrations; SAMPLES (default 8) the plans per re-plan; STEPS (default 2000) its steps.
# The reports go to benchmarks/results/plan_verifier/: alignment_<name>_seed<seed>_<set>.json and
# paired_seed<seed>_layouts_<set>.json (each instruction's own layouts).
set -euo pipefail
cd "$(dirname "$0")/../../.."
R=benchmarks/results/plan_verifier
OUT=${OUT:-outputs/plan_verifier}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
case "${1:-}" in
  train)
    mkdir -p "$OUT"
    for name in robodreamer_tabletop_cpu monolithic_tabletop_cpu; do
      rm -rf "${OUT:?}/$name" && cp -r "checkpoints/$name" "$OUT/$name"
    done
    taskset -c "${CORE:-0}" .venv/bin/python -m lerobot_robodreamer.plan_verifier_training --dataset.root "${DATA:-outputs/idm3/data}" \
      --checkpoint "$OUT/robodreamer_tabletop_cpu" --checkpoint "$OUT/monolithic_tabletop_cpu" \
      --samples "${SAMPLES:-8}" --steps "${STEPS:-2000}" --batch-size 32 --seed 0 --log "$R/verifier_training.json"
    ;;
  align)
    for name in robodreamer_tabletop_cpu monolithic_tabletop_cpu; do
      core=0
      for set in test_seen test_unseen; do
        (for seed in 1000 2000 3000; do
          taskset -c $core .venv/bin/python benchmarks/tabletop_plan_alignment.py --checkpoint "$OUT/$name" --instructions $set \
            --episodes-per-instruction 3 --seed $seed --out "$R/alignment_${name}_seed${seed}_$set.json" > /dev/null
        done) &
        core=$((1 - core))
      done
      wait
    done
    for name in robodreamer_tabletop_cpu monolithic_tabletop_cpu; do
      for set in test_unseen test_seen; do
        .venv/bin/python - "$R" "$name" "$set" <<'PY'
import json, sys
r, name, split = sys.argv[1:]
x = [json.load(open(f"{r}/alignment_{name}_seed{s}_{split}.json")) for s in (1000, 2000, 3000)]
k, o, n = (sum(d[f] for d in x) for f in ("aligned", "oracle_aligned", "plans"))
print(f"{name} {split}: {k}/{n} aligned, oracle {o}/{n}: {k / o:.2f} of the oracle's (seeds 1000 2000 3000)")
PY
      done
    done
    ;;
  paired)
    core=0
    for set in test_seen test_unseen; do
      taskset -c $core .venv/bin/python benchmarks/tabletop_paired_loop.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
        --checkpoint-b "$OUT/robodreamer_tabletop_cpu" --instructions $set --episodes-per-instruction 3 \
        --seed "${SEED:-1000}" --layout-seed instruction --out "$R/paired_seed${SEED:-1000}_layouts_$set.json" > /dev/null &
      core=$((1 - core))
    done
    wait
    ;;
  *) echo "usage: $0 train|align|paired" >&2; exit 2 ;;
esac
