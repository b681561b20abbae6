"""How fast does oracle-plan success fall as the plans get worse? Success against plan error, one plot.

    python benchmarks/tabletop_plan_tolerance.py benchmarks/results/tabletop_oracle_plans_idm_cpu.json \
        --plot docs/results/plan_tolerance.png

Reads `tabletop_oracle_plans.py` reports: ``plans.oracle`` (exact oracle plans, error 0), the degraded runs
``plans.oracle_noise:S`` / ``plans.oracle_blur:S`` (each with the mean squared error of its plans against the
exact oracle plans, [-1, 1] pixels, every re-plan), and ``plans.model`` (the checkpoint's own world model),
placed at the error of its first plans (``plan_error``, from ``--plan-error``). Prints a table and draws
success (95 % Wilson) against plan error per set.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def points(report: dict) -> list[dict]:
    """One row per closed-loop run and set: name, set, plan MSE, successes, n, Wilson interval."""
    rows = []
    for name, per_set in report["plans"].items():
        if name == "expert":
            continue
        for split, r in per_set.items():
            if name == "oracle":
                mse = 0.0
            elif name == "model":
                errors = report.get("plan_error", {}).get(split)
                if errors is None:
                    continue  # the model's plans without --plan-error have no error to place them at
                per_frame = errors["per_frame"]["model_mse"]
                mse = sum(per_frame) / len(per_frame)
            else:
                mse = r["plan_mse"]
            s = r["success"]
            rows.append({"plans": name, "set": split, "plan_mse": mse, "successes": s["successes"], "n": s["n"], "ci95": s["ci95"]})
    return sorted(rows, key=lambda row: (row["set"], row["plan_mse"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("reports", nargs="+", type=Path)
    ap.add_argument("--plot", type=Path, default=None)
    args = ap.parse_args()
    rows = [row for path in args.reports for row in points(json.loads(path.read_text()))]
    print(f"{'set':<12} {'plans':<18} {'plan MSE':>9}  success")
    for row in rows:
        print(f"{row['set']:<12} {row['plans']:<18} {row['plan_mse']:9.4f}  {row['successes']}/{row['n']} "
              f"[{100 * row['ci95'][0]:.0f}, {100 * row['ci95'][1]:.0f}] %")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        for split in sorted({row["set"] for row in rows}):
            mine = [row for row in rows if row["set"] == split]
            for kind, marker in (("oracle", "o"), ("noise", "s"), ("blur", "^"), ("autoencoder", "D"), ("model", "*")):
                group = [row for row in mine if row["plans"] == kind or row["plans"].startswith(f"oracle_{kind}")]
                if not group:
                    continue
                x = [row["plan_mse"] for row in group]
                y = [100 * row["successes"] / row["n"] for row in group]
                err = [[y_ - 100 * row["ci95"][0] for y_, row in zip(y, group)], [100 * row["ci95"][1] - y_ for y_, row in zip(y, group)]]
                ax.errorbar(x, y, yerr=err, fmt=marker, capsize=3, label=f"{split}: {kind}")
        ax.set_xscale("symlog", linthresh=1e-3)  # blur errors are two orders of magnitude below noise errors
        ax.set_xlabel("plan error: MSE against the exact oracle plan ([-1, 1] pixels), symlog")
        ax.set_ylabel("closed-loop success (%)")
        ax.set_ylim(-5, 105)
        ax.legend(fontsize=7)
        ax.set_title("Inverse dynamics on imperfect plans")
        fig.tight_layout()
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
