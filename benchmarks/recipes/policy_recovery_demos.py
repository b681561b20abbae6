"""Recovery demonstrations from the closed loop's own states (DAgger-style, not in the paper), for an IDM stage.

    python benchmarks/recipes/policy_recovery_demos.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
        --plans oracle --episodes 500 --seed 7 --output outputs/dagger/oracle

Each episode runs the checkpoint's own closed loop (its pre-processor, `select_action`, post-processor, as
lerobot-eval does) on a training instruction for a random 0..`--max-lead-in` steps, unrecorded, and then records the
scripted expert finishing the task from wherever the loop left it. The loop follows `--plans`: `oracle`, the
expert's look-ahead (a perfect world model: the states the inverse dynamics itself drifts to), or `model`, the
checkpoint's own plans (the states the shipped loop visits). A lead-in in which the loop succeeds is replayed on the
same layout with the same plan noise, stopped at a random step before that success, so no episode starts solved. Why: the inverse dynamics was trained on the expert's
states only, and the closed loop fails on the ones it reaches itself. Read far (the plan's last frame) on perfect
plans, its pushes come down on the block, weld it to the closed fingers and lift it (21 of 33 seen pushes succeed,
against 30 of 33 read near). A recording is the expert's own, so its frame pairs and actions agree whatever the loop
did before; an episode whose expert fails (a push already lifted stays failed) is retried from a fresh layout.

The output is a LeRobotDataset v3 in `robodreamer-make-demos`' schema (`meta/robodreamer_components.json`
included), so `merge_demos.py` merges it with the IDM's demonstrations. Reset seeds come from `make_demos.episode_seed`
with `--seed` (use one that no other demonstration set uses, so layouts are not repeated; evaluation seeds stay held
out). `meta/robodreamer_demos.json` records the lead-ins: their lengths and where the loop had succeeded on its own.

Statistics: lerobot-train normalises with its dataset's `meta/stats.json`, even in a stage that starts from a
checkpoint, and `swap_inverse_dynamics.py` refuses an IDM trained on other statistics. So by default
(`--statistics checkpoint`) the state and action entries of `meta/stats.json` are the checkpoint's normaliser's, and
an IDM stage from the checkpoint on this dataset reads and writes the units it was trained in; the dataset's own
statistics are kept beside them in `meta/robodreamer_own_stats.json`. `--statistics own` leaves LeRobot's.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def oracle_plans_module():
    spec = importlib.util.spec_from_file_location("tabletop_oracle_plans", REPO / "benchmarks" / "tabletop_oracle_plans.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def lead_in(policy, pre, post, env, text: str, steps: int, plans: str, generator, oracle_tools) -> tuple[dict, int]:
    """Run the checkpoint's closed loop for up to `steps` steps from the env's just-reset state -> (the last
    observation, the step at which the loop succeeded on its own, 0 if it did not). `oracle_tools` is
    `benchmarks/tabletop_oracle_plans.py` as a module (`oracle_plans_module`)."""
    import torch

    from lerobot_robodreamer.envs.oracle import ExpertLookahead

    cfg = policy.config
    obs = env.unwrapped._obs()
    oracle = ExpertLookahead(env)
    oracle.reset()
    policy.reset()
    with oracle_tools.oracle_planning(policy) as hand_plan:
        for step in range(1, steps + 1):
            if plans == "oracle" and policy.plans_next_step():  # hand the loop the expert's future instead of a sample
                hand_plan(oracle_tools.oracle_video(oracle.plan(cfg.plan_frames, cfg.frame_stride), cfg.image_size))
            frame = torch.from_numpy(np.asarray(obs["pixels"], dtype=np.uint8)).permute(2, 0, 1).float() / 255
            batch = pre({cfg.camera_key: frame, "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text})
            action = np.asarray(post(policy.select_action(batch, generator=generator)).detach().cpu().numpy(),
                                dtype=np.float32).reshape(-1)
            oracle.track()
            obs, _, _, _, info = env.step(action)
            if info["is_success"]:
                return obs, step
        return obs, 0


def finish_dataset(work: Path, output: Path, repo_id: str, fps: int, tasks: list[str], features: dict,
                   statistics_from: Path | None, summary: dict) -> None:
    """The closed shard under `work` -> the LeRobotDataset `output`: its parsed components, the checkpoint's state and
    action statistics (`statistics_from`, or None for the dataset's own) and `meta/robodreamer_demos.json`; `work`
    is removed only once all of it is written."""
    import shutil

    from lerobot_robodreamer.dataset_meta import write_components_file
    from lerobot_robodreamer.envs.demo_writer import merge_shards
    from lerobot_robodreamer.envs.make_demos import ROBOT_TYPE

    sys.path.insert(0, str(REPO / "benchmarks" / "recipes"))
    from checkpoint_files import pin_dataset_statistics

    merge_shards([work / "shard-000000"], output, repo_id=repo_id, fps=fps, robot_type=ROBOT_TYPE, tasks=tasks,
                 features=features)
    write_components_file(output, tasks)
    if statistics_from is not None:
        pin_dataset_statistics(output, statistics_from)
    (output / "meta" / "robodreamer_demos.json").write_text(json.dumps(summary, indent=2) + "\n")
    shutil.rmtree(work)


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", type=Path, required=True, help="the policy whose closed loop leads in")
    ap.add_argument("--plans", choices=["oracle", "model"], default="oracle")
    ap.add_argument("--episodes", type=int, required=True)
    ap.add_argument("--seed", type=int, required=True, help="demonstration seed (make_demos.episode_seed)")
    ap.add_argument("--max-lead-in", type=int, default=48, help="closed-loop steps before the expert takes over, at most")
    ap.add_argument("--split", default="train", help="the instructions (a split name)")
    ap.add_argument("--output", type=Path, required=True, help="the new dataset's root (must not exist)")
    ap.add_argument("--statistics", choices=["checkpoint", "own"], default="checkpoint",
                    help="the state and action statistics in meta/stats.json (see above)")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.max_lead_in < 0:
        raise SystemExit(f"--episodes must be >= 1 and --max-lead-in >= 0, got {args.episodes} and {args.max_lead_in}")
    if args.output.exists():
        raise SystemExit(f"--output {args.output} exists: choose a new folder, so that nothing already written is touched")

    import torch
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE

    from lerobot_robodreamer.envs.demo_writer import ShardWriter
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.expert import RETREAT_STEPS, record_expert
    from lerobot_robodreamer.envs.make_demos import MAX_ATTEMPTS, dataset_features, episode_instruction, episode_seed
    from lerobot_robodreamer.envs.split import resolve_task

    sys.path.insert(0, str(REPO / "benchmarks"))
    from tabletop_plan_alignment import load_policy

    oracle_tools = oracle_plans_module()
    policy, pre = load_policy(args.checkpoint)
    post = make_pre_post_processors(policy.config, pretrained_path=str(args.checkpoint))[1]
    size = policy.config.image_features[policy.config.camera_key].shape[-1]
    instructions = [ins.text for ins in resolve_task(args.split)]
    texts = [episode_instruction(instructions, i, args.seed) for i in range(args.episodes)]
    tasks = list(dict.fromkeys(texts))
    # The expert gets the tabletop's 80 steps after the longest lead-in, so a late take-over can still finish.
    env = RoboDreamerTabletopEnv(task=args.split, image_size=size, episode_length=args.max_lead_in + 80)
    fps = env.metadata["render_fps"]
    work = args.output.with_name(args.output.name + ".work")
    writer = ShardWriter(work / "shard-000000", dataset_features(size, False), fps, tasks, first_episode=0, first_frame=0)
    records, start = [], time.time()
    try:
        for index, text in enumerate(texts):
            for attempt in range(MAX_ATTEMPTS):
                seed = episode_seed(index, attempt, args.seed)
                rng = np.random.default_rng([args.seed, index, attempt])
                steps, loop_succeeded = int(rng.integers(0, args.max_lead_in + 1)), 0
                for _ in range(2):  # a loop that succeeds leads in again, stopped before its success (it replays)
                    env.reset(seed=seed, options={"instruction": text})
                    obs, succeeded_at = lead_in(policy, pre, post, env, text, steps, args.plans,
                                                torch.Generator().manual_seed(seed), oracle_tools)
                    if not succeeded_at:
                        break
                    loop_succeeded, steps = succeeded_at, int(rng.integers(0, succeeded_at))
                episode = record_expert(env, obs, retreat_steps=RETREAT_STEPS)
                records.append({"episode": index, "attempt": attempt, "instruction": text, "lead_in": steps,
                                "loop_succeeded_at": loop_succeeded, "expert_succeeded": episode.success})
                if episode.success:
                    hold = np.r_[0.0, 0.0, 0.0, episode.actions[-1][3]].astype(np.float32)  # no-op: keep the gripper
                    writer.add_episode([{OBS_IMAGE: o["pixels"], OBS_STATE: o["agent_pos"], ACTION: a} for o, a in
                                        zip(episode.observations, [*episode.actions, hold], strict=True)], text)
                    break
            else:
                raise RuntimeError(f"The expert failed {MAX_ATTEMPTS} times after the loop on {text!r} (episode {index}).")
            if (index + 1) % 50 == 0:
                print(f"{index + 1}/{args.episodes} episodes, {time.time() - start:.0f} s", flush=True)
    except BaseException:
        writer.abort()
        raise
    finally:
        env.close()
    writer.close()
    kept = [r for r in records if r["expert_succeeded"]]
    summary = {"checkpoint": str(args.checkpoint), "plans": args.plans, "episodes": args.episodes, "seed": args.seed,
               "max_lead_in": args.max_lead_in, "split": args.split, "seconds": round(time.time() - start, 1),
               "attempts": len(records), "expert_failed_attempts": len(records) - len(kept),
               "loop_succeeded_in_first_lead_in": sum(bool(r["loop_succeeded_at"]) for r in kept),
               "mean_lead_in": float(np.mean([r["lead_in"] for r in kept])),
               "command": " ".join(["python", "benchmarks/recipes/policy_recovery_demos.py", *(argv or sys.argv[1:])]),
               "records": records}
    finish_dataset(work, args.output, "local/robodreamer_tabletop_policy_recovery", fps, tasks, dataset_features(size, False),
                   args.checkpoint if args.statistics == "checkpoint" else None, summary)
    print(f"Wrote {args.episodes} episodes to {args.output} in {summary['seconds']} s "
          f"({summary['expert_failed_attempts']} expert attempts failed after the loop and were retried)")
    return args.output


if __name__ == "__main__":
    main()
