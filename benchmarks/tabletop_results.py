"""The tabletop results: RoboDreamer vs its baselines on the compositional split, through lerobot-eval.

    python benchmarks/tabletop_results.py demos  --recipe cpu       # scripted-expert demonstrations
    python benchmarks/tabletop_results.py train  --recipe cpu --method robodreamer [--seed 0]
    python benchmarks/tabletop_results.py eval   --recipe cpu --row a_robodreamer [--seed 0]
    python benchmarks/tabletop_results.py align  --recipe cpu --row a_robodreamer [--seed 0]   # scored by tabletop_plan_alignment.py
    python benchmarks/tabletop_results.py report --recipe cpu
    python benchmarks/tabletop_results.py ship   --recipe cpu --row a_robodreamer   # -> checkpoints/

A recipe (`benchmarks/recipes/<name>.json`) holds everything that decides a number: the demonstrations,
the lerobot-train flags of each method, the rows of the table (a method plus lerobot-eval flags, e.g.
which components to compose) and the evaluation sets. Every command this script runs is written to
`<out>/commands.log`; every result lands as JSON under `<out>` (default outputs/results/<recipe>), and
`report` gathers them into benchmarks/results/tabletop_<recipe>.json with 95 % Wilson intervals.

Rows (d) and (e) evaluate the checkpoint of (a): one model trained with the multimodal objective (eq. 7)
composes language only, language + goal image, or language + goal sketch at inference (`plan_with`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
GOAL_RENAME = '--rename_map={"observation.images.image": "observation.image"}'


def load_recipe(name: str) -> dict:
    path = Path(name) if name.endswith(".json") else REPO / "benchmarks" / "recipes" / f"{name}.json"
    if not path.is_file():
        raise SystemExit(f"recipe {name!r}: no file {path}")
    return json.loads(path.read_text())


def run(cmd: list[str], out: Path, log: Path, stop_when=None) -> None:
    """Run `cmd` with its output in `log`. `stop_when` (a no-argument predicate, polled every few seconds)
    ends the command early, and successfully, once it holds: how a run is stopped at a checkpoint."""
    with (out / "commands.log").open("a") as f:
        f.write(shlex.join(cmd) + "\n")
    print("$", shlex.join(cmd), flush=True)
    start = time.time()
    with log.open("w") as f:
        proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env={**os.environ, "HF_HUB_OFFLINE": "1"})
        while True:
            try:
                proc.wait(timeout=None if stop_when is None else 5)
                break
            except subprocess.TimeoutExpired:
                if stop_when():
                    proc.terminate()
                    proc.wait()
                    print(f"  stopped as asked after {time.time() - start:.0f} s (log: {log})", flush=True)
                    return
    if proc.returncode:
        raise SystemExit(f"failed ({proc.returncode}) after {time.time() - start:.0f} s; log: {log}\n" + log.read_text()[-3000:])
    print(f"  done in {time.time() - start:.0f} s (log: {log})", flush=True)


def last_checkpoint_step(run_dir: Path) -> int | None:
    """The step of a lerobot-train run's complete last checkpoint: lerobot points `checkpoints/last` at a
    step folder only after that checkpoint is fully written."""
    last = run_dir / "checkpoints" / "last"
    return int(last.resolve().name) if last.exists() else None


def checkpoint_dir(out: Path, method: str, seed: int, step: int | None = None) -> Path:
    """A run's checkpoint: `step` (lerobot-train's zero-padded folder name), or the last one."""
    name = "last" if step is None else f"{step:06d}"
    return out / "train" / f"{method}_s{seed}" / "checkpoints" / name / "pretrained_model"


def eval_step(recipe: dict, row: dict) -> int | None:
    """The checkpoint a row evaluates: its method's ``checkpoint_step``, else the recipe's eval one."""
    return recipe["methods"][row["method"]].get("checkpoint_step", recipe["eval"].get("checkpoint_step"))


def eval_instructions(recipe: dict, split: str) -> list[str]:
    """The first `instructions_per_set` instructions of a split, taken every k-th so templates stay mixed."""
    from lerobot_robodreamer.envs.split import load_split

    texts = load_split()[split]
    n = recipe["eval"]["instructions_per_set"]
    if n >= len(texts):
        return texts
    step = len(texts) / n
    return [texts[int(i * step)] for i in range(n)]


def cmd_demos(recipe: dict, out: Path, args) -> None:
    d = recipe["demos"]
    data = out / "data"
    if (data / "meta" / "info.json").exists():
        print(f"{data} exists; keeping it")
        return
    run([str(BIN / "robodreamer-make-demos"), "--split", d["split"], "--episodes", str(d["episodes"]), "--output", str(data),
         "--seed", str(d["seed"]), "--image-size", str(d["image_size"]), "--no-video"], out, out / "make_demos.log")


def cmd_train(recipe: dict, out: Path, args) -> None:
    """lerobot-train for one method and seed. A method with ``init_from`` is a second stage: it starts from
    that method's checkpoint (same seed, ``init_from.step``) with ``--policy.path`` and its own flags, steps
    and batch size (e.g. the inverse dynamics alone, ``--policy.train_parts=[inverse_dynamics]``). Its
    ``seed_offset`` is added to lerobot-train's ``--seed``: a stage that continues the same part at the same
    batch size would otherwise replay the first stage's sample order and noise draws exactly.

    ``--stop-at STEP`` ends the run once that step's checkpoint is written: the first stages keep their
    1500-step schedule and stop after the step-1000 checkpoint the table evaluates. ``--resume`` continues a
    stopped run from its last checkpoint."""
    t, m = recipe["train"], recipe["methods"][args.method]
    data = Path(args.data) if args.data else out / "data"
    run_dir = out / "train" / f"{args.method}_s{args.seed}"
    stop_at = getattr(args, "stop_at", None)
    stop_when = None if stop_at is None else (lambda: (last_checkpoint_step(run_dir) or 0) >= stop_at)
    if getattr(args, "resume", False):
        # lerobot-train's own resume: the run's saved config, optimizer, scheduler and data order, so the
        # continued run is the one that was stopped (its learning-rate schedule included).
        config = run_dir / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
        if not config.is_file():
            raise SystemExit(f"--resume: {run_dir} has no checkpoint to resume from (no {config})")
        if stop_when is not None and stop_when():
            print(f"{run_dir} already has its step-{stop_at} checkpoint; nothing to resume")
            return
        run([str(BIN / "lerobot-train"), f"--config_path={config}", "--resume=true"], out,
            out / "train" / f"{args.method}_s{args.seed}_resume{last_checkpoint_step(run_dir)}.log", stop_when)
        return
    init = m.get("init_from")
    if init:
        source = checkpoint_dir(out, init["method"], args.seed, init["step"])
        if not (source / "model.safetensors").is_file():
            raise SystemExit(f"{args.method} starts from {source}, which does not exist: train {init['method']} (seed {args.seed}) first")
        policy = [f"--policy.path={source}"]
    else:
        policy = [f"--policy.type={m['type']}", *(t["robodreamer_common"] if m["type"] == "robodreamer" else [])]
    steps = args.steps or m.get("steps", t["steps"])
    flags = [*policy, *t["common"], *m["flags"], "--dataset.repo_id=local/robodreamer_tabletop", f"--dataset.root={data}",
             f"--output_dir={run_dir}", f"--steps={steps}", f"--batch_size={m.get('batch_size', t['batch_size'])}",
             f"--save_freq={m.get('save_freq', t.get('save_freq', steps))}", f"--seed={args.seed + m.get('seed_offset', 0)}"]
    (out / "train").mkdir(parents=True, exist_ok=True)
    run([str(BIN / "lerobot-train"), *flags], out, out / "train" / f"{args.method}_s{args.seed}.log", stop_when)


def cmd_eval(recipe: dict, out: Path, args) -> None:
    row, e = recipe["rows"][args.row], recipe["eval"]
    ckpt = checkpoint_dir(out, row["method"], args.seed, eval_step(recipe, row))
    sets = e["sets"]
    if getattr(args, "set", None):  # one set per process: a row's two sets evaluated side by side, one core each
        if args.set not in sets:
            raise SystemExit(f"eval --set {args.set!r}: not an evaluation set of this recipe; expected one of {sets}")
        sets = [args.set]
    results = {}
    for split in sets:
        eval_dir = out / "eval" / f"{args.row}_s{args.seed}" / split
        if (eval_dir / "eval_info.json").exists():
            print(f"{eval_dir} done; keeping it")
        else:
            n = e["episodes_per_instruction"]
            flags = [f"--policy.path={ckpt}", f"--policy.device={e.get('device', 'cpu')}", "--env.type=robodreamer_tabletop",
                     f"--env.task={','.join(eval_instructions(recipe, split))}", f"--eval.n_episodes={n}", f"--eval.batch_size={n}",
                     "--eval.use_async_envs=false",  # worker processes per instruction cost more than they save here
                     f"--output_dir={eval_dir}", f"--seed={e['seed']}", *e.get("env_flags", []), *row["eval_flags"],
                     *([GOAL_RENAME] if row.get("goal_image") else []), *(["--policy.save_predicted_video=true"] if args.videos else [])]
            eval_dir.parent.mkdir(parents=True, exist_ok=True)
            run([str(BIN / "lerobot-eval"), *flags], out, eval_dir.parent / f"{split}.log")
        results[split] = summarise_eval(json.loads((eval_dir / "eval_info.json").read_text()))
    print(json.dumps(results, indent=2))


def summarise_eval(info: dict) -> dict:
    """lerobot-eval's eval_info.json -> successes / episodes, per-instruction success, and the episodes'
    best reward (with --env.reward_type=progress: the best progress, 1 = success)."""
    per_task, best = {}, []
    for group in info.get("per_task", []):
        metrics = group.get("metrics", group)
        per_task[group.get("task_group", str(len(per_task)))] = [bool(s) for s in metrics.get("successes", [])]
        best.extend(float(r) for r in metrics.get("max_rewards", []))
    successes = [s for v in per_task.values() for s in v]
    return {"episodes": len(successes), "successes": int(sum(successes)), "per_instruction": per_task, "max_rewards": best}


def cmd_align(recipe: dict, out: Path, args) -> None:
    """Plan alignment: one plan from each evaluation episode's first frame, judged by the colour detector, beside
    the no-change plan and the expert's look-ahead over the same horizon (`tabletop_plan_alignment.score_episode`)."""
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv

    scoring = plan_alignment_module()
    row, e = recipe["rows"][args.row], recipe["eval"]
    ckpt = checkpoint_dir(out, row["method"], args.seed, eval_step(recipe, row))
    policy, pre = scoring.load_policy(ckpt)
    for flag in row["eval_flags"]:  # the row's composition, e.g. --policy.plan_with=[language,goal_image]
        if flag.startswith("--policy.plan_with="):
            policy.config.plan_with = tuple(flag.split("=", 1)[1].strip("[]").split(","))
    size = policy.config.image_features[policy.config.camera_key].shape[-1]
    keep = ("instruction", "seed", "aligned", "static_plan_aligned", "oracle_aligned", "relation")
    result = {}
    for split in e["sets"]:
        rows = []
        for text in eval_instructions(recipe, split):
            env = RoboDreamerTabletopEnv(task=text, image_size=size)
            for k in range(e["episodes_per_instruction"]):
                verdict = scoring.score_episode(policy, pre, env, text, e["seed"] + k, goal_image=bool(row.get("goal_image")))
                rows.append({key: verdict[key] for key in keep})
            env.close()
        result[split] = rows
    path = out / "align" / f"{args.row}_s{args.seed}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2))
    for split, rows in result.items():
        print(f"{split}: {sum(r['aligned'] for r in rows)}/{len(rows)} plans aligned "
              f"(no-change {sum(r['static_plan_aligned'] for r in rows)}, oracle {sum(r['oracle_aligned'] for r in rows)})")


def plan_alignment_module():
    """benchmarks/tabletop_plan_alignment.py, loaded by path (benchmarks/ is no package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("tabletop_plan_alignment", REPO / "benchmarks" / "tabletop_plan_alignment.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate (sound at 0 and n successes, unlike the normal one)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("stage", choices=["demos", "train", "eval", "align", "report", "ship"])
    ap.add_argument("--recipe", default="cpu")
    ap.add_argument("--out", type=Path, default=None, help="default: outputs/results/<recipe>")
    ap.add_argument("--method")
    ap.add_argument("--row")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=None, help="override the recipe's training steps")
    ap.add_argument("--data", default=None, help="an existing demonstrations dataset root")
    ap.add_argument("--stop-at", type=int, default=None,
                    help="train: stop once the checkpoint of this step is written (the schedule keeps its length)")
    ap.add_argument("--resume", action="store_true", help="train: continue a stopped run from its last checkpoint")
    ap.add_argument("--set", default=None, help="eval: only this evaluation set (default: all of the recipe's)")
    ap.add_argument("--videos", action="store_true", help="eval: also write the imagined plans (pred_episode_N.mp4)")
    args = ap.parse_args()
    recipe = load_recipe(args.recipe)
    out = (args.out or REPO / "outputs" / "results" / Path(args.recipe).stem).resolve()
    out.mkdir(parents=True, exist_ok=True)
    {"demos": cmd_demos, "train": cmd_train, "eval": cmd_eval, "align": cmd_align, "report": cmd_report,
     "ship": cmd_ship}[args.stage](recipe, out, args)


def cmd_ship(recipe: dict, out: Path, args) -> None:
    """Copy a row's evaluated checkpoint into checkpoints/robodreamer_tabletop_<recipe>/ with its evidence:
    the training log (progress-bar noise dropped), the unseen-set eval_info.json, and a train_config.json
    whose machine-specific paths are made relative to the results folder."""
    import shutil

    row, e = recipe["rows"][args.row], recipe["eval"]
    src = checkpoint_dir(out, row["method"], args.seed, eval_step(recipe, row))
    dest = REPO / "checkpoints" / f"robodreamer_tabletop_{Path(args.recipe).stem}"
    if dest.exists():
        shutil.rmtree(dest)
    shutil.copytree(src, dest)
    stages, method = [], row["method"]
    while method:  # a second stage's log follows its first stage's
        stages.insert(0, method)
        method = recipe["methods"][method].get("init_from", {}).get("method")
    keep = []
    for k, method in enumerate(stages, 1):
        log = (out / "train" / f"{method}_s{args.seed}.log").read_text(errors="replace").replace("\r", "\n")
        if len(stages) > 1:
            keep.append(f"# stage {k} of {len(stages)}: method {method!r} of the {Path(args.recipe).stem} recipe")
        keep += [line[line.find("INFO"):] if "INFO" in line else line for line in log.splitlines()
                 if line.strip() and ("INFO" in line or not line.lstrip().startswith("Training:"))]
    (dest / "training_log.txt").write_text("\n".join(keep) + "\n")
    shutil.copy(out / "eval" / f"{args.row}_s{args.seed}" / e["sets"][0] / "eval_info.json", dest / "eval_info.json")
    for name in ("train_config.json", "eval_info.json"):  # no paths of the machine that trained it
        path = dest / name
        if path.exists():
            path.write_text(path.read_text().replace(str(out), f"outputs/results/{Path(args.recipe).stem}"))
    print(f"shipped {src} -> {dest} ({sum(f.stat().st_size for f in dest.iterdir()) / 2**20:.1f} MiB)")


def rate(successes: int, n: int) -> dict:
    low, high = wilson(successes, n)
    return {"successes": successes, "n": n, "rate": successes / n if n else None, "ci95": [low, high]}


def cmd_report(recipe: dict, out: Path, args) -> None:
    """Gather eval and alignment JSON into benchmarks/results/tabletop_<recipe>.json, a Markdown table and plots.

    Raw outputs (outputs/results/<recipe>) do not outlive the machine that ran them, so the committed report is
    the record: a seed whose eval folder or alignment file is absent here keeps its entry from the committed
    report, and a seed present here replaces it."""
    name = Path(args.recipe).stem
    results = REPO / "benchmarks" / "results"
    committed_path = results / f"tabletop_{name}.json"
    committed = json.loads(committed_path.read_text())["rows"] if committed_path.exists() else {}
    report = {"recipe": name, "recipe_file": f"benchmarks/recipes/{name}.json", "eval": recipe["eval"], "rows": {}}
    for row_name, row in recipe["rows"].items():
        before = committed.get(row_name, {})
        entry = {"label": row["label"], "method": row["method"], "type": recipe["methods"][row["method"]]["type"],
                 "seeds": dict(before.get("seeds", {})), "pooled": {}, "alignment": {}}
        for run_dir in sorted((out / "eval").glob(f"{row_name}_s*")):
            seed = run_dir.name.rsplit("_s", 1)[1]
            per_split = {}
            for split in recipe["eval"]["sets"]:
                info = run_dir / split / "eval_info.json"
                if info.exists():
                    summary = summarise_eval(json.loads(info.read_text()))
                    per_split[split] = {**rate(summary["successes"], summary["episodes"]), "per_instruction": summary["per_instruction"],
                                        "max_rewards": summary["max_rewards"]}
            entry["seeds"][seed] = per_split
        entry["seeds"] = dict(sorted(entry["seeds"].items()))
        for split in recipe["eval"]["sets"]:
            runs = [v[split] for v in entry["seeds"].values() if split in v]
            if runs:
                entry["pooled"][split] = rate(sum(r["successes"] for r in runs), sum(r["n"] for r in runs))
                entry["pooled"][split]["seeds"] = len(runs)
                entry["pooled"][split]["progress"] = mean_ci([x for r in runs for x in r["max_rewards"]])
        plans = dict(before.get("alignment_plans", {}))  # seed -> split -> the per-episode verdicts
        local = {f.stem.rsplit("_s", 1)[1]: json.loads(f.read_text()) for f in sorted((out / "align").glob(f"{row_name}_s*.json"))}
        if before.get("alignment") and not plans and local:
            raise SystemExit(f"report: row {row_name!r} has alignment results in {committed_path} without their per-seed "
                             f"plans (written before the report kept them) and new ones here (seeds {sorted(local)}); "
                             f"pooling them is impossible: rerun align for every seed of the row, or drop the new file")
        plans.update(local)
        entry["alignment_plans"] = dict(sorted(plans.items()))
        entry["alignment"] = pool_alignment(plans) if plans else before.get("alignment", {})
        report["rows"][row_name] = entry
    committed_path.write_text(json.dumps(report, indent=2) + "\n")
    table = markdown_table(report, recipe["eval"]["sets"])
    (results / f"tabletop_{name}.md").write_text(table)
    print(table)
    plot(report, recipe["eval"]["sets"], REPO / "docs" / "results", name)


def pool_alignment(plans: dict) -> dict:
    """{seed: {split: [verdict, ...]}} -> per split: plans aligned over all seeds, the no-change reference
    (counted once per episode: it does not depend on the training seed) and the rate per relation."""
    buckets = {}
    for per_split in plans.values():
        for split, rows in per_split.items():
            bucket = buckets.setdefault(split, {"all": [0, 0], "static": {}, "per_relation": {}})
            for r in rows:
                bucket["all"][0] += r["aligned"]
                bucket["all"][1] += 1
                if "static_plan_aligned" in r:
                    bucket["static"][(r["instruction"], r["seed"])] = r["static_plan_aligned"]
                rel = bucket["per_relation"].setdefault(r["relation"], [0, 0])
                rel[0] += r["aligned"]
                rel[1] += 1
    return {split: {"all": rate(*b["all"]), "static_plan": rate(sum(b["static"].values()), len(b["static"])),
                    "per_relation": {k: rate(*v) for k, v in sorted(b["per_relation"].items())}}
            for split, b in buckets.items()}


def mean_ci(xs: list[float]) -> dict | None:
    """Mean and normal-approximation 95 % interval of per-episode values (the best progress)."""
    if not xs:
        return None
    n, mean = len(xs), sum(xs) / len(xs)
    sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1)) if n > 1 else 0.0
    half = 1.96 * sd / math.sqrt(n)
    return {"mean": mean, "ci95": [max(0.0, mean - half), min(1.0, mean + half)], "n": n}  # values lie in [0, 1]


def fmt_progress(p: dict | None) -> str:
    return "n/a" if not p else f"{p['mean']:.2f} [{p['ci95'][0]:.2f}, {p['ci95'][1]:.2f}]"


def fmt(r: dict | None) -> str:
    if not r or r["n"] == 0:
        return "not run"
    return f"{100 * r['rate']:.1f}% [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}] ({r['successes']}/{r['n']})"


def markdown_table(report: dict, sets: list[str]) -> str:
    head = ("| row | " + " | ".join(f"success, {s}" for s in sets) + " | " + " | ".join(f"progress, {s}" for s in sets)
            + " | " + " | ".join(f"plan alignment, {s}" for s in sets) + " | training seeds |")
    lines = [head, "|" + "---|" * (2 + 3 * len(sets))]
    for row in report["rows"].values():
        cells = [fmt(row["pooled"].get(s)) for s in sets]
        cells += [fmt_progress(row["pooled"].get(s, {}).get("progress")) for s in sets]
        no_plan = row.get("type") == "robodreamer_image_bc"
        cells += ["n/a (no plan)" if no_plan else fmt(row["alignment"].get(s, {}).get("all")) for s in sets]
        lines.append(f"| {row['label']} | " + " | ".join(cells) + f" | {len(row['seeds'])} |")
    static = next((r["alignment"] for r in report["rows"].values() if r["alignment"]), None)
    if static:  # the same episodes' first frames, judged as a plan in which nothing moves
        cells = ["-"] * (2 * len(sets)) + [fmt(static.get(s, {}).get("static_plan")) for s in sets]
        lines.append("| reference: no-change plan (current frame repeated) | " + " | ".join(cells) + " | - |")
    return ("\n".join(lines) + "\n\nsuccess: lerobot-eval pc_success, 95 % Wilson interval, (successes/episodes) pooled over training seeds. "
            "progress: mean over episodes of the best progress reward (1 = success; RoboDreamerTabletopEnv.progress), normal 95 % interval. "
            "plan alignment: share of first plans whose last frame shows the instructed relation (colour detector), Wilson interval.\n")


def plot(report: dict, sets: list[str], folder: Path, name: str) -> None:
    """success_ / progress_<recipe>.png (seen vs unseen per row) and alignment_<recipe>.png (per relation)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed (pip install -e '.[results]'): no plots written")
        return
    folder.mkdir(parents=True, exist_ok=True)
    rows = [r for r in report["rows"].values() if r["pooled"]]
    measures = {  # file name -> (value and interval of a pooled split, y label, title)
        "success": (lambda p: (p.get("rate") or 0, p["ci95"]), "task success (%)", "bars: 95% Wilson"),
        "progress": (lambda p: (p["progress"]["mean"], p["progress"]["ci95"]) if p.get("progress") else (0, [0, 0]),
                     "best progress (%, 100 = success)", "partial credit, bars: 95% normal"),
    }
    for measure, (value, ylabel, note) in measures.items():
        fig, ax = plt.subplots(figsize=(max(8, 0.7 * len(rows) + 2), 4.5))  # wider as stages add rows
        width = 0.8 / len(sets)
        for k, split in enumerate(sets):
            vals = [value(r["pooled"][split]) if split in r["pooled"] else (0, [0, 0]) for r in rows]
            err = [[100 * (v - ci[0]) for v, ci in vals], [100 * (ci[1] - v) for v, ci in vals]]
            ax.bar([i + k * width for i in range(len(rows))], [100 * v for v, _ in vals], width, yerr=err, capsize=3, label=split)
        ax.set_xticks([i + width * (len(sets) - 1) / 2 for i in range(len(rows))], [r["label"] for r in rows], rotation=30, ha="right", fontsize=7)
        ax.set_ylabel(ylabel)
        ax.set_ylim(0, 100)
        ax.legend()
        ax.set_title(f"Tabletop compositional split, lerobot-eval ({name} recipe; {note})", fontsize=9)
        fig.tight_layout()
        fig.savefig(folder / f"{measure}_{name}.png", dpi=120)
        plt.close(fig)

    aligned = [r for r in report["rows"].values() if r["alignment"]]
    if not aligned:
        return
    relations = sorted({rel for r in aligned for s in r["alignment"].values() for rel in s["per_relation"]})
    fig, ax = plt.subplots(figsize=(min(16, max(9, 0.15 * len(aligned) * len(relations) + 4)), 4.5))
    width = 0.8 / len(aligned)
    for k, r in enumerate(aligned):
        pooled = {}
        for s in r["alignment"].values():
            for rel, v in s["per_relation"].items():
                a, n = pooled.get(rel, (0, 0))
                pooled[rel] = (a + v["successes"], n + v["n"])
        vals = [100 * pooled[rel][0] / pooled[rel][1] if rel in pooled and pooled[rel][1] else 0 for rel in relations]
        ax.bar([i + k * width for i in range(len(relations))], vals, width, label=r["label"])
    ax.set_xticks([i + width * (len(aligned) - 1) / 2 for i in range(len(relations))], relations, rotation=15, ha="right", fontsize=8)
    ax.set_ylabel("plans aligned (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1))  # outside: one entry per row
    ax.set_title("Plan alignment per relation (colour detector on the plan's last frame; seen + unseen)")
    fig.tight_layout()
    fig.savefig(folder / f"alignment_{name}.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
