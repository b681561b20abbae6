#!/usr/bin/env bash
# The monolithic baseline at guidance scale 2 (session 29). Read paired (run.sh), guidance 2 instead of 3 gains the
# shipped monolithic checkpoint 48 -> 56 and 33 -> 44 of 96 seen (seeds from 1000 and 2000: 31 episodes gained, 12 lost)
# and leaves unseen level (33 -> 42, 37 -> 34: 24 / 18), while the composed one is level on both (seen 42 / 40 over
# two episode ranges and two more training seeds). So the baseline gets its better sampler:
#   1. guidance_scale = 2.0 in checkpoints/monolithic_tabletop_cpu/config.json;
#   2. its full lerobot-eval, as the README's rows are made -> benchmarks/results/full_eval_monolithic_tabletop_cpu.json;
#   3. the fourth stage's training seeds 1 and 2 (outputs/gp/monolithic_seed{1,2}, gripper_prior/run_seeds.sh) the
#      same way -> benchmarks/results/loop_paired/full_eval_monolithic_seed{1,2}_w2.json. ~15 min on two cores.
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/loop_paired
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
$BIN/python benchmarks/recipes/checkpoint_files.py checkpoints/monolithic_tabletop_cpu --set guidance_scale=2.0
taskset -c 0 bash benchmarks/recipes/full_eval_cpu.sh checkpoints/monolithic_tabletop_cpu monolithic_tabletop_cpu 3 &
# shellcheck disable=SC2086  # SHIPPED_LOOP is a list of flags
RESULTS=$R taskset -c 1 bash benchmarks/recipes/full_eval_cpu.sh outputs/gp/monolithic_seed1 monolithic_seed1_w2 3 \
  $SHIPPED_LOOP --policy.guidance_scale=2.0 &
wait
core=0
for set in test_unseen test_seen; do
  # shellcheck disable=SC2086
  RESULTS=$R SETS=$set taskset -c $core bash benchmarks/recipes/full_eval_cpu.sh outputs/gp/monolithic_seed2 \
    "monolithic_seed2_w2_$set" 3 $SHIPPED_LOOP --policy.guidance_scale=2.0 &
  core=$((1 - core))
done
wait
# the three training seeds pooled, against the same seeds at guidance 3 (gripper_prior/run_seeds.sh) -> summary_monolithic_w2.json
$BIN/python - <<'PY'
import json
from pathlib import Path

R, G = Path("benchmarks/results/loop_paired"), Path("benchmarks/results/gripper_prior")
def count(paths, split):
    for path in paths:
        report = json.loads(Path(path).read_text())
        if split in report:
            return report[split]["success"]["successes"], report[split]["success"]["n"]
    raise SystemExit(f"no {split} in {paths}")
rows = {
    "guidance_2": {0: ["benchmarks/results/full_eval_monolithic_tabletop_cpu.json"], 1: [R / "full_eval_monolithic_seed1_w2.json"],
                   2: [R / "full_eval_monolithic_seed2_w2_test_unseen.json", R / "full_eval_monolithic_seed2_w2_test_seen.json"]},
    "guidance_3": {0: [G / "full_eval_monolithic_held_gripper.json"], 1: [G / "full_eval_monolithic_seed1_held_gripper.json"],
                   2: [G / "full_eval_monolithic_seed2_held_gripper.json"]},
}
summary = {}
for name, seeds in rows.items():
    summary[name] = {}
    for split in ("test_unseen", "test_seen"):
        per_seed = {seed: count(paths, split) for seed, paths in seeds.items()}
        summary[name][split] = {"per_seed": per_seed, "pooled": [sum(k for k, _ in per_seed.values()), sum(n for _, n in per_seed.values())]}
(R / "summary_monolithic_w2.json").write_text(json.dumps(summary, indent=2) + "\n")
print(json.dumps({k: {s: v[s]["pooled"] for s in v} for k, v in summary.items()}))
PY
