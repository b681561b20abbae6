"""What frame stride lets the inverse dynamics act from a perfect plan? IDMs trained alone, run on oracle plans.

    python benchmarks/tabletop_idm_probe.py --strides 8 4 2 --samples 16000 128000 \
        --out benchmarks/results/tabletop_idm_probe_cpu.json
    # the policy's layout (4 plan frames, re-planning every 4 steps), clean + recovery demonstrations:
    python benchmarks/tabletop_idm_probe.py --data DEMOS RECOVERY_DEMOS --strides 8 4 --replan-every 4 --plan-frames 4 \
        --samples 64000 --sets test_unseen test_seen --degrade none blur:1.0 --out ...

`tabletop_oracle_plans.py` showed the CPU recipe's inverse dynamics failing even on the expert's own
future frames. This probe trains only `InverseDynamicsModel`s (the policy's class and backbone, the
policy's loss `RoboDreamerPlanner.inverse_dynamics_loss`, the recipe's demonstrations and image size)
for each frame stride and sample budget, plugs each into the shipped checkpoint in place of its own
(so the pre/post-processors and their dataset statistics are the same), and runs it closed loop on
oracle plans with re-planning every `stride` steps. Training it alone is cheap: the U-Net is not run.
The frames are preloaded (13 k at 64x64 fit in memory), so the cost is the IDM itself. Several ``--data``
folders are pooled (their episodes kept apart). State and actions are normalised with the checkpoint's own
statistics, as its processors do in the closed loop. ``--replan-every`` / ``--plan-frames`` set the policy's
layout (default: one oracle frame per re-plan, re-planning every stride), ``--plan-noise`` trains with
`RoboDreamerPlanner.inverse_dynamics_loss`'s noise on the future frames, and ``--degrade`` also runs each IDM on
imperfect oracle plans (`tabletop_oracle_plans.degrade_plan`; ``none`` = exact plans).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "benchmarks"))

from tabletop_oracle_plans import parse_degrade, results_module, run_episode  # noqa: E402


def load_demos(root: Path, image_size: int) -> dict:
    """The dataset as tensors: frames (N, 3, S, S) in [-1, 1], state (N, 4), action (N, 4), episode (N,),
    task_index (N,) into tasks (the instructions)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_robodreamer.planner import prepare_frames

    ds = LeRobotDataset("local/robodreamer_tabletop", root=root)
    if ds.meta.features["observation.image"]["dtype"] != "image":
        raise ValueError(f"{root}: observation.image is stored as {ds.meta.features['observation.image']['dtype']!r}; "
                         "expected frames stored as images (write the demonstrations with robodreamer-make-demos --no-video).")
    hf = ds.hf_dataset.with_format("torch")  # images come as (3, H, W) uint8 in this format, not LeRobot's float
    images = torch.stack([row["observation.image"] for row in hf]).float() / 255  # (N, 3, H, W) in [0, 1]
    frames = torch.cat([prepare_frames(images[i : i + 512], image_size) for i in range(0, len(images), 512)])
    return {"frames": frames, "state": torch.stack(list(hf["observation.state"])).float(),
            "action": torch.stack(list(hf["action"])).float(), "episode": torch.as_tensor(hf["episode_index"]),
            "task_index": torch.as_tensor(hf["task_index"]), "tasks": list(ds.meta.tasks.index),
            "stats": {k: {s: torch.as_tensor(ds.meta.stats[k][s]).float() for s in ("mean", "std")} for k in ("observation.state", "action")}}


def pool_demos(parts: list[dict]) -> dict:
    """Several `load_demos` results as one: frames, state and actions concatenated, episodes kept apart."""
    if len(parts) == 1:
        return parts[0]
    offsets = [0]
    for part in parts[:-1]:
        offsets.append(offsets[-1] + int(part["episode"].max()) + 1)
    pooled = {k: torch.cat([part[k] for part in parts]) for k in ("frames", "state", "action")}
    pooled["episode"] = torch.cat([part["episode"] + off for part, off in zip(parts, offsets, strict=True)])
    return {**parts[0], **pooled}


def checkpoint_stats(checkpoint: Path) -> dict:
    """The MEAN_STD statistics of state and action that the checkpoint's pre-processor normalises with."""
    from safetensors.torch import load_file

    files = sorted(checkpoint.glob("policy_preprocessor_step_*_normalizer_processor.safetensors"))
    if not files:
        raise FileNotFoundError(f"{checkpoint} has no policy_preprocessor_step_*_normalizer_processor.safetensors")
    stats = load_file(str(files[0]))
    return {k: {s: stats[f"{k}.{s}"].float() for s in ("mean", "std")} for k in ("observation.state", "action")}


def train_idm(demos: dict, stride: int, samples: int, batch_size: int, lr: float, backbone: str, seed: int,
              plan_noise: float = 0.0):
    """One IDM on pairs (t, t+stride) of the same episode -> the `stride` actions between them (normalised)."""
    from lerobot_robodreamer.inverse_dynamics import InverseDynamicsModel
    from lerobot_robodreamer.planner import RoboDreamerPlanner

    torch.manual_seed(seed)
    ep = demos["episode"]
    n = len(ep)
    starts = torch.arange(n - stride)
    starts = starts[ep[starts + stride] == ep[starts]]  # the whole window inside one episode
    st, ac = demos["stats"]["observation.state"], demos["stats"]["action"]
    state = (demos["state"] - st["mean"]) / (st["std"] + 1e-8)  # LeRobot's MEAN_STD normalisation, eps included
    action = (demos["action"] - ac["mean"]) / (ac["std"] + 1e-8)
    idm = InverseDynamicsModel(state_dim=state.shape[1], action_dim=action.shape[1], actions_per_pair=stride, backbone=backbone)
    planner = RoboDreamerPlanner(world_model=None, inverse_dynamics=idm, frame_stride=stride)
    opt = torch.optim.AdamW(idm.parameters(), lr=lr)
    steps = max(1, samples // batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.05)
    offsets = torch.arange(stride)
    losses = []
    for _ in range(steps):
        t = starts[torch.randint(len(starts), (batch_size,))]
        frames = torch.stack([demos["frames"][t], demos["frames"][t + stride]], dim=1)  # (B, 2, 3, S, S)
        states = torch.stack([state[t], state[t + stride]], dim=1)
        loss = planner.inverse_dynamics_loss(frames, states, action[t[:, None] + offsets], None, plan_noise=plan_noise)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(loss.item())
    return idm.eval(), float(np.mean(losses[-max(1, steps // 10):]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", type=Path, default=REPO / "checkpoints" / "robodreamer_tabletop_cpu")
    ap.add_argument("--data", type=Path, nargs="+", default=[REPO / "outputs" / "results" / "cpu" / "data"])
    ap.add_argument("--recipe", default="cpu")
    ap.add_argument("--strides", type=int, nargs="+", default=[8, 4, 2])
    ap.add_argument("--samples", type=int, nargs="+", default=[16000], help="training samples per IDM (16 k = the recipe's 1000 x 16)")
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--sets", nargs="+", default=["test_unseen"])
    ap.add_argument("--replan-every", type=int, default=None, help="actions run per plan (default: the stride)")
    ap.add_argument("--plan-frames", type=int, default=1, help="oracle frames per plan")
    ap.add_argument("--plan-noise", type=float, default=0.0, help="training noise on the future frames ([-1, 1] pixels)")
    ap.add_argument("--degrade", nargs="+", default=["none"], help="none, noise:SIGMA or blur:SIGMA (imperfect oracle plans)")
    ap.add_argument("--episodes-per-instruction", type=int, default=None, help="override the recipe's")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()

    import lerobot_policy_robodreamer  # noqa: F401
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_policy_robodreamer import RoboDreamerPolicy

    tr = results_module()
    recipe = tr.load_recipe(args.recipe)
    e = recipe["eval"]
    policy = RoboDreamerPolicy.from_pretrained(args.checkpoint).eval()
    cfg = policy.config
    pre, post = make_pre_post_processors(cfg, pretrained_path=str(args.checkpoint))
    obs_size = cfg.image_features[cfg.camera_key].shape[-1]
    start = time.time()
    for spec in args.degrade:
        if spec != "none":
            parse_degrade(spec)  # a malformed spec fails before training
    demos = pool_demos([load_demos(path, cfg.image_size) for path in args.data])
    demos["stats"] = checkpoint_stats(args.checkpoint)
    print(f"loaded {len(demos['episode'])} frames in {time.time() - start:.0f} s", flush=True)
    n_eval = args.episodes_per_instruction or e["episodes_per_instruction"]
    report = {"checkpoint": str(args.checkpoint), "data": [str(p) for p in args.data], "image_size": cfg.image_size,
              "backbone": cfg.idm_backbone, "batch_size": args.batch_size, "lr": args.lr, "seed": args.seed,
              "plan_noise": args.plan_noise, "plan_frames": args.plan_frames, "episodes_per_instruction": n_eval,
              "command": " ".join(["python", *sys.argv]), "runs": []}
    for samples in args.samples:
        for stride in args.strides:
            start = time.time()
            idm, loss = train_idm(demos, stride, samples, args.batch_size, args.lr, cfg.idm_backbone, args.seed, args.plan_noise)
            train_s = time.time() - start
            policy.planner.inverse_dynamics, policy.planner.frame_stride = idm, stride
            cfg.frame_stride, cfg.replan_every, cfg.plan_frames = stride, args.replan_every or stride, args.plan_frames
            for spec in args.degrade:
                run = {"stride": stride, "samples": samples, "replan_every": cfg.replan_every, "plans": spec,
                       "final_loss": loss, "train_seconds": round(train_s, 1), "sets": {}}
                for split in args.sets:
                    episodes = [run_episode(policy, pre, post, text, e["seed"] + k, "oracle", obs_size, None if spec == "none" else spec)
                                for text in tr.eval_instructions(recipe, split) for k in range(n_eval)]
                    wins = sum(x["success"] for x in episodes)
                    run["sets"][split] = {"success": tr.rate(wins, len(episodes)),
                                          "progress": tr.mean_ci([x["best_progress"] for x in episodes]), "episodes": episodes}
                    print(f"stride {stride} samples {samples} plans {spec}: loss {loss:.3f} ({train_s:.0f} s) {split} "
                          f"oracle-plan success {wins}/{len(episodes)} progress {run['sets'][split]['progress']['mean']:.2f}", flush=True)
                report["runs"].append(run)
            if args.out:  # after every run: a long probe keeps what it measured
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
