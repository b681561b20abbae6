"""A paired closed-loop comparison: one checkpoint as it is (A) and with config overrides, or another checkpoint (B),
on the same episodes with the same plan noise.

    python benchmarks/tabletop_paired_loop.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
        --instructions test_seen --episodes-per-instruction 3 --seed 1000 --set stall_replan_steps=0 \
        --out outputs/paired.json
    python benchmarks/tabletop_paired_loop.py --checkpoint A_DIR --checkpoint-b B_DIR --instructions test_seen ...

Why not two lerobot-eval runs: lerobot-eval draws every episode's plan noise from one random stream, so a change
that ends one episode a step earlier changes the noise of every later episode, and two runs differ by more than the
change (the shipped composed checkpoint gives 48/93 and 40/93 unseen from two seeds). Here each episode resets the
environment with its seed and samples its plans from a generator seeded by the same seed, for A and B alike, so
an episode that differs differs because of the change. The loop is lerobot-eval's: the checkpoint's pre-processor,
`select_action`, its post-processor, the environment's success ending the episode.

`--out` gets both success counts with 95 % Wilson intervals, the episodes B gained and lost, the exact two-sided
McNemar (sign-test) p-value over the discordant episodes, and every episode's outcome.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import shlex
import sys
import time
from math import comb
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def sibling(name: str):
    """A benchmarks/ module loaded by path (the diagnostics share their episode helpers this way)."""
    spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def parse_overrides(items: list[str]) -> dict:
    """["key=value", ...] -> {key: value}: the recipes' reader of config fields (checkpoint_files.parse_fields), so
    `true` is a boolean as in LeRobot's flags and a bare word stays a string; B's config checks the keys when it is
    built (`tabletop_plan_alignment.load_policy`)."""
    return sibling("tabletop_plan_alignment").parse_config_fields(items)


def mcnemar_p(gained: int, lost: int) -> float:
    """The exact two-sided sign-test p-value of `gained` against `lost` discordant pairs (1.0 when there are none)."""
    n, k = gained + lost, min(gained, lost)
    if n == 0:
        return 1.0
    return min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2**n)


def run_episode(policy, pre, post, env, text: str, seed: int, max_steps: int) -> bool:
    """One closed-loop episode, reset with `seed`, plans sampled from a generator seeded by `seed` -> success."""
    import numpy as np
    import torch

    cfg = policy.config
    obs, _ = env.reset(seed=seed)
    policy.reset()
    generator = torch.Generator().manual_seed(seed)
    for _ in range(max_steps):
        frame = torch.from_numpy(np.asarray(obs["pixels"], dtype=np.uint8)).permute(2, 0, 1).float() / 255
        batch = pre({cfg.camera_key: frame, "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text})
        action = post(policy.select_action(batch, generator=generator)).squeeze(0).numpy()
        obs, _, terminated, truncated, info = env.step(action)
        if info.get("is_success") or terminated:
            return bool(info.get("is_success", terminated))
        if truncated:
            break
    return False


def main(argv: list[str] | None = None) -> dict:
    alignment = sibling("tabletop_plan_alignment")
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    alignment.add_episode_arguments(ap)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a config field of B (repeatable); A is the checkpoint as it is")
    ap.add_argument("--checkpoint-b", type=Path, default=None,
                    help="B is this checkpoint (with the --set fields, if any) instead of --checkpoint's")
    ap.add_argument("--max-steps", type=int, default=80, help="control steps per episode (the tabletop's 80)")
    ap.add_argument("--out", type=Path, required=True, help="the report (JSON)")
    args = ap.parse_args(argv)
    overrides = parse_overrides(args.set)
    if not overrides and args.checkpoint_b is None:
        raise SystemExit("--set or --checkpoint-b: give B, e.g. --set stall_replan_steps=0")
    if args.episodes_per_instruction < 1 or args.max_steps < 1:
        raise SystemExit("--episodes-per-instruction and --max-steps must be at least 1")
    texts = alignment.parse_instructions(args.instructions)
    from lerobot.policies.factory import make_pre_post_processors

    def load(checkpoint: Path, overrides: dict | None = None):
        policy, pre = alignment.load_policy(checkpoint, overrides)
        return policy, pre, make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))[1]

    # B is built with the overrides (refused by name if not config fields), so fields the network reads when it is
    # built take effect too
    sides = {"b": load(args.checkpoint_b or args.checkpoint, overrides), "a": load(args.checkpoint)}
    a_config = {k: getattr(sides["a"][0].config, k) for k in overrides}
    size = sides["a"][0].config.image_features[sides["a"][0].config.camera_key].shape[-1]
    start, rows = time.time(), []
    for env, text, seed in alignment.tabletop_episodes(texts, args.episodes_per_instruction, args.seed, size,
                                                       args.layout_seed):
        outcome = {}
        for side in ("a", "b"):
            policy, pre, post = sides[side]
            outcome[side] = run_episode(policy, pre, post, env, text, seed, args.max_steps)
        rows.append({"instruction": text, "seed": seed, **outcome})
        print(f"{text:<45} seed {seed}: A {'+' if outcome['a'] else '-'}  B {'+' if outcome['b'] else '-'}", flush=True)
    results = sibling("tabletop_results")
    gained = [f"{r['instruction']}|{r['seed']}" for r in rows if r["b"] and not r["a"]]
    lost = [f"{r['instruction']}|{r['seed']}" for r in rows if r["a"] and not r["b"]]
    ckpt = args.checkpoint.resolve()
    report = {"a": results.rate(sum(r["a"] for r in rows), len(rows)), "b": results.rate(sum(r["b"] for r in rows), len(rows)),
              "checkpoint_b": None if args.checkpoint_b is None else str(args.checkpoint_b),
              "b_overrides": overrides, "a_values": {k: v if isinstance(v, (int, float, str, bool)) or v is None else str(v)
                                                     for k, v in a_config.items()},
              "gained": gained, "lost": lost, "mcnemar_p": mcnemar_p(len(gained), len(lost)),
              "command": shlex.join(["python", "benchmarks/tabletop_paired_loop.py", *(sys.argv[1:] if argv is None else argv)]),
              "checkpoint": str(ckpt.relative_to(REPO)) if ckpt.is_relative_to(REPO) else str(ckpt),
              "episodes_per_instruction": args.episodes_per_instruction, "seed": args.seed, "layout_seed": args.layout_seed,
              "max_steps": args.max_steps,
              "seconds": round(time.time() - start, 1), "episodes": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"A {report['a']['successes']}/{len(rows)}  B {report['b']['successes']}/{len(rows)}  "
          f"B gained {len(gained)}, lost {len(lost)} (McNemar p = {report['mcnemar_p']:.3f})")
    return report


if __name__ == "__main__":
    main()
