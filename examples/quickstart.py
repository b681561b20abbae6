"""Quick start: demonstrations -> lerobot-train -> an imagined plan -> lerobot-eval, all on the CPU, offline.

    make demo            # or: .venv/bin/python examples/quickstart.py --output outputs/quickstart

1. `robodreamer-make-demos` writes scripted-expert demonstrations of the tabletop benchmark's training
   instructions as a LeRobotDataset v3.
2. `lerobot-train --policy.type=robodreamer` trains the policy (video world model + inverse dynamics)
   for a few hundred steps.
3. The checkpoint imagines a plan for an instruction it never saw in training (an unseen combination of
   seen components); the plan is written as a GIF next to the current frame.
4. `lerobot-eval --env.type=robodreamer_tabletop` runs a few closed-loop episodes on unseen instructions
   and writes the rollout videos and the imagined plans (`pred_episode_N.mp4`).

This is a demonstration of the whole pipeline, not a result: a few CPU-minutes of training do not make
a policy that succeeds. The results recipe (hours of training, seeds, confidence intervals) is separate.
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

BIN = Path(sys.executable).parent


def run(cmd: list[str], log: Path) -> None:
    print("$", " ".join(cmd), flush=True)
    start = time.time()
    with log.open("w") as out:
        proc = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    if proc.returncode != 0:
        sys.exit(f"command failed ({proc.returncode}); see {log}:\n" + log.read_text()[-3000:])
    print(f"  done in {time.time() - start:.0f} s (log: {log})", flush=True)


def imagine_plan_gif(checkpoint: Path, instruction: str, seed: int, path: Path) -> None:
    """Render the env's first frame for `instruction`, imagine a plan, save [current | plan frames] as a GIF."""
    import torch
    from lerobot.policies.factory import make_pre_post_processors
    from PIL import Image

    from lerobot_policy_robodreamer import RoboDreamerPolicy
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv

    policy = RoboDreamerPolicy.from_pretrained(checkpoint)
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    env = RoboDreamerTabletopEnv(task=instruction, image_size=policy.config.image_features[policy.config.camera_key].shape[-1])
    obs, _ = env.reset(seed=seed)
    batch = pre({
        policy.config.camera_key: torch.from_numpy(obs["pixels"]).permute(2, 0, 1).float() / 255,
        "observation.state": torch.from_numpy(obs["agent_pos"]),
        "task": instruction,
    })
    policy.config.save_predicted_video = True
    policy.select_action(batch, generator=torch.Generator().manual_seed(seed))
    plan = policy.decode_predicted_latents(policy.last_predicted_latents)  # (T, H, W, 3)
    current = np.asarray(Image.fromarray(obs["pixels"]).resize(plan.shape[1:3][::-1], Image.NEAREST))
    frames = [Image.fromarray(np.concatenate([current, frame], axis=1)) for frame in plan]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=400, loop=0)
    env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description="RoboDreamer quick start (CPU, offline).")
    parser.add_argument("--output", type=Path, default=Path("outputs/quickstart"))
    parser.add_argument("--episodes", type=int, default=24, help="demonstrations to generate")
    parser.add_argument("--steps", type=int, default=300, help="lerobot-train steps")
    parser.add_argument("--eval-episodes", type=int, default=2, help="lerobot-eval episodes per instruction")
    parser.add_argument("--eval-instructions", type=int, default=2, help="how many unseen instructions to evaluate")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    out = args.output.resolve()
    if out.exists() and any(out.iterdir()):
        sys.exit(f"{out} already exists and is not empty: choose another --output or remove it.")
    out.mkdir(parents=True, exist_ok=True)
    start = time.time()

    data = out / "data"
    run([str(BIN / "robodreamer-make-demos"), "--split", "train", "--episodes", str(args.episodes),
         "--output", str(data), "--seed", str(args.seed), "--image-size", "64", "--no-video"], out / "make_demos.log")

    train_dir = out / "train"
    run([str(BIN / "lerobot-train"), "--policy.type=robodreamer", "--policy.device=cpu", "--policy.push_to_hub=false",
         "--dataset.repo_id=local/robodreamer_tabletop", f"--dataset.root={data}", "--dataset.video_backend=pyav",
         f"--output_dir={train_dir}", f"--steps={args.steps}", "--batch_size=8", f"--save_freq={args.steps}",
         "--log_freq=25", "--num_workers=0", "--wandb.enable=false", f"--seed={args.seed}"], out / "train.log")
    checkpoint = train_dir / "checkpoints" / "last" / "pretrained_model"

    from lerobot_robodreamer.envs.split import load_split

    unseen = load_split()["test_unseen"]
    gif = out / "imagined_plan.gif"
    imagine_plan_gif(checkpoint, unseen[0], args.seed, gif)
    print(f"imagined plan for the unseen instruction {unseen[0]!r}: {gif}")

    eval_dir = out / "eval"
    run([str(BIN / "lerobot-eval"), f"--policy.path={checkpoint}", "--policy.device=cpu",
         "--policy.save_predicted_video=true", "--env.type=robodreamer_tabletop", "--env.task=test_unseen",
         f"--env.max_instructions={args.eval_instructions}", f"--eval.n_episodes={args.eval_episodes}", f"--eval.batch_size={args.eval_episodes}",
         f"--output_dir={eval_dir}", f"--seed={args.seed}"], out / "eval.log")
    info = json.loads((eval_dir / "eval_info.json").read_text())
    overall = info.get("overall", info.get("aggregated", {}))
    print(f"lerobot-eval on {args.eval_instructions} unseen instructions: pc_success={overall.get('pc_success')} "
          f"over {overall.get('n_episodes')} episodes ({overall.get('eval_ep_s', 0):.0f} s per episode)")
    print(f"videos: {sorted(str(p.relative_to(out)) for p in eval_dir.rglob('*.mp4'))}")
    print(f"quick start finished in {(time.time() - start) / 60:.1f} min; everything is under {out}")


if __name__ == "__main__":
    main()
