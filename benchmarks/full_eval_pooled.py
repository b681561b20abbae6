"""The shipped checkpoints' lerobot-eval success pooled over the README's four episode sets (issue 19): seeds from 1000,
2000 and 3000, and seeds from 1000 with each instruction's own layouts (`--env.layout_seed=instruction`).

    python benchmarks/full_eval_pooled.py robodreamer_tabletop_cpu monolithic_tabletop_cpu [--results DIR ...]

Each set's report is the one `benchmarks/recipes/full_eval_cpu.sh` wrote (its "command" says how):
DIR/full_eval_NAME.json, DIR/seed2000/full_eval_NAME_seed2000.json, DIR/seed3000/full_eval_NAME_seed3000.json and
DIR/layout_seed/full_eval_NAME_layouts.json. Several DIRs (one per training seed, e.g. benchmarks/results and
benchmarks/results/wm_loop_states/seed1) are pooled together. Prints each checkpoint's per-set counts and the pooled
rate with its 95 % Wilson interval, then composed / monolithic on test_unseen when both are named. The episodes of one
set are not independent (instructions of one template share a layout at each seed), so the interval is too narrow.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tabletop_results import rate

RESULTS = Path(__file__).resolve().parent / "results"
SETS = {"1000": "full_eval_{}.json", "2000": "seed2000/full_eval_{}_seed2000.json",
        "3000": "seed3000/full_eval_{}_seed3000.json", "1000 own layouts": "layout_seed/full_eval_{}_layouts.json"}
SPLITS = ("test_unseen", "test_seen")


def pooled(name: str, folders: list[Path]) -> dict[str, dict]:
    """{split: {"sets": {label: (k, n)}, **rate(k, n)}} over the four sets of every folder; a set's label gets its
    folder's name when there are several folders."""
    reports = {}
    for folder in folders:
        for label, pattern in SETS.items():
            path = Path(folder) / pattern.format(name)
            if not path.is_file():
                raise SystemExit(f"{path} is missing: expected full_eval_cpu.sh's report of {name} on seeds {label} "
                                 "(the commands are in the README's Results section).")
            reports[f"{Path(folder).name}: {label}" if len(folders) > 1 else label] = json.loads(path.read_text())
    out = {}
    for split in SPLITS:
        try:
            sets = {label: (r[split]["success"]["successes"], r[split]["success"]["n"]) for label, r in reports.items()}
        except KeyError as missing:
            raise SystemExit(f"a report of {name} has no {split} success ({missing}): expected full_eval_cpu.sh's "
                             "report of both sets.") from None
        out[split] = {"sets": sets, **rate(sum(k for k, _ in sets.values()), sum(n for _, n in sets.values()))}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("names", nargs="+", help="checkpoint names as full_eval_cpu.sh's NAME (e.g. robodreamer_tabletop_cpu)")
    ap.add_argument("--results", type=Path, nargs="+", default=[RESULTS],
                    help="the folder(s) holding the reports (default benchmarks/results); several are pooled")
    args = ap.parse_args()
    table = {name: pooled(name, args.results) for name in args.names}
    for name, splits in table.items():
        for split, p in splits.items():
            sets = ", ".join(f"{label}: {k}/{n}" for label, (k, n) in p["sets"].items())
            low, high = p["ci95"]
            print(f"{name} {split}: {p['successes']}/{p['n']} ({100 * p['rate']:.1f} %, [{100 * low:.1f}, {100 * high:.1f}]) "
                  f"over seeds {sets}")
    if {"robodreamer_tabletop_cpu", "monolithic_tabletop_cpu"} <= table.keys():
        composed, mono = (table[n]["test_unseen"]["rate"] for n in ("robodreamer_tabletop_cpu", "monolithic_tabletop_cpu"))
        print(f"composed / monolithic on test_unseen: {composed / mono:.2f}x" if mono else "monolithic at 0 %: no ratio")


if __name__ == "__main__":
    main()
