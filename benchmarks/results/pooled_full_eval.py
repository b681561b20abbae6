"""One checkpoint's lerobot-eval success pooled over the four episode sets of the README (issue 19): seeds from 1000,
2000 and 3000, and seeds from 1000 with each instruction's own layouts (`--env.layout_seed=instruction`).

    python benchmarks/results/pooled_full_eval.py robodreamer_tabletop_cpu monolithic_tabletop_cpu [--results DIR]

Each set's report is the one `benchmarks/recipes/full_eval_cpu.sh` wrote (the commands are in each report's
"command"): DIR/full_eval_NAME.json, DIR/seed2000/full_eval_NAME_seed2000.json, DIR/seed3000/full_eval_NAME_seed3000.json
and DIR/layout_seed/full_eval_NAME_layouts.json. Prints, per checkpoint and split, each set's count and the pooled one
with its 95 % Wilson interval (the episodes of one set are not independent: a layout is shared within a template, so
the interval is narrower than it should be), then composed / monolithic on test_unseen when both are given.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

RESULTS = Path(__file__).resolve().parent
SETS = {"1000": "full_eval_{}.json", "2000": "seed2000/full_eval_{}_seed2000.json",
        "3000": "seed3000/full_eval_{}_seed3000.json", "1000, layouts": "layout_seed/full_eval_{}_layouts.json"}
SPLITS = ("test_unseen", "test_seen")


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of k successes in n trials."""
    p = k / n
    centre, half = p + z * z / (2 * n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n)


def pooled(name: str, results: Path = RESULTS) -> dict[str, dict]:
    """{split: {"sets": {set: (k, n)}, "successes": k, "n": n, "rate": r, "ci95": (lo, hi)}} over the four sets."""
    reports = {}
    for label, pattern in SETS.items():
        path = results / pattern.format(name)
        if not path.is_file():
            raise SystemExit(f"{path} is missing: run the command in the README's Results section for seeds {label}.")
        reports[label] = json.loads(path.read_text())
    out = {}
    for split in SPLITS:
        sets = {label: (r[split]["success"]["successes"], r[split]["success"]["n"]) for label, r in reports.items()}
        k, n = sum(s[0] for s in sets.values()), sum(s[1] for s in sets.values())
        out[split] = {"sets": sets, "successes": k, "n": n, "rate": k / n, "ci95": wilson(k, n)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("names", nargs="+", help="checkpoint names as full_eval_cpu.sh's NAME (e.g. robodreamer_tabletop_cpu)")
    ap.add_argument("--results", type=Path, default=RESULTS, help="the folder holding the reports (benchmarks/results)")
    args = ap.parse_args()
    table = {name: pooled(name, args.results) for name in args.names}
    for name, splits in table.items():
        for split, p in splits.items():
            sets = ", ".join(f"{label}: {k}/{n}" for label, (k, n) in p["sets"].items())
            lo, hi = p["ci95"]
            print(f"{name} {split}: {p['successes']}/{p['n']} ({100 * p['rate']:.1f} %, [{100 * lo:.1f}, {100 * hi:.1f}]) "
                  f"over seeds {sets}")
    if {"robodreamer_tabletop_cpu", "monolithic_tabletop_cpu"} <= table.keys():
        c, m = (table[n]["test_unseen"]["rate"] for n in ("robodreamer_tabletop_cpu", "monolithic_tabletop_cpu"))
        print(f"composed / monolithic on test_unseen: {c / m:.2f}x")


if __name__ == "__main__":
    main()
