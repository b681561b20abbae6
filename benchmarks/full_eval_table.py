"""The shipped checkpoints side by side: one Markdown table (and a plot) from the full lerobot-eval reports.

    python benchmarks/full_eval_table.py [--plot docs/results/full_eval.png]

Reads every `benchmarks/results/full_eval_<name>.json` written by `benchmarks/recipes/full_eval_cpu.sh` (all
instructions of test_unseen and test_seen, the same lerobot-eval command for every policy type) and prints one row
per checkpoint with 95 % Wilson intervals, then the paper's two test_unseen claims as measured: composed >= 1.3 x
monolithic, and composed > Image-BC. Nothing is asserted: a claim that does not hold is printed as such.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
RESULTS = REPO / "benchmarks" / "results"
LABELS = {  # the paper's rows, in its order; other reports follow under their own names
    "robodreamer_tabletop_cpu": "RoboDreamer, composed (checkpoints/robodreamer_tabletop_cpu)",
    "monolithic_tabletop_cpu": "RoboDreamer w/o composition (checkpoints/monolithic_tabletop_cpu)",
    "image_bc_tabletop_cpu": "Image-BC (checkpoints/image_bc_tabletop_cpu)",
}


def load_reports(results: Path = RESULTS) -> dict[str, dict]:
    """{name: report} for every full_eval_<name>.json, the paper's rows first."""
    found = {p.stem.removeprefix("full_eval_"): json.loads(p.read_text()) for p in sorted(results.glob("full_eval_*.json"))}
    for name, report in found.items():
        for split in ("test_unseen", "test_seen"):
            if split not in report or "success" not in report[split]:
                raise SystemExit(f"{results}/full_eval_{name}.json: expected a '{split}' entry with 'success' "
                                 "(written by benchmarks/recipes/full_eval_cpu.sh)")
    order = [n for n in LABELS if n in found] + [n for n in found if n not in LABELS]
    return {n: found[n] for n in order}


def _cell(entry: dict) -> str:
    s = entry["success"]
    low, high = s["ci95"]
    return f"{s['successes']}/{s['n']} ({100 * s['rate']:.1f} %, [{100 * low:.1f}, {100 * high:.1f}])"


def markdown(reports: dict[str, dict]) -> str:
    lines = ["| checkpoint | success, test_unseen (95 % CI) | success, test_seen (95 % CI) | progress, unseen / seen "
             "| eval_ep_s, unseen |", "|---|---|---|---|---|"]
    for name, r in reports.items():
        u, s = r["test_unseen"], r["test_seen"]
        lines.append(f"| {LABELS.get(name, name)} | {_cell(u)} | {_cell(s)} | {u['progress']:.3f} / {s['progress']:.3f} "
                     f"| {u['eval_ep_s']:.1f} |")
    return "\n".join(lines)


def claims(reports: dict[str, dict]) -> list[str]:
    """The paper's test_unseen claims, as measured on these reports (only those whose rows are present)."""
    rate = {n: r["test_unseen"]["success"]["rate"] for n, r in reports.items()}
    ci = {n: r["test_unseen"]["success"]["ci95"] for n, r in reports.items()}
    # A point estimate that holds while the intervals overlap is no measured difference: say both.
    apart = lambda a, b: ("the 95 % intervals overlap: not a measured difference"
                          if ci[a][0] <= ci[b][1] and ci[b][0] <= ci[a][1] else "the 95 % intervals are apart")
    out = []
    composed = rate.get("robodreamer_tabletop_cpu")
    if composed is None:
        return out
    if "monolithic_tabletop_cpu" in rate:
        mono = rate["monolithic_tabletop_cpu"]
        ratio = "undefined (monolithic 0 %)" if mono == 0 else f"{composed / mono:.2f}x"
        holds = composed >= 1.3 * mono and composed > 0
        out.append(f"composed >= 1.3 x monolithic on test_unseen: point estimate {'holds' if holds else 'does not hold'} "
                   f"({100 * composed:.1f} % vs {100 * mono:.1f} %, ratio {ratio}; "
                   f"{apart('robodreamer_tabletop_cpu', 'monolithic_tabletop_cpu')})")
    if "image_bc_tabletop_cpu" in rate:
        bc = rate["image_bc_tabletop_cpu"]
        out.append(f"composed > Image-BC on test_unseen: point estimate {'holds' if composed > bc else 'does not hold'} "
                   f"({100 * composed:.1f} % vs {100 * bc:.1f} %; {apart('robodreamer_tabletop_cpu', 'image_bc_tabletop_cpu')})")
    return out


def plot(reports: dict[str, dict], path: Path,
         title: str = "shipped CPU checkpoints, every instruction, 95 % Wilson intervals") -> None:
    """Success bars per checkpoint and split; each report needs {split: {"success": {"rate", "ci95"}}}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2))
    width = 0.38
    for k, split in enumerate(("test_unseen", "test_seen")):
        xs = [i + (k - 0.5) * width for i in range(len(reports))]
        rates = [100 * r[split]["success"]["rate"] for r in reports.values()]
        err = [[rate - 100 * r[split]["success"]["ci95"][0] for rate, r in zip(rates, reports.values())],
               [100 * r[split]["success"]["ci95"][1] - rate for rate, r in zip(rates, reports.values())]]
        ax.bar(xs, rates, width, yerr=err, capsize=3, label=split)
    ax.set_xticks(range(len(reports)), [n.removesuffix("_tabletop_cpu") for n in reports])
    ax.set_ylabel("lerobot-eval success (%)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--results", type=Path, default=RESULTS, help="folder holding full_eval_<name>.json")
    ap.add_argument("--plot", type=Path, default=None, help="also draw the success bars here (needs matplotlib)")
    args = ap.parse_args()
    reports = load_reports(args.results)
    if not reports:
        raise SystemExit(f"no full_eval_*.json in {args.results}: run benchmarks/recipes/full_eval_cpu.sh first")
    print(markdown(reports))
    for line in claims(reports):
        print("-", line)
    if args.plot:
        plot(reports, args.plot)
        print("wrote", args.plot)


if __name__ == "__main__":
    main()
