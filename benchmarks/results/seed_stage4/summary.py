"""The shipped rows over training seeds of the fourth world-model stage: pooled success with 95 % Wilson intervals.

    python benchmarks/results/seed_stage4/summary.py   # -> benchmarks/results/seed_stage4/summary.json

Reads the committed full_eval reports: seed 0 is the shipped checkpoint without its gripper prior (benchmarks/results/paper_loop/ and, at
seeds from 2000, wm_push/), the composed seed 1 is session 23's (wm_push/), the rest are run.sh's. Each row pools the
episodes of every training seed at one evaluation seed, so a training seed with more evaluations does not weigh more.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
RESULTS = REPO / "benchmarks" / "results"
HERE = RESULTS / "seed_stage4"
# method -> training seed -> evaluation seed -> report, relative to benchmarks/results
REPORTS = {
    "composed": {
        0: {1000: "paper_loop/full_eval_robodreamer_tabletop_cpu.json", 2000: "wm_push/full_eval_push_motion10_track32_L7_seed2000.json"},
        1: {1000: "wm_push/full_eval_push_motion10_stage_seed1.json"},
        2: {1000: "seed_stage4/full_eval_composed_stage4_seed2.json",
            2000: "seed_stage4/full_eval_composed_stage4_seed2_unseen_seed2000.json"},
    },
    "monolithic": {
        0: {1000: "paper_loop/full_eval_monolithic_tabletop_cpu.json", 2000: "wm_push/full_eval_monolithic_push_motion10_seed2000.json"},
        1: {1000: "seed_stage4/full_eval_monolithic_stage4_seed1.json",
            2000: "seed_stage4/full_eval_monolithic_stage4_seed1_unseen_seed2000.json"},
        2: {1000: "seed_stage4/full_eval_monolithic_stage4_seed2.json",
            2000: "seed_stage4/full_eval_monolithic_stage4_seed2_unseen_seed2000.json"},
    },
}


def results_module():
    spec = importlib.util.spec_from_file_location("tabletop_results", REPO / "benchmarks" / "tabletop_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def pooled(reports: dict = REPORTS) -> dict:
    """{method: {"<set>@<eval seed>": {"per_seed": {seed: [k, n]}, "success": rate}}} over the reports present
    (`reports`: method -> training seed -> evaluation seed -> report, relative to benchmarks/results)."""
    rate = results_module().rate
    out = {}
    for method, seeds in reports.items():
        rows: dict[str, dict] = {}
        for train_seed, evals in seeds.items():
            for eval_seed, rel in evals.items():
                path = RESULTS / rel
                if not path.is_file():
                    continue
                report = json.loads(path.read_text())
                for split in ("test_unseen", "test_seen"):
                    if split in report:
                        s = report[split]["success"]
                        row = rows.setdefault(f"{split}@{eval_seed}", {"per_seed": {}})
                        row["per_seed"][train_seed] = [s["successes"], s["n"]]
        both = [rows[k] for k in ("test_unseen@1000", "test_unseen@2000") if k in rows]
        if len(both) == 2:  # every evaluation of test_unseen, per training seed
            seeds = sorted(set(both[0]["per_seed"]) | set(both[1]["per_seed"]))
            rows["test_unseen@all"] = {"per_seed": {t: [sum(r["per_seed"].get(t, [0, 0])[i] for r in both) for i in (0, 1)]
                                                    for t in seeds}}
        for row in rows.values():
            k, n = (sum(v[i] for v in row["per_seed"].values()) for i in (0, 1))
            row["success"] = rate(k, n)
        out[method] = rows
    return out


def print_rows(summary: dict) -> None:
    for key in sorted({k for rows in summary.values() for k in rows}):
        cells = []
        for method, rows in summary.items():
            if key in rows:
                s = rows[key]["success"]
                seeds = ", ".join(f"s{t}: {k}/{n}" for t, (k, n) in sorted(rows[key]["per_seed"].items()))
                cells.append(f"{method} {s['successes']}/{s['n']} ({100 * s['rate']:.1f} %, "
                             f"[{100 * s['ci95'][0]:.1f}, {100 * s['ci95'][1]:.1f}]; {seeds})")
        print(f"{key}: " + " | ".join(cells))


def main() -> None:
    summary = pooled()
    print_rows(summary)
    (HERE / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"wrote {HERE / 'summary.json'}")


if __name__ == "__main__":
    main()
