"""Quick start: the shipped RoboDreamer checkpoint plans and acts on unseen instructions, CPU only, offline.

    make demo            # or: .venv/bin/python examples/quickstart.py --output outputs/quickstart

1. `lerobot-eval --policy.path=checkpoints/robodreamer_tabletop_cpu --env.type=robodreamer_tabletop` runs
   closed-loop episodes on instructions of the compositional split's *unseen* set (combinations of
   components never seen together in training) and writes the rollout videos and the imagined plans
   (`pred_episode_N.mp4`).
2. One episode of an instruction lerobot-eval solved (the first one, if none) is replayed in Python, from seeds
   1000, 1001, ... (at most 5) until it succeeds, to put its first imagined plan next to what then happened, as a GIF
   (`plan_vs_rollout.gif`: left, the rollout; right, the plan for the same moments).
3. A results table (`results.md`): success per instruction, from lerobot-eval's `eval_info.json`.

`--train` first trains a fresh checkpoint for a few hundred steps with `lerobot-train` on new scripted
demonstrations and evaluates that instead: the whole pipeline, but not a policy that succeeds.
The shipped checkpoint is the CPU recipe of the results (benchmarks/tabletop_results.py, recipes/cpu.json).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
SHIPPED = REPO / "checkpoints" / "robodreamer_tabletop_cpu"
GIF_TRIES = 5  # the GIF's episode: seeds tried until one succeeds (an instruction lerobot-eval solved)


def run(cmd: list[str], log: Path) -> None:
    print("$", " ".join(cmd), flush=True)
    start = time.time()
    with log.open("w") as out:
        proc = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    if proc.returncode != 0:
        sys.exit(f"command failed ({proc.returncode}); see {log}:\n" + log.read_text()[-3000:])
    print(f"  done in {time.time() - start:.0f} s (log: {log})", flush=True)


def train_fresh(out: Path, episodes: int, steps: int, seed: int) -> Path:
    """Scripted demonstrations -> lerobot-train; returns the checkpoint's pretrained_model folder."""
    data = out / "data"
    run([str(BIN / "robodreamer-make-demos"), "--split", "train", "--episodes", str(episodes), "--output", str(data),
         "--seed", str(seed), "--image-size", "64", "--no-video"], out / "make_demos.log")
    train_dir = out / "train"
    run([str(BIN / "lerobot-train"), "--policy.type=robodreamer", "--policy.device=cpu", "--policy.push_to_hub=false",
         "--dataset.repo_id=local/robodreamer_tabletop", f"--dataset.root={data}", "--dataset.video_backend=pyav",
         f"--output_dir={train_dir}", f"--steps={steps}", "--batch_size=8", f"--save_freq={steps}",
         "--log_freq=25", "--num_workers=0", "--wandb.enable=false", f"--seed={seed}"], out / "train.log")
    return train_dir / "checkpoints" / "last" / "pretrained_model"


def roll_out(policy, pre, post, instruction: str, seed: int) -> tuple[list, np.ndarray, bool]:
    """One closed-loop episode from env seed `seed` (plan noise seeded too): its frames, the first plan decoded to
    (T, h, w, 3) uint8, and whether it succeeded."""
    import torch

    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv

    cfg = policy.config
    policy.reset()
    env = RoboDreamerTabletopEnv(task=instruction, image_size=cfg.image_features[cfg.camera_key].shape[-1])
    obs, _ = env.reset(seed=seed)
    generator = torch.Generator().manual_seed(seed)
    rollout, plan, success = [obs["pixels"]], None, False
    for _ in range(env._max_episode_steps):
        batch = pre({cfg.camera_key: torch.from_numpy(obs["pixels"]).permute(2, 0, 1).float() / 255,
                     "observation.state": torch.from_numpy(obs["agent_pos"]), "task": instruction})
        action = post(policy.select_action(batch, generator=generator))
        if plan is None:
            plan = policy.decode_predicted_latents(policy.last_predicted_latents)
        obs, _, terminated, truncated, info = env.step(action[0].numpy())
        rollout.append(obs["pixels"])
        success = success or bool(info["is_success"])
        if terminated or truncated:
            break
    env.close()
    return rollout, plan, success


def plan_vs_rollout_gif(checkpoint: Path, instruction: str, seed: int, path: Path, tries: int = GIF_TRIES) -> dict:
    """Roll episodes out from seeds `seed`, `seed` + 1, ... until one succeeds (at most `tries`); GIF of the
    first successful one (else the last): [rollout frame at step k*stride | k-th frame of its first plan], on to
    the episode's end."""
    from lerobot.policies.factory import make_pre_post_processors
    from PIL import Image, ImageDraw

    from lerobot_policy_robodreamer import RoboDreamerPolicy

    policy = RoboDreamerPolicy.from_pretrained(checkpoint).eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    policy.config.save_predicted_video = True
    cfg = policy.config
    for attempt in range(tries):
        rollout, plan, success = roll_out(policy, pre, post, instruction, seed + attempt)
        if success:
            break
    size = plan.shape[1]
    big = lambda frame: np.asarray(Image.fromarray(frame).resize((size, size), Image.NEAREST))
    frames = []
    last = (len(rollout) - 1 + cfg.frame_stride - 1) // cfg.frame_stride  # the rollout goes on after the first plan
    for k in range(max(len(plan), last) + 1):
        real = big(rollout[min(k * cfg.frame_stride, len(rollout) - 1)])
        imagined = big(rollout[0]) if k == 0 else plan[k - 1] if k <= len(plan) else np.full_like(real, 96)
        canvas = Image.fromarray(np.concatenate([real, imagined], axis=1))
        ImageDraw.Draw(canvas).text((4, 2), f"rollout t={min(k * cfg.frame_stride, len(rollout) - 1)}", fill=(255, 255, 255))
        label = "current" if k == 0 else "imagined" if k <= len(plan) else "(first plan ended)"
        ImageDraw.Draw(canvas).text((size + 4, 2), label, fill=(255, 255, 255))
        frames.append(canvas)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=600, loop=0)
    return {"instruction": instruction, "seed": seed + attempt, "tries": attempt + 1, "success": success,
            "steps": len(rollout) - 1}


def results_table(info: dict) -> str:
    lines = ["| instruction (unseen combination) | episodes | successes |", "|---|---|---|"]
    for group in info["per_task"]:
        s = group["metrics"]["successes"]
        lines.append(f"| {group['task_group']} | {len(s)} | {sum(map(bool, s))} |")
    o = info["overall"]
    lines.append(f"| **all** | {o['n_episodes']} | {o['pc_success']:.1f}% |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description="RoboDreamer quick start (CPU, offline).")
    parser.add_argument("--output", type=Path, default=Path("outputs/quickstart"))
    parser.add_argument("--checkpoint", type=Path, default=SHIPPED, help="a pretrained_model folder (default: the shipped one)")
    parser.add_argument("--train", action="store_true", help="train a fresh checkpoint first (a few CPU-minutes)")
    parser.add_argument("--episodes", type=int, default=24, help="--train: demonstrations to generate")
    parser.add_argument("--steps", type=int, default=300, help="--train: lerobot-train steps")
    parser.add_argument("--eval-episodes", type=int, default=2, help="lerobot-eval episodes per instruction")
    parser.add_argument("--eval-instructions", type=int, default=4, help="how many unseen instructions to evaluate")
    parser.add_argument("--seed", type=int, default=1000)
    args = parser.parse_args()
    out = args.output.resolve()
    if out.exists() and any(out.iterdir()):
        sys.exit(f"{out} already exists and is not empty: choose another --output or remove it.")
    out.mkdir(parents=True, exist_ok=True)
    start = time.time()
    checkpoint = train_fresh(out, args.episodes, args.steps, args.seed) if args.train else args.checkpoint.resolve()
    if not (checkpoint / "model.safetensors").is_file():
        sys.exit(f"--checkpoint {checkpoint}: no model.safetensors there (expected a pretrained_model folder).")

    from lerobot_robodreamer.envs.split import load_split

    unseen = load_split()["test_unseen"]
    step = max(1, len(unseen) // args.eval_instructions)
    instructions = unseen[::step][: args.eval_instructions]  # spread over the templates
    eval_dir = out / "eval"
    run([str(BIN / "lerobot-eval"), f"--policy.path={checkpoint}", "--policy.device=cpu",
         "--policy.save_predicted_video=true", "--env.type=robodreamer_tabletop", f"--env.task={','.join(instructions)}",
         f"--eval.n_episodes={args.eval_episodes}", f"--eval.batch_size={args.eval_episodes}", "--eval.use_async_envs=false",
         f"--output_dir={eval_dir}", f"--seed={args.seed}"], out / "eval.log")
    info = json.loads((eval_dir / "eval_info.json").read_text())
    table = results_table(info)
    (out / "results.md").write_text(f"Checkpoint: {checkpoint}\n\n{table}")
    print(table)

    gif = out / "plan_vs_rollout.gif"
    solved = [g["task_group"] for g in info["per_task"] if any(g["metrics"]["successes"])]
    episode = plan_vs_rollout_gif(checkpoint, (solved or instructions)[0], args.seed, gif)  # one lerobot-eval solved
    print(f"plan vs rollout for {episode['instruction']!r}, seed {episode['seed']} (success={episode['success']} "
          f"in {episode['steps']} steps, try {episode['tries']} of up to {GIF_TRIES}): {gif}")
    print(f"videos: {len(list(eval_dir.rglob('eval_episode_*.mp4')))} rollouts and "
          f"{len(list(eval_dir.rglob('pred_episode_*.mp4')))} imagined plans under {eval_dir / 'videos'}")
    print(f"quick start finished in {(time.time() - start) / 60:.1f} min; everything is under {out}")


if __name__ == "__main__":
    main()
