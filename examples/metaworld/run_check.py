"""External check on LeRobot's built-in Meta-World benchmark: scripted demos -> lerobot-train -> lerobot-eval.

    /work/venv-metaworld/bin/python examples/metaworld/run_check.py --output outputs/metaworld_check \
        [--tasks reach-v3,button-press-topdown-v3,drawer-close-v3] [--episodes 20] [--steps 1500] \
        [--eval-episodes 5] [--results benchmarks/results/metaworld.json]

Needs the `metaworld` extra (`pip install -e ".[metaworld]"`: metaworld 3.0.0 with a MuJoCo 3.x; see
docs/metaworld.md). Everything runs on the CPU and offline. Steps:

1. `make_demos.py`: Meta-World's own scripted policies, rolled out in LeRobot's `MetaworldEnv` wrapper, written
   as a LeRobotDataset v3 with the observation keys and shapes `lerobot-eval` feeds a policy.
2. The scripted policies are also scored, without rendering, on the exact seeds `lerobot-eval` will use and on
   100 seeds: the reference success rate; so are two baselines, no motion and uniform random actions.
3. `lerobot-train --policy.type=robodreamer` on the demos (a small CPU budget).
4. `lerobot-eval --env.type=metaworld --env.task=<tasks>` on the checkpoint: LeRobot's own rollout, horizon
   (the wrapper's 500 steps) and success test; it writes `eval_info.json`.

With ``--max-episode-steps N`` (N < 500) step 4 runs lerobot-eval's own `main()` with the wrapper's horizon
lowered to N (nothing else changed): cheaper, and a lower bound on the 500-step success. The results JSON
says which protocol produced every number.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import make_demos as demos  # noqa: E402

BIN = Path(sys.executable).parent
REPO_ID = demos.REPO_ID
WRAPPER_HORIZON = 500  # lerobot.envs.metaworld.MetaworldEnv._max_episode_steps

# lerobot-eval's main() with the Meta-World wrapper's horizon lowered; argv after the script are lerobot-eval's.
HORIZON_SHIM = """
import sys
import lerobot.envs.metaworld as mw
HORIZON = int(sys.argv[1])
_init = mw.MetaworldEnv.__init__
def _short(self, *a, **k):
    _init(self, *a, **k)
    self._max_episode_steps = HORIZON
mw.MetaworldEnv.__init__ = _short
from lerobot.scripts.lerobot_eval import main
sys.argv = ["lerobot-eval", *sys.argv[2:]]
main()
"""


def run(cmd: list[str], log: Path) -> float:
    """Run `cmd` (its output to `log`); exit with the log's tail on failure. Returns the wall time."""
    print("$", " ".join(cmd), flush=True)
    start = time.time()
    with log.open("w") as out:
        proc = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    if proc.returncode != 0:
        sys.exit(f"command failed ({proc.returncode}); see {log}:\n" + log.read_text()[-3000:])
    seconds = time.time() - start
    print(f"  done in {seconds:.0f} s (log: {log})", flush=True)
    return seconds


def cpu_seconds_of_children() -> float:
    usage = os.times()
    return usage.children_user + usage.children_system


def wilson(k: int, n: int, z: float = 1.96) -> list[float]:
    """95 % Wilson score interval of k successes in n, in percent."""
    if n == 0:
        return [0.0, 100.0]
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return [round(100 * max(0.0, centre - half), 1), round(100 * min(1.0, centre + half), 1)]


def versions() -> dict:
    out = {"python": platform.python_version()}
    for dist in ("lerobot", "metaworld", "mujoco", "torch", "gymnasium", "lerobot_policy_robodreamer"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out


def final_train_loss(log: Path) -> float | None:
    losses = re.findall(r"(?<![\w])loss:([0-9.]+)", log.read_text())  # the total, not diffusion_loss / idm_loss
    return float(losses[-1]) if losses else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--output", type=Path, default=Path("outputs/metaworld_check"))
    ap.add_argument("--tasks", default=demos.DEFAULT_TASKS)
    ap.add_argument("--episodes", type=int, default=20, help="scripted demonstrations per task")
    ap.add_argument("--steps", type=int, default=1500, help="lerobot-train steps")
    ap.add_argument("--batch-size", type=int, default=8)
    ap.add_argument("--eval-episodes", type=int, default=5, help="lerobot-eval episodes per task")
    ap.add_argument("--eval-batch-size", type=int, default=0, help="lerobot-eval vector-env size (0 = --eval-episodes)")
    ap.add_argument("--max-episode-steps", type=int, default=WRAPPER_HORIZON,
                    help=f"eval horizon; {WRAPPER_HORIZON} (the wrapper's) runs the lerobot-eval CLI unchanged")
    ap.add_argument("--seed", type=int, default=0, help="training seed and demo seed")
    ap.add_argument("--eval-seed", type=int, default=1000, help="lerobot-eval --seed (episode i of each task: seed + i)")
    ap.add_argument("--policy-arg", action="append", default=[], metavar="--policy.FIELD=VALUE",
                    help="extra lerobot-train policy arguments (repeatable)")
    ap.add_argument("--eval-policy-arg", action="append", default=[], metavar="--policy.FIELD=VALUE",
                    help="extra lerobot-eval policy overrides (repeatable)")
    ap.add_argument("--data", type=Path, default=None, help="reuse an existing demo dataset instead of writing one")
    ap.add_argument("--checkpoint", type=Path, default=None, help="skip training: evaluate this pretrained_model")
    ap.add_argument("--results", type=Path, default=None, help="also write the results JSON here")
    ap.add_argument("--stop-after", choices=("demos", "train"), default=None, help="stop after this stage")
    ap.add_argument("--note", action="append", default=[], help="a note for the results JSON (repeatable)")
    ap.add_argument("--reuse-eval", action="store_true", help="summarise an existing eval_info.json instead of evaluating")
    args = ap.parse_args()
    if not 1 <= args.max_episode_steps <= WRAPPER_HORIZON:
        ap.error(f"--max-episode-steps must be in [1, {WRAPPER_HORIZON}]")
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    out = args.output.resolve()
    out.mkdir(parents=True, exist_ok=True)
    # Timings and commands of every stage, kept across invocations (e.g. --stop-after train, then --checkpoint).
    state_file = out / "run_state.json"
    state = json.loads(state_file.read_text()) if state_file.is_file() else {"timings": {}, "commands": {}}
    timings, commands = state["timings"], state["commands"]
    state.setdefault("invocations", []).append(" ".join([Path(sys.executable).name, *sys.argv]))

    def save_state() -> None:
        state_file.write_text(json.dumps(state, indent=2) + "\n")

    # 1. demonstrations
    data = args.data.resolve() if args.data else out / "data"
    if args.data is None:
        cmd = [sys.executable, str(HERE / "make_demos.py"), "--tasks", ",".join(tasks), "--episodes", str(args.episodes),
               "--output", str(data), "--seed", str(args.seed), "--video", "--repo-id", REPO_ID]  # fmt: skip
        c0 = cpu_seconds_of_children()
        timings["demos_wall_s"] = run(cmd, out / "make_demos.log")
        timings["demos_cpu_s"] = cpu_seconds_of_children() - c0
        commands["demos"] = " ".join(cmd)
        save_state()
    demo_record = json.loads((data / demos.RECORD_FILE).read_text())

    # 2. the scripted reference, on lerobot-eval's seeds and on 100 seeds
    eval_seeds = range(args.eval_seed, args.eval_seed + args.eval_episodes)
    seeds_100 = range(args.eval_seed, args.eval_seed + 100)
    scripted, baselines = {}, {}
    for task in tasks:
        on_eval = demos.score_scripted(task, eval_seeds)
        on_100 = demos.score_scripted(task, seeds_100)
        scripted[task] = {"eval_seeds": on_eval, "seeds_100": on_100}
        print(f"scripted {task}: {on_eval['pc_success']:.0f} % on the eval seeds, {on_100['pc_success']:.0f} % on 100 seeds")
        baselines[task] = {
            kind: {"pc_success_on_eval_seeds": demos.score_scripted(task, eval_seeds, kind)["pc_success"],
                   "pc_success_on_100_seeds": demos.score_scripted(task, seeds_100, kind)["pc_success"]}
            for kind in demos.BASELINES
        }  # fmt: skip
    if args.stop_after == "demos":
        return

    # 3. training
    train_dir = out / "train"
    policy_args = ["--policy.image_size=32", "--policy.idm_backbone=small_cnn", *args.policy_arg]
    if args.checkpoint is None:
        cmd = [str(BIN / "lerobot-train"), "--policy.type=robodreamer", "--policy.device=cpu", "--policy.push_to_hub=false",
               *policy_args, f"--dataset.repo_id={REPO_ID}", f"--dataset.root={data}", "--dataset.video_backend=pyav",
               f"--output_dir={train_dir}", f"--steps={args.steps}", f"--batch_size={args.batch_size}",
               f"--save_freq={args.steps}", "--log_freq=50", "--num_workers=0", "--wandb.enable=false",
               f"--seed={args.seed}"]  # fmt: skip
        c0 = cpu_seconds_of_children()
        timings["train_wall_s"] = run(cmd, out / "train.log")
        timings["train_cpu_s"] = cpu_seconds_of_children() - c0
        commands["train"] = " ".join(cmd)
        state["train"] = {"steps": args.steps, "batch_size": args.batch_size, "policy_args": policy_args}
        save_state()
        checkpoint = train_dir / "checkpoints" / "last" / "pretrained_model"
    else:
        checkpoint = args.checkpoint.resolve()
    if args.stop_after == "train":
        return

    # 4. lerobot-eval
    eval_dir = out / f"eval_h{args.max_episode_steps}"
    batch = args.eval_batch_size or args.eval_episodes
    eval_args = [f"--policy.path={checkpoint}", "--policy.device=cpu", *args.eval_policy_arg, "--env.type=metaworld",
                 f"--env.task={','.join(tasks)}", f"--eval.n_episodes={args.eval_episodes}", f"--eval.batch_size={batch}",
                 "--eval.use_async_envs=false", f"--output_dir={eval_dir}", f"--seed={args.eval_seed}"]  # fmt: skip
    if args.max_episode_steps == WRAPPER_HORIZON:
        cmd, protocol = [str(BIN / "lerobot-eval"), *eval_args], "lerobot-eval CLI, unchanged (500-step horizon)"
    else:
        cmd = [sys.executable, "-c", HORIZON_SHIM, str(args.max_episode_steps), *eval_args]
        protocol = f"lerobot-eval main() with MetaworldEnv._max_episode_steps = {args.max_episode_steps} (a lower bound on the 500-step success)"
    if not (args.reuse_eval and (eval_dir / "eval_info.json").is_file()):
        c0 = cpu_seconds_of_children()
        timings["eval_wall_s"] = run(cmd, out / f"eval_h{args.max_episode_steps}.log")
        timings["eval_cpu_s"] = cpu_seconds_of_children() - c0
        commands["eval"] = " ".join(cmd if args.max_episode_steps == WRAPPER_HORIZON else ["python", "-c", "<HORIZON_SHIM>", *cmd[3:]])
        save_state()
    info = json.loads((eval_dir / "eval_info.json").read_text())

    per_task = {}
    for entry in info["per_task"]:
        task = entry["task_group"]
        successes = [bool(s) for s in entry["metrics"]["successes"]]
        k, n = sum(successes), len(successes)
        per_task[task] = {
            "description": demo_record["tasks"].get(task, {}).get("description"),
            "robodreamer": {"pc_success": 100.0 * k / n, "n_success": k, "n_episodes": n, "wilson95_pc": wilson(k, n),
                            "successes": successes, "seeds": list(range(args.eval_seed, args.eval_seed + n)),
                            "max_rewards": entry["metrics"]["max_rewards"], "sum_rewards": entry["metrics"]["sum_rewards"]},
            "scripted_policy": {
                "class": demo_record["tasks"].get(task, {}).get("scripted_policy"),
                "pc_success_on_eval_seeds": scripted[task]["eval_seeds"]["pc_success"],
                "pc_success_on_100_seeds": scripted[task]["seeds_100"]["pc_success"],
                "mean_steps_to_success": scripted[task]["seeds_100"]["mean_steps_to_success"],
                "pc_success_on_demo_seeds": demo_record["tasks"].get(task, {}).get("pc_success"),
            },
            "baselines": baselines[task],
            "demos": {k2: demo_record["tasks"].get(task, {}).get(k2) for k2 in ("successes", "attempts", "frames")},
        }  # fmt: skip
    overall = info["overall"]
    result = {
        "benchmark": "LeRobot built-in metaworld env (lerobot.envs.metaworld.MetaworldEnv), Meta-World MT1 tasks",
        "protocol": protocol,
        "horizon": args.max_episode_steps,
        "tasks": tasks,
        "per_task": per_task,
        "overall": {"pc_success": overall["pc_success"], "n_episodes": overall["n_episodes"],
                    "eval_s": overall.get("eval_s"), "eval_ep_s": overall.get("eval_ep_s")},
        "training": {**state.get("train", {"steps": None, "note": f"checkpoint given: {checkpoint}"}),
                     "demos_per_task": demo_record["episodes_per_task"],
                     "final_loss": final_train_loss(out / "train.log") if (out / "train.log").is_file() else None},
        "eval_policy_args": args.eval_policy_arg,
        "timings": {k2: round(v, 1) for k2, v in timings.items()},
        "versions": versions(),
        "machine": f"{os.cpu_count()} CPU cores, no GPU; every command under nice -n 19 with OMP_NUM_THREADS=1, MUJOCO_GL=egl",
        "commands": {"run_check_invocations": state["invocations"], **commands},
        "notes": args.note,
        "eval_info": str(eval_dir / "eval_info.json"),
    }  # fmt: skip
    text = json.dumps(result, indent=2) + "\n"
    (out / "results.json").write_text(text)
    if args.results:
        args.results.parent.mkdir(parents=True, exist_ok=True)
        args.results.write_text(text)
    for task, row in per_task.items():
        rd, sp = row["robodreamer"], row["scripted_policy"]
        rnd = row["baselines"]["random"]
        print(f"{task}: RoboDreamer {rd['n_success']}/{rd['n_episodes']} ({rd['pc_success']:.0f} %), "
              f"scripted {sp['pc_success_on_eval_seeds']:.0f} % on the same seeds, {sp['pc_success_on_100_seeds']:.0f} % on 100, "
              f"random actions {rnd['pc_success_on_eval_seeds']:.0f} % / {rnd['pc_success_on_100_seeds']:.0f} %")
    print(f"results: {out / 'results.json'}")


if __name__ == "__main__":
    main()
