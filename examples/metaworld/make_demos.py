"""Meta-World demonstrations for RoboDreamer, written as a LeRobotDataset v3 that matches `lerobot-eval`.

    python examples/metaworld/make_demos.py --tasks reach-v3,button-press-topdown-v3,drawer-close-v3 \
        --episodes 20 --output data/metaworld [--seed 0] [--no-video]
    python examples/metaworld/make_demos.py --score-only --tasks reach-v3 --score-seeds 1000:1100

The demonstrations come from Meta-World's own scripted policies (`metaworld.policies`, the class LeRobot
maps each task to in `lerobot/envs/metaworld_config.json` -> `TASK_POLICY_MAPPING`), rolled out in
LeRobot's own Meta-World wrapper, `lerobot.envs.metaworld.MetaworldEnv`: the class that
`lerobot-eval --env.type=metaworld --env.task=<task>` builds. The subclass below changes nothing in it; it
only keeps the raw 39-D Meta-World observation that the scripted policies read (the wrapper hands a policy
just the camera and the first 4 numbers). So the camera (``corner2``, moved and flipped as LeRobot does),
image size, state, action space, seeding, episode horizon and success test are exactly those of the eval.

Dataset features, the keys `lerobot-eval` feeds a policy after `preprocess_observation`:
``observation.image`` (480, 480, 3) uint8 (AV1 video, or PNG images with ``--no-video``), ``observation.state`` (4,)
(hand xyz, gripper opening = the wrapper's ``agent_pos``), ``action`` (4,) in [-1, 1] (the scripted
action, clipped as Meta-World clips it), fps 80 (LeRobot's ``MetaworldEnv.fps``), and as ``task`` LeRobot's
language description of the task (``TASK_DESCRIPTIONS``, the string ``lerobot-eval`` passes as
``batch["task"]``). Each episode is the scripted rollout up to its first success, then that successful
observation once more with a no-op action (as in the tabletop demos), so every video ends in the goal state.
Only successful scripted episodes are kept; a failure is skipped and the next seed is tried. The attempts
and successes per task are recorded in ``meta/metaworld_demos.json``: the scripted policy's success rate
through this wrapper, the reference for any learned policy.

Seeds: task k, attempt j resets with seed ``DEMO_SEED_BASE + 10_000 * k + j + 100_000 * --seed``, all far
from the seeds `lerobot-eval` uses (``--seed`` (default 1000) + episode index), so evaluation layouts are
held out. ``--score-only`` rolls the scripted policy out without rendering (physics and success are
untouched by the camera) on any seed range, e.g. exactly the ones `lerobot-eval` will use;
``--score-policy zero|random`` scores a no-motion or uniformly random policy the same way.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

DEMO_SEED_BASE = 1_000_000
SEEDS_PER_TASK = 10_000
FPS = 80  # lerobot.envs.configs.MetaworldEnv.fps (and MetaworldEnv.metadata["render_fps"])
IMAGE_SHAPE = (480, 480, 3)  # what the wrapper renders (Meta-World's default 480 x 480 offscreen camera)
STATE_NAMES = ["hand_x", "hand_y", "hand_z", "gripper_opening"]
ACTION_NAMES = ["dx", "dy", "dz", "grab_effort"]
ROBOT_TYPE = "sawyer"
REPO_ID = "local/metaworld_robodreamer"
RECORD_FILE = "meta/metaworld_demos.json"
DEFAULT_TASKS = "reach-v3,button-press-topdown-v3,drawer-close-v3"

OBS_IMAGE, OBS_STATE, ACTION = "observation.image", "observation.state", "action"


def make_env(task: str, render: bool = True):
    """LeRobot's `MetaworldEnv` for `task` (as lerobot-eval builds it), keeping the raw observation."""
    from lerobot.envs.metaworld import MetaworldEnv

    class ScriptedMetaworldEnv(MetaworldEnv):
        """The LeRobot wrapper, unchanged, plus `raw_obs` (the 39-D vector the scripted policies read).

        ``render=False`` skips the camera, for scoring the scripted policy cheaply; the simulation, the seeding
        and the success test are the wrapper's own either way.
        """

        def __init__(self, task: str, render: bool):
            super().__init__(task=task, obs_type="pixels_agent_pos")
            self.render_images = render
            self.raw_obs: np.ndarray | None = None

        def _format_raw_obs(self, raw_obs):
            self.raw_obs = np.array(raw_obs, dtype=np.float64)
            if not self.render_images:
                return {"agent_pos": raw_obs[:4]}
            return super()._format_raw_obs(raw_obs)

    return ScriptedMetaworldEnv(task, render)


def dataset_features(video: bool) -> dict:
    return {
        OBS_IMAGE: {"dtype": "video" if video else "image", "shape": IMAGE_SHAPE, "names": ["height", "width", "channels"]},
        OBS_STATE: {"dtype": "float32", "shape": (4,), "names": STATE_NAMES},
        ACTION: {"dtype": "float32", "shape": (4,), "names": ACTION_NAMES},
    }


BASELINES = ("zero", "random")  # reference points: no motion, and uniform random actions in [-1, 1]^4


def rollout_scripted(env, seed: int, policy: str = "scripted") -> tuple[bool, list[dict]]:
    """One episode from `env.reset(seed=seed)`; returns (success, frames up to the first success).

    `policy` is "scripted" (Meta-World's scripted policy for the task) or a baseline of `BASELINES` (the
    random one draws from a generator seeded with `seed`). A frame pairs an observation with the action
    taken from it. On success the successful observation is appended with a no-op action (zero motion, the
    last grab effort). The horizon is the wrapper's own `_max_episode_steps` (500, as in lerobot-eval).
    """
    if policy not in ("scripted", *BASELINES):
        raise ValueError(f"policy must be 'scripted' or one of {BASELINES}, got {policy!r}")
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    frames: list[dict] = []
    for _ in range(env._max_episode_steps):
        if policy == "scripted":
            action = env.expert_policy.get_action(env.raw_obs)
        elif policy == "zero":
            action = np.zeros(4)
        else:
            action = rng.uniform(-1.0, 1.0, size=4)
        action = np.clip(action, -1.0, 1.0).astype(np.float32)
        frames.append({"obs": obs, "action": action})
        obs, _, terminated, truncated, info = env.step(action)
        if info["is_success"]:
            hold = np.array([0.0, 0.0, 0.0, action[3]], dtype=np.float32)
            frames.append({"obs": obs, "action": hold})
            return True, frames
        if terminated or truncated:
            break
    return False, frames


def score_scripted(task: str, seeds, policy: str = "scripted") -> dict:
    """Success of the scripted policy (or a baseline) through the wrapper on `seeds`, without rendering."""
    env = make_env(task, render=False)
    successes, lengths = [], []
    try:
        for seed in seeds:
            ok, frames = rollout_scripted(env, int(seed), policy)
            successes.append(ok)
            lengths.append(len(frames) - 1 if ok else len(frames))
    finally:
        env.close()
    return {
        "task": task, "policy": policy, "seeds": [int(seeds[0]), int(seeds[-1]) + 1], "n_episodes": len(successes),
        "n_success": int(sum(successes)), "pc_success": 100.0 * sum(successes) / len(successes),
        "mean_steps_to_success": float(np.mean([n for n, ok in zip(lengths, successes) if ok])) if any(successes) else None,
    }  # fmt: skip


def task_seed(task_index: int, attempt: int, seed: int) -> int:
    if not (0 <= attempt < SEEDS_PER_TASK and 0 <= seed < 1000):
        raise ValueError(f"attempt {attempt} or --seed {seed} out of range")
    return DEMO_SEED_BASE + 100_000 * seed + SEEDS_PER_TASK * task_index + attempt


def make_demos(tasks: list[str], episodes: int, output: Path, seed: int = 0, video: bool = True,
               repo_id: str = REPO_ID, max_attempts: int = 5) -> dict:
    """Write `episodes` successful scripted episodes per task to a new LeRobotDataset at `output`."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.envs.metaworld import TASK_DESCRIPTIONS

    from lerobot_robodreamer.dataset_meta import write_components_file

    unknown = [t for t in tasks if t not in TASK_DESCRIPTIONS]
    if unknown:
        raise ValueError(f"Unknown Meta-World task(s) {unknown}; LeRobot knows {sorted(TASK_DESCRIPTIONS)}.")
    if output.exists():
        raise FileExistsError(f"{output} exists; LeRobotDataset.create needs a new folder.")
    ds = LeRobotDataset.create(repo_id=repo_id, fps=FPS, features=dataset_features(video), root=output,
                               robot_type=ROBOT_TYPE, use_videos=video)  # fmt: skip
    record = {"tasks": {}, "fps": FPS, "seed": seed, "episodes_per_task": episodes, "video": video,
              "demo_seed_base": DEMO_SEED_BASE, "source": "metaworld.policies via lerobot.envs.metaworld.MetaworldEnv"}  # fmt: skip
    start = time.time()
    try:
        for k, task in enumerate(tasks):
            env = make_env(task, render=True)
            description = env.task_description
            attempts, kept, lengths = 0, 0, []
            try:
                while kept < episodes:
                    if attempts >= max_attempts * episodes:
                        raise RuntimeError(f"The scripted policy of {task} failed {attempts - kept} of {attempts} times.")
                    ok, frames = rollout_scripted(env, task_seed(k, attempts, seed))
                    attempts += 1
                    if not ok:
                        continue
                    for f in frames:
                        ds.add_frame({
                            OBS_IMAGE: f["obs"]["pixels"], OBS_STATE: np.asarray(f["obs"]["agent_pos"], dtype=np.float32),
                            ACTION: f["action"], "task": description,
                        })  # fmt: skip
                    ds.save_episode()
                    kept += 1
                    lengths.append(len(frames))
                    print(f"{task}: episode {kept}/{episodes}, {len(frames)} frames ({time.time() - start:.0f} s)", flush=True)
            finally:
                env.close()
            record["tasks"][task] = {
                "description": description, "scripted_policy": type(env.expert_policy).__name__,
                "attempts": attempts, "successes": kept, "pc_success": 100.0 * kept / attempts,
                "frames": int(sum(lengths)), "mean_episode_frames": float(np.mean(lengths)),
            }  # fmt: skip
    finally:
        ds.finalize()
    write_components_file(output, [TASK_DESCRIPTIONS[t] for t in tasks])
    record["seconds"] = round(time.time() - start, 1)
    (output / RECORD_FILE).write_text(json.dumps(record, indent=2) + "\n")
    return record


def _seed_range(text: str) -> range:
    lo, hi = (int(x) for x in text.split(":"))
    return range(lo, hi)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tasks", default=DEFAULT_TASKS, help="comma-separated Meta-World task names (LeRobot's)")
    ap.add_argument("--episodes", type=int, default=20, help="successful scripted episodes per task")
    ap.add_argument("--output", type=Path, help="dataset root (a new folder; will hold meta/)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--video", action=argparse.BooleanOptionalAction, default=True,
                    help="AV1 video (default) or PNG images; images train ~4x slower (see docs/metaworld.md)")
    ap.add_argument("--repo-id", default=REPO_ID)
    ap.add_argument("--score-only", action="store_true", help="only score the scripted policy (no rendering)")
    ap.add_argument("--score-policy", default="scripted", choices=("scripted", *BASELINES), help="for --score-only")
    ap.add_argument("--score-seeds", type=_seed_range, default=range(1000, 1100), help="LO:HI for --score-only")
    args = ap.parse_args(argv)
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    if args.score_only:
        print(json.dumps([score_scripted(t, args.score_seeds, args.score_policy) for t in tasks], indent=2))
        return
    if args.output is None:
        ap.error("--output is required unless --score-only")
    try:
        record = make_demos(tasks, args.episodes, args.output, args.seed, args.video, args.repo_id)
    except (ValueError, FileExistsError) as e:
        sys.exit(f"make_demos: error: {e}")
    print(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
