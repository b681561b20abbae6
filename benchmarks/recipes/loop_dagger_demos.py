"""The closed loop's own episodes, labelled by the scripted expert at every state (DAgger, not in the paper).

    python benchmarks/recipes/loop_dagger_demos.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
        --episodes 300 --seed 34 --oracle-fraction 0.3 --expert-fraction 0.25 --output outputs/loop_dagger/s34

Each episode runs the checkpoint's closed loop (its processors and `select_action`, as lerobot-eval does) for the
tabletop's 80 steps on a training instruction, and records at every step what its inverse dynamics reads there: the
real frame and state, and the plan frame the loop heads for (`RoboDreamerPolicy.tracked_plan_target`, with how many
plan frames ahead it is, and whether the colour detector finds the instruction in the plan's last frame), beside the
scripted expert's action from that very state as the label. The expert reads
its phase from the simulator state, so it can label any state the loop reaches (`envs/expert.py`). In a fraction
`--expert-fraction` of the 4-step chunks the expert's actions are the ones executed (DAgger's mixing), so episodes
also reach the later phases; otherwise the loop's own. In `--oracle-fraction` of the episodes the loop follows the
expert's look-ahead instead of the checkpoint's plans (the states a perfect world model leaves, the IDM's reading
of exact frames kept). A recording ends a few steps after the task succeeds, or at the episode's end.

Why: the recovery stage (`policy_recovery_demos.py`) taught the inverse dynamics the loop's states, but always with
the expert's own future frames as targets. In the loop it reads the world model's plans, and where the failures
are (a carried block held over its goal, the plan drawing the same hover), no real future says what to do. Here the
label says it: from a hover, lower and let go, whatever the plan shows.

The output is a LeRobotDataset v3 whose `action` is the expert's label and whose `observation.plan_target` (an image
at the checkpoint's plan size), `observation.plan_target_gap` and `observation.plan_target_aligned` are the loop's plan
frame, its distance and the plan's verdict; by default the IDM stage learns only from aligned plans
(`idm_plan_target_aligned_only`). Measured in session 34, it breaks the loop either way (4/96 and 8/96 seen, paired):
the labels depend on the expert's memory and phase switches that the frames do not show. Train
with `--policy.idm_plan_target_key=observation.plan_target` (`benchmarks/recipes/idm_loop_dagger_cpu.sh`). The state
and action statistics in `meta/stats.json` are the checkpoint's (as in `policy_recovery_demos.py`), and
`meta/robodreamer_demos.json` records each episode's outcome under the loop.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
PLAN_TARGET = "observation.plan_target"
AFTER_SUCCESS = 4  # steps recorded after the task succeeds (the expert's retreat begins)


def plan_target_features(size: int) -> dict:
    """The recorded features beside `make_demos.dataset_features`: the plan frame, its gap and the plan's verdict."""
    return {
        PLAN_TARGET: {"dtype": "image", "shape": (size, size, 3), "names": ["height", "width", "channels"]},
        f"{PLAN_TARGET}_gap": {"dtype": "float32", "shape": (1,), "names": ["plan_frames_ahead"]},
        f"{PLAN_TARGET}_aligned": {"dtype": "float32", "shape": (1,), "names": ["plan_aligned"]},
    }


def to_uint8_image(frame) -> np.ndarray:
    """A plan frame (1, C, H, W) in [-1, 1] -> (H, W, C) uint8."""
    return ((frame[0].permute(1, 2, 0).clamp(-1, 1) + 1) * 127.5).round().byte().cpu().numpy()


def loop_episode(policy, pre, post, env, text: str, seed: int, oracle_plans: bool, expert_fraction: float,
                 oracle_tools) -> tuple[list[dict], int]:
    """One closed-loop episode from the env's just-reset state -> (its rows, the step it succeeded at, 0 if never).
    `oracle_tools` is `benchmarks/tabletop_oracle_plans.py` as a module (its `oracle_video` and `oracle_planning`)."""
    import torch
    from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE

    from lerobot_robodreamer.envs.alignment import plan_alignment
    from lerobot_robodreamer.envs.oracle import ExpertLookahead
    from tabletop_plan_alignment import resize_frames

    cfg = policy.config
    expert = ExpertLookahead(env)
    expert.reset()
    policy.reset()
    generator = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng([seed, 34])
    obs = env.unwrapped._obs()
    rows, since, expert_chunk, succeeded_at, aligned = [], 0, False, 0, False
    with oracle_tools.oracle_planning(policy) as hand_plan:
        for step in range(env.unwrapped._max_episode_steps):
            replans = policy.plans_next_step()
            if oracle_plans and replans:  # hand the loop the expert's future instead of a sample
                hand_plan(oracle_tools.oracle_video(expert.plan(cfg.plan_frames, cfg.frame_stride), cfg.image_size))
            frame = torch.from_numpy(np.asarray(obs["pixels"], dtype=np.uint8)).permute(2, 0, 1).float() / 255
            batch = pre({cfg.camera_key: frame, OBS_STATE: torch.from_numpy(obs["agent_pos"]), "task": text})
            action = np.asarray(post(policy.select_action(batch, generator=generator)).detach().cpu().numpy(),
                                dtype=np.float32).reshape(-1)
            since = 0 if replans else since
            target, gap = policy.tracked_plan_target(since)
            if replans:  # the colour detector on the new plan's last frame, at the camera's size as the plan scorer
                first = np.asarray(obs["pixels"], dtype=np.uint8)
                last = to_uint8_image(policy.tracked_plan_target(cfg.replan_every - 1)[0])  # the plan's last frame
                aligned = plan_alignment(np.stack([first, resize_frames([last], first.shape[0])[0]]), text)["aligned"]
            since += 1
            label = expert.expert.act()  # the expert from this state (its phase read off the simulator)
            if step % cfg.frame_stride == 0:
                expert_chunk = bool(rng.random() < expert_fraction)
            rows.append({OBS_IMAGE: np.asarray(obs["pixels"], dtype=np.uint8), OBS_STATE: obs["agent_pos"],
                         ACTION: np.asarray(label, dtype=np.float32), PLAN_TARGET: to_uint8_image(target),
                         f"{PLAN_TARGET}_gap": np.array([gap.item()], dtype=np.float32),
                         f"{PLAN_TARGET}_aligned": np.array([float(aligned)], dtype=np.float32)})
            obs, _, _, _, info = env.step(label if expert_chunk else action)
            if info["is_success"] and not succeeded_at:
                succeeded_at = step + 1
            if succeeded_at and step + 1 >= succeeded_at + AFTER_SUCCESS:
                break
        return rows, succeeded_at


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", type=Path, required=True, help="the policy whose closed loop runs")
    ap.add_argument("--episodes", type=int, required=True)
    ap.add_argument("--seed", type=int, required=True, help="demonstration seed (make_demos.episode_seed)")
    ap.add_argument("--oracle-fraction", type=float, default=0.3,
                    help="the fraction of episodes whose loop follows the expert's look-ahead instead of the model")
    ap.add_argument("--expert-fraction", type=float, default=0.25,
                    help="the fraction of 4-step chunks in which the expert's actions are executed")
    ap.add_argument("--split", default="train", help="the instructions (a split name)")
    ap.add_argument("--output", type=Path, required=True, help="the new dataset's root (must not exist)")
    args = ap.parse_args(argv)
    if args.episodes < 1 or not 0 <= args.oracle_fraction <= 1 or not 0 <= args.expert_fraction <= 1:
        raise SystemExit(f"--episodes must be >= 1 and the fractions in [0, 1], got {args.episodes}, "
                         f"{args.oracle_fraction} and {args.expert_fraction}")
    if args.output.exists():
        raise SystemExit(f"--output {args.output} exists: choose a new folder, so that nothing already written is touched")

    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_robodreamer.envs.demo_writer import ShardWriter
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.make_demos import dataset_features, episode_instruction, episode_seed
    from lerobot_robodreamer.envs.split import resolve_task

    sys.path.insert(0, str(REPO / "benchmarks"))
    sys.path.insert(0, str(REPO / "benchmarks" / "recipes"))
    from policy_recovery_demos import finish_dataset, oracle_plans_module
    from tabletop_plan_alignment import load_policy

    oracle_tools = oracle_plans_module()
    policy, pre = load_policy(args.checkpoint)
    if not policy.config.track_plan:
        raise SystemExit(f"{args.checkpoint} does not follow one plan (track_plan=false): its loop reads no plan frame "
                         "between re-plans, which is what this records")
    post = make_pre_post_processors(policy.config, pretrained_path=str(args.checkpoint))[1]
    size = policy.config.image_features[policy.config.camera_key].shape[-1]
    features = dataset_features(size, False) | plan_target_features(policy.config.image_size)
    instructions = [ins.text for ins in resolve_task(args.split)]
    texts = [episode_instruction(instructions, i, args.seed) for i in range(args.episodes)]
    tasks = list(dict.fromkeys(texts))
    env = RoboDreamerTabletopEnv(task=args.split, image_size=size)
    fps = env.metadata["render_fps"]
    work = args.output.with_name(args.output.name + ".work")
    writer = ShardWriter(work / "shard-000000", features, fps, tasks, first_episode=0, first_frame=0)
    records, start = [], time.time()
    try:
        for index, text in enumerate(texts):
            seed = episode_seed(index, 0, args.seed)
            oracle_plans = bool(np.random.default_rng([args.seed, index, 3]).random() < args.oracle_fraction)
            env.reset(seed=seed, options={"instruction": text})
            rows, succeeded_at = loop_episode(policy, pre, post, env, text, seed, oracle_plans, args.expert_fraction,
                                              oracle_tools)
            writer.add_episode(rows, text)
            records.append({"episode": index, "instruction": text, "oracle_plans": oracle_plans, "frames": len(rows),
                            "succeeded_at": succeeded_at})
            if (index + 1) % 25 == 0:
                print(f"{index + 1}/{args.episodes} episodes, {time.time() - start:.0f} s", flush=True)
    except BaseException:
        writer.abort()
        raise
    finally:
        env.close()
    writer.close()
    summary = {"checkpoint": str(args.checkpoint), "episodes": args.episodes, "seed": args.seed,
               "oracle_fraction": args.oracle_fraction, "expert_fraction": args.expert_fraction, "split": args.split,
               "seconds": round(time.time() - start, 1), "frames": sum(r["frames"] for r in records),
               "succeeded": {kind: [sum(bool(r["succeeded_at"]) for r in records if r["oracle_plans"] == o),
                                    sum(r["oracle_plans"] == o for r in records)]
                             for kind, o in (("model_plans", False), ("oracle_plans", True))},
               "command": " ".join(["python", "benchmarks/recipes/loop_dagger_demos.py", *(argv or sys.argv[1:])]),
               "records": records}
    finish_dataset(work, args.output, "local/robodreamer_tabletop_loop_dagger", fps, tasks, features, args.checkpoint,
                   summary)
    print(f"Wrote {args.episodes} episodes ({summary['frames']} frames) to {args.output} in {summary['seconds']} s; "
          f"succeeded under the loop: {summary['succeeded']}")
    return args.output


if __name__ == "__main__":
    main()
