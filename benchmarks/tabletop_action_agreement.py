"""Where does the closed loop lose the plan? The actions a checkpoint reads off its plans, against the expert's, along
the expert's own episodes.

    python benchmarks/tabletop_action_agreement.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
        --instructions test_unseen --episodes-per-instruction 2 --seed 1000 --every 12 --samples 4 \
        --out benchmarks/results/action_agreement/robodreamer_tabletop_cpu_test_unseen.json

The scripted expert plays each episode (seeds ``seed, seed+1, ...``). Every ``--every`` steps, at the state it has
reached, the checkpoint plans as lerobot-eval's re-plan does (pre-processor, `predict_action_chunk`,
post-processor) and its first ``replan_every`` actions (``frame_stride`` with ``track_plan``: what one re-plan reads
from its own state) are compared with the expert's next ones from the same state
(a look-ahead copy; the episode is restored exactly), for three sources of the plan:

- ``oracle``: the expert's look-ahead frames as the plan (the inverse dynamics alone; its ceiling);
- ``model``: the checkpoint's own plan (one sample, generator seeded per state);
- ``model_mean``: the mean of the actions read off ``--samples`` plans (what averaging plans would give).

Per state: the cosine between the summed (dx, dy, dz) of the two action chunks, the share of steps whose gripper
command has the expert's sign, and the mean squared action error. These are reported overall and per step of the
episode (its phase: reach, grasp, carry), so a closed loop that fails although first plans are right shows where.
A diagnostic, not a method of the paper; it measures and asserts nothing.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "benchmarks"))
SOURCES = ("oracle", "model", "model_mean")


def agreement(actions: np.ndarray, expert: np.ndarray) -> dict:
    """Two action chunks (T, 4) = (dx, dy, dz, gripper) -> {"cos", "gripper", "mse"} (see the module docstring)."""
    move, expert_move = actions[:, :3].sum(0), expert[:, :3].sum(0)
    norm = float(np.linalg.norm(move) * np.linalg.norm(expert_move))
    return {"cos": float(move @ expert_move / norm) if norm > 0 else 0.0,
            "gripper": float(np.mean(np.sign(actions[:, 3]) == np.sign(expert[:, 3]))),
            "mse": float(np.mean((actions - expert) ** 2))}


def summarise(rows: list[dict]) -> dict:
    """Mean of each measure per source, overall and per episode step."""
    def means(rs):
        return {source: {m: round(float(np.mean([r[source][m] for r in rs])), 4) for m in ("cos", "gripper", "mse")}
                for source in SOURCES} | {"states": len(rs)}
    steps = sorted({r["step"] for r in rows})
    return {"overall": means(rows), "by_step": {str(t): means([r for r in rows if r["step"] == t]) for t in steps}}


def score_episode(policy, pre, post, env, text: str, seed: int, every: int, samples: int) -> list[dict]:
    """The expert's episode `seed` of `text`; a row per visited state every `every` steps (see the module docstring)."""
    import torch

    from lerobot_robodreamer.envs.oracle import ExpertLookahead
    from tabletop_oracle_plans import oracle_planning, oracle_video

    cfg = policy.config
    obs, _ = env.reset(seed=seed)
    lookahead = ExpertLookahead(env)
    lookahead.reset()
    rows = []
    horizon = cfg.frame_stride if cfg.track_plan else cfg.replan_every  # the actions one plan call returns
    for step in range(env._max_episode_steps):
        if step % every == 0:
            snap, expert = env.snapshot(), copy.copy(lookahead.expert)
            expert_actions = []
            for _ in range(horizon):
                expert_actions.append(expert.act())
                env.step(expert_actions[-1])
            env.restore(snap)
            frame = torch.from_numpy(obs["pixels"]).permute(2, 0, 1).float() / 255
            batch = pre({cfg.camera_key: frame, "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text})

            def chunk(generator=None):
                return post(policy.predict_action_chunk(batch, generator=generator)).reshape(horizon, -1).numpy()

            with oracle_planning(policy) as hand_plan:
                hand_plan(oracle_video(lookahead.plan(cfg.plan_frames, cfg.frame_stride), cfg.image_size))
                oracle = chunk()
            plans = [chunk(torch.Generator().manual_seed(seed * 1000 + step * 10 + k)) for k in range(samples)]
            expert_actions = np.stack(expert_actions)
            rows.append({"instruction": text, "seed": seed, "step": step,
                         "oracle": agreement(oracle, expert_actions), "model": agreement(plans[0], expert_actions),
                         "model_mean": agreement(np.mean(plans, axis=0), expert_actions)})
        obs, _, terminated, truncated, _ = env.step(lookahead.expert.act())
        if terminated or truncated:
            break
    return rows


def main(argv: list[str] | None = None) -> dict:
    from tabletop_plan_alignment import add_episode_arguments, load_policy, parse_instructions, tabletop_episodes

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_episode_arguments(ap)
    ap.add_argument("--every", type=int, default=12, help="compare at every this many steps of the expert's episode")
    ap.add_argument("--samples", type=int, default=4, help="plans averaged for model_mean")
    ap.add_argument("--guidance-scale", type=float, default=None, help="override the checkpoint's")
    ap.add_argument("--out", type=Path, required=True, help="the report (JSON)")
    args = ap.parse_args(argv)
    for name in ("episodes_per_instruction", "every", "samples"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')} {getattr(args, name)}: must be at least 1")
    texts = parse_instructions(args.instructions)
    policy, pre = load_policy(args.checkpoint)

    import torch
    from lerobot.policies.factory import make_pre_post_processors

    _, post = make_pre_post_processors(policy.config, pretrained_path=str(args.checkpoint))
    cfg = policy.config
    cfg.plan_with = ("language",)
    if args.guidance_scale is not None:
        cfg.guidance_scale = args.guidance_scale
    torch.manual_seed(0)
    size = cfg.image_features[cfg.camera_key].shape[-1]
    start, rows = time.time(), []
    for env, text, seed in tabletop_episodes(texts, args.episodes_per_instruction, args.seed, size, args.layout_seed):
        rows += score_episode(policy, pre, post, env, text, seed, args.every, args.samples)
    ckpt = args.checkpoint.resolve()
    report = {**summarise(rows), "checkpoint": str(ckpt.relative_to(REPO)) if ckpt.is_relative_to(REPO) else str(ckpt),
              "command": " ".join(["python", "benchmarks/tabletop_action_agreement.py", *(argv if argv is not None else sys.argv[1:])]),
              "replan_every": cfg.replan_every, "guidance_scale": cfg.guidance_scale, "samples": args.samples,
              "seconds": round(time.time() - start, 1), "rows": rows}
    for t, s in [("all", report["overall"]), *report["by_step"].items()]:
        print(f"step {t:>4} ({s['states']:>3} states): " + "  ".join(
            f"{src} cos {s[src]['cos']:.2f} gripper {s[src]['gripper']:.2f}" for src in SOURCES), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out} ({report['seconds']} s)")
    return report


if __name__ == "__main__":
    main()
