"""One component per training clip against the paper's hybrid objective, over training seeds of the fourth stage.

    python benchmarks/results/one_component/summary.py   # -> benchmarks/results/one_component/summary.json

Pools, per objective, the training seeds' closed-loop success (full_eval reports: every instruction, 3 episodes, seeds
from 1000, the shipped loop, without and with the gripper prior) and first-plan alignment (tabletop_plan_alignment.py, the same episodes), with 95 %
Wilson intervals. The hybrid rows are the shipped composed checkpoint (seed 0) and seed_stage4's seeds 1 and 2; the
one-component rows are run.sh's. Training wall clock comes from each run's train.log when it is still under outputs/
(training_seconds.json keeps what was read).
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
RESULTS = REPO / "benchmarks" / "results"
HERE = RESULTS / "one_component"
SPLITS = ("test_unseen", "test_seen")
# objective -> training seed -> (full_eval report, alignment report pattern with {split}, training run under outputs/)
RUNS = {
    "hybrid": {
        0: ("paper_loop/full_eval_robodreamer_tabletop_cpu.json", "wm_push/plan_alignment_robodreamer_tabletop_cpu_{split}.json",
            "wm_push_motion10"),
        1: ("wm_push/full_eval_push_motion10_stage_seed1.json", "one_component/plan_alignment_hybrid_seed1_{split}.json",
            "wm_push_motion10_s1"),
        2: ("seed_stage4/full_eval_composed_stage4_seed2.json", "one_component/plan_alignment_hybrid_seed2_{split}.json",
            "wm_push_motion10_s2"),
    },
    "one_component": {
        s: (f"one_component/full_eval_one_component_seed{s}.json",
            f"one_component/plan_alignment_one_component_seed{s}_{{split}}.json", f"wm_one_s{s}") for s in (0, 1)
    },
    # the closed loop with the gripper prior (run_prior.sh; the hybrid's from gripper_prior/); alignment is the world
    # model's, which the prior does not touch
    "hybrid_held_gripper": {
        0: ("full_eval_robodreamer_tabletop_cpu.json", "", "wm_push_motion10"),
        1: ("gripper_prior/full_eval_composed_seed1_held_gripper.json", "", "wm_push_motion10_s1"),
        2: ("gripper_prior/full_eval_composed_seed2_held_gripper.json", "", "wm_push_motion10_s2"),
    },
    "one_component_held_gripper": {
        s: (f"one_component/full_eval_one_component_seed{s}_held_gripper.json", "", f"wm_one_s{s}") for s in (0, 1)
    },
}


def rate(k: int, n: int) -> dict:
    spec = importlib.util.spec_from_file_location("tabletop_results", REPO / "benchmarks" / "tabletop_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.rate(k, n)


def training_seconds(run: str) -> float | None:
    """The tqdm total of the run's last training bar ("700/700 [15:06<00:00"), if its log is still there."""
    log = REPO / "outputs" / run / "train.log"
    if not log.is_file():
        return None
    bars = re.findall(r"(\d+)/\1 \[(?:(\d+):)?(\d+):(\d+)<", log.read_text(errors="replace"))
    if not bars:
        return None
    _, h, m, s = bars[-1]
    return 3600 * int(h or 0) + 60 * int(m) + int(s)


def main() -> None:
    times_path = HERE / "training_seconds.json"
    times = json.loads(times_path.read_text()) if times_path.is_file() else {}
    summary: dict = {}
    for objective, seeds in RUNS.items():
        rows: dict = {"per_seed": {}}
        for seed, (evals, align, run) in seeds.items():
            cell: dict = {}
            path = RESULTS / evals
            if path.is_file():
                report = json.loads(path.read_text())
                for split in SPLITS:
                    if split in report:
                        cell[f"success_{split}"] = [report[split]["success"]["successes"], report[split]["success"]["n"]]
            for split in SPLITS if align else ():
                path = RESULTS / align.format(split=split)
                if path.is_file():
                    report = json.loads(path.read_text())
                    cell[f"aligned_{split}"] = [report["aligned"], report["plans"]]
                    cell[f"oracle_aligned_{split}"] = [report["oracle_aligned"], report["plans"]]
            seconds = training_seconds(run)
            if seconds is not None:
                times[run] = seconds
            if run in times:
                cell["training_seconds"] = times[run]
            rows["per_seed"][seed] = cell
        for key in [f"{m}_{s}" for m in ("success", "aligned") for s in SPLITS]:
            cells = [c[key] for c in rows["per_seed"].values() if key in c]
            if cells:
                rows[key] = rate(sum(k for k, _ in cells), sum(n for _, n in cells))
        for split in SPLITS:
            cells = [c for c in rows["per_seed"].values() if f"aligned_{split}" in c]
            if cells:
                rows[f"aligned_over_oracle_{split}"] = (sum(c[f"aligned_{split}"][0] for c in cells)
                                                        / sum(c[f"oracle_aligned_{split}"][0] for c in cells))
        summary[objective] = rows
    times_path.write_text(json.dumps(times, indent=2) + "\n")
    for objective, rows in summary.items():
        print(objective)
        for seed, cell in rows["per_seed"].items():
            print(f"  seed {seed}: " + ", ".join(f"{k} {v}" for k, v in cell.items()))
        for key, v in rows.items():
            if key != "per_seed":
                print(f"  pooled {key}: " + (f"{v['successes']}/{v['n']} ({100 * v['rate']:.1f} %, "
                                             f"[{100 * v['ci95'][0]:.1f}, {100 * v['ci95'][1]:.1f}])"
                                             if isinstance(v, dict) else f"{v:.3f}"))
    (HERE / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"wrote {HERE / 'summary.json'}")


if __name__ == "__main__":
    main()
