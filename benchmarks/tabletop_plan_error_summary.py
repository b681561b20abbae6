"""Compare `tabletop_oracle_plans.py --plan-error` reports, episode by episode.

Each report scores every evaluation episode's first plan against the oracle plan (MSE over the pixels the
oracle changes, per plan frame). Two reports of the same recipe hold the same episodes with the same
sampling noise (one generator per episode, seeded by the episode's seed), so the difference between two
world models or two sampler settings is best read paired: per episode, then averaged with a 95 % interval.

    python benchmarks/tabletop_plan_error_summary.py benchmarks/results/plan_error_cpu/*.json \
        --against benchmarks/results/plan_error_cpu/robodreamer_s0_step2000_w0.json

prints, per report, its mean per frame on each set, its and the no-change plan's mean over episodes, and its paired difference to the no-change plan and
to each ``--against`` report.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path


def episode_means(report: dict, plan: str = "model") -> dict[tuple[str, str, int], float]:
    """(set, instruction, seed) -> mean over plan frames of the changed-pixel MSE of `plan` ("model" or "no_change")."""
    out = {}
    for split, block in report["plan_error"].items():
        for ep in block["episodes"]:
            values = [v for v in ep[plan]["mse_changed"] if v is not None]
            if values:
                out[(split, ep["instruction"], ep["seed"])] = sum(values) / len(values)
    return out


def paired_difference(a: dict, b: dict) -> dict:
    """Mean of a - b over the episodes both hold, with a normal 95 % interval half-width."""
    keys = sorted(set(a) & set(b))
    if len(keys) < 2:
        raise ValueError(f"need at least 2 common episodes to compare, got {len(keys)}: are both reports of the same recipe?")
    d = [a[k] - b[k] for k in keys]
    mean = sum(d) / len(d)
    sd = math.sqrt(sum((x - mean) ** 2 for x in d) / (len(d) - 1))
    return {"mean": mean, "ci95_half": 1.96 * sd / math.sqrt(len(d)), "episodes": len(d)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("reports", nargs="+", type=Path)
    ap.add_argument("--against", nargs="*", type=Path, default=[], help="also print each report's paired difference to these")
    args = ap.parse_args()
    loaded = {p: json.loads(p.read_text()) for p in [*args.reports, *args.against]}
    for p in args.reports:
        report = loaded[p]
        if "plan_error" not in report:
            raise SystemExit(f"{p}: no 'plan_error' section; write it with tabletop_oracle_plans.py --plan-error")
        frames = {s: " ".join(f"{v:.3f}" for v in b["per_frame"]["model_mse_changed"]) for s, b in report["plan_error"].items()}
        model, still = episode_means(report), episode_means(report, "no_change")
        vs = [("no-change", paired_difference(model, still))]
        vs += [(o.stem, paired_difference(model, episode_means(loaded[o]))) for o in args.against if o != p]
        print(f"{p.stem} (w={report.get('guidance_scale', 'as trained')}, {report.get('num_inference_steps', 'default')} DDIM steps): "
              + "; ".join(f"{s} {f}" for s, f in frames.items())
              + f"; mean over episodes {sum(model.values()) / len(model):.3f}, no-change plan {sum(still.values()) / len(still):.3f}")
        for name, d in vs:
            print(f"    - {name}: {d['mean']:+.4f} +/- {d['ci95_half']:.4f} ({d['episodes']} episodes)")


if __name__ == "__main__":
    main()
