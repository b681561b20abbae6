"""Learning curves of world models: plan alignment (and the grounding probe) against CPU-minutes of training.

    python benchmarks/world_model_curve.py --run composed=outputs/wm_composed --run monolithic=outputs/wm_mono \
        [--sets test_seen,test_unseen] [--episodes-per-instruction 1] [--probe-data outputs/grounding/test_unseen] \
        --out benchmarks/results/world_model_curve.json [--plot docs/results/world_model_curve.png]

A run is an ``OUT`` folder of `benchmarks/recipes/world_model_cpu.sh`: its ``train/checkpoints/<step>/`` and
``train.log``. For every saved checkpoint of every run this scores first plans with
`tabletop_plan_alignment.py` (same episodes and seeds for all: ``--seed`` + k for episode k of an instruction),
with the no-change and oracle references, and, with ``--probe-data``, runs `tabletop_grounding_probe.py` on the
held-out demonstrations there (the moved-block and reference-block gaps). The x axis is the minutes of
lerobot-train from its first step to the checkpoint's step, read from its progress bar; a recipe run is
pinned to one core with its data worker, so these are CPU-minutes of one core. Each checkpoint's reports are
kept beside it (``alignment_<set>.json``, ``grounding.json``) and reused by a later call. Measures; asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

PROGRESS = re.compile(r"\|\s*(\d+)/\d+ \[((?:\d+:)?\d+:\d+)<")  # tqdm: "| 2753/4000 [56:16<22:20"


def minutes_at_steps(log: Path) -> dict[int, float]:
    """{step: minutes since the start of training}, from lerobot-train's progress bar (its log lines round the step
    to "1K", "2K" past 999)."""
    out = {0: 0.0}
    for step, elapsed in PROGRESS.findall(log.read_text(errors="replace").replace("\r", "\n")):
        parts = [int(x) for x in elapsed.split(":")]
        seconds = parts[-1] + 60 * parts[-2] + (3600 * parts[-3] if len(parts) == 3 else 0)
        out[int(step)] = seconds / 60
    return out


def minutes_at(step: int, table: dict[int, float]) -> float | None:
    """Minutes at `step`, linearly between the nearest logged steps (None past the last one)."""
    below = max((s for s in table if s <= step), default=None)
    above = min((s for s in table if s >= step), default=None)
    if below is None or above is None:
        return None
    if above == below:
        return table[below]
    return table[below] + (table[above] - table[below]) * (step - below) / (above - below)


def checkpoints(run: Path) -> list[tuple[int, Path]]:
    root = run / "train" / "checkpoints"
    found = [(int(p.name), p / "pretrained_model") for p in root.iterdir() if p.name.isdigit()] if root.is_dir() else []
    if not found:
        raise SystemExit(f"{run}: no checkpoints under {root} (a benchmarks/recipes/world_model_cpu.sh OUT folder?)")
    return sorted(found)


def alignment(ckpt: Path, split: str, episodes: int, seed: int) -> dict:
    out = ckpt / f"alignment_{split}_e{episodes}_s{seed}.json"
    if not out.is_file():
        import tabletop_plan_alignment

        tabletop_plan_alignment.main(["--checkpoint", str(ckpt), "--instructions", split,
                                      "--episodes-per-instruction", str(episodes), "--seed", str(seed), "--out", str(out)])
    report = json.loads(out.read_text())
    return {k: report[k] for k in ("plans", "aligned", "reference_aligned", "oracle_aligned")}


def grounding(ckpt: Path, data: Path, samples: int) -> dict:
    out = ckpt / f"grounding_{data.name}_{samples}.json"
    if not out.is_file():
        subprocess.run([sys.executable, str(REPO / "benchmarks" / "tabletop_grounding_probe.py"), "--checkpoint", str(ckpt),
                        "--data", str(data), "--samples", str(samples), "--out", str(out)], check=True)
    gaps = next(iter(json.loads(out.read_text())["checkpoints"].values()))["gaps"]
    return {k: {"relative": v["relative"], "ci95_relative": v["ci95_relative"]} for k, v in gaps.items()}


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = result["sets"]
    probe = any("grounding" in p for r in result["runs"].values() for p in r["points"])
    fig, axes = plt.subplots(1, len(sets) + int(probe), figsize=(4.2 * (len(sets) + int(probe)), 3.4), squeeze=False)
    for ax, split in zip(axes[0], sets):
        for label, run in result["runs"].items():
            pts = [p for p in run["points"] if p["minutes"] is not None]
            ax.plot([p["minutes"] for p in pts], [p[split]["aligned"] / p[split]["plans"] for p in pts], "o-", label=label)
        last = result["runs"][next(iter(result["runs"]))]["points"][-1][split]
        ax.axhline(last["oracle_aligned"] / last["plans"], color="k", ls="--", lw=1, label="oracle")
        ax.axhline(last["reference_aligned"] / last["plans"], color="grey", ls=":", lw=1, label="no change")
        ax.set(title=f"plan alignment, {split}", xlabel="CPU-minutes of training (one core)", ylabel="aligned first plans",
               ylim=(0, 1))
        ax.legend(fontsize=7)
    if probe:
        ax = axes[0][-1]
        for label, run in result["runs"].items():
            pts = [p for p in run["points"] if p["minutes"] is not None and "grounding" in p]
            for kind, style in (("object", "o-"), ("reference", "s--")):
                if pts and kind in pts[0]["grounding"]:
                    ax.plot([p["minutes"] for p in pts], [100 * p["grounding"][kind]["relative"] for p in pts], style,
                            label=f"{label}: {kind}")
        ax.axhline(0, color="k", lw=0.5)
        ax.set(title="grounding probe gap", xlabel="CPU-minutes of training (one core)", ylabel="% of the true error")
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", action="append", required=True, help="LABEL=OUT of benchmarks/recipes/world_model_cpu.sh")
    ap.add_argument("--sets", default="test_seen,test_unseen")
    ap.add_argument("--episodes-per-instruction", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--probe-data", type=Path, default=None, help="held-out demonstrations for the grounding probe")
    ap.add_argument("--probe-samples", type=int, default=256)
    ap.add_argument("--steps", default=None, help="comma-separated checkpoint steps to score (default: all)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--plot", type=Path, default=None)
    args = ap.parse_args(argv)
    runs = {}
    for spec in args.run:
        label, sep, folder = spec.partition("=")
        if not sep or not label or not folder:
            ap.error(f"--run {spec!r}: expected LABEL=OUT, e.g. composed=outputs/wm_composed")
        runs[label] = Path(folder)
    sets = [s for s in args.sets.split(",") if s]
    wanted = {int(s) for s in args.steps.split(",")} if args.steps else None
    result = {"command": " ".join(["python", *sys.argv]) if argv is None else " ".join(argv), "sets": sets,
              "episodes_per_instruction": args.episodes_per_instruction, "seed": args.seed, "runs": {}}
    for label, run in runs.items():
        table = minutes_at_steps(run / "train.log")
        points = []
        for step, ckpt in checkpoints(run):
            if wanted is not None and step not in wanted:
                continue
            point = {"step": step, "minutes": minutes_at(step, table), "checkpoint": str(ckpt)}
            for split in sets:
                point[split] = alignment(ckpt, split, args.episodes_per_instruction, args.seed)
            if args.probe_data is not None:
                point["grounding"] = grounding(ckpt, args.probe_data, args.probe_samples)
            points.append(point)
            print(json.dumps({"run": label, **{k: v for k, v in point.items() if k != "checkpoint"}}), flush=True)
        result["runs"][label] = {"folder": str(run), "points": points}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    if args.plot:
        plot(result, args.plot)
    return result


if __name__ == "__main__":
    main()
