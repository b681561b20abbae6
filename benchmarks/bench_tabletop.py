"""Tabletop benchmark figures: expert success per template, env speed, render time, alignment calibration.

For each of the 16 templates (verb x relation type) it runs `--episodes` scripted-expert episodes on
reset seeds 0.. (instruction k of the template's list for episode k), and reports the success rate,
mean/max steps, and how often the colour alignment score accepts the final frame (64 px and 32 px) and
rejects the initial one. It also times random-action env steps (physics + 64 px render) and the render
alone at 32/64/128 px, and runs a smaller expert sample with all 3 distractor blocks. Measures; asserts
nothing. Writes benchmarks/results/tabletop.json.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_tabletop.py            # 100 episodes per template
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections import defaultdict
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from lerobot_robodreamer.envs.alignment import plan_alignment  # noqa: E402
from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv  # noqa: E402
from lerobot_robodreamer.envs.expert import run_expert  # noqa: E402
from lerobot_robodreamer.envs.tasks import all_instructions  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "tabletop.json"


def templates() -> dict[str, list]:
    groups: dict[str, list] = defaultdict(list)
    for ins in all_instructions():
        groups[f"{ins.verb} X{'' if ins.relation is None else ' ' + ins.relation}{' Y' if ins.ref else ''}"].append(ins)
    return dict(groups)


def downsample(frame: np.ndarray) -> np.ndarray:
    h, w, c = frame.shape
    return frame.reshape(h // 2, 2, w // 2, 2, c).mean(axis=(1, 3)).round().astype(np.uint8)


def expert_sweep(episodes: int, n_distractors: int = 0, alignment: bool = True) -> dict:
    env = RoboDreamerTabletopEnv(image_size=64, n_distractors=n_distractors)
    report = {}
    for name, instructions in templates().items():
        ok, steps, al64, al32, al0, failures = [], [], [], [], [], []
        for k in range(episodes):
            ins = instructions[k % len(instructions)]
            obs, _ = env.reset(seed=k, options={"instruction": ins.text})
            first = obs["pixels"]
            success, n = run_expert(env)
            ok.append(success)
            steps.append(n)
            if not success:
                failures.append([ins.text, k])
            elif alignment:
                last = env.render()
                al64.append(plan_alignment(np.stack([first, last]), ins)["aligned"])
                al32.append(plan_alignment(np.stack([downsample(first), downsample(last)]), ins)["aligned"])
                al0.append(plan_alignment(first[None], ins)["aligned"])
        row = {
            "episodes": episodes,
            "success_rate": float(np.mean(ok)),
            "mean_steps": float(np.mean(steps)),
            "max_steps": int(np.max(steps)),
            "failures": failures[:10],
        }
        if alignment:
            row |= {
                "aligned_end_64px": float(np.mean(al64)),
                "aligned_end_32px": float(np.mean(al32)),
                "aligned_initial_64px": float(np.mean(al0)),
            }
        report[name] = row
        print(
            f"{name:32s} success {row['success_rate']:.3f}  steps {row['mean_steps']:.1f}/{row['max_steps']}",
            flush=True,
        )
    env.close()
    return report


def speed(n_steps: int) -> dict:
    env = RoboDreamerTabletopEnv(task="train", image_size=64)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    start, done = time.perf_counter(), 0
    while done < n_steps:
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        done += 1
        if terminated or truncated:
            env.reset()
    step_s = (time.perf_counter() - start) / n_steps
    t = time.perf_counter()
    for _ in range(50):
        env.reset()
    reset_s = (time.perf_counter() - t) / 50
    out = {"env_steps_per_s_64px": 1.0 / step_s, "step_ms_64px": 1e3 * step_s, "reset_ms": 1e3 * reset_s}
    for size in (32, 64, 128):
        e = RoboDreamerTabletopEnv(task="train", image_size=size)
        e.reset(seed=0)
        renderer = mujoco.Renderer(e.model, size, size)
        for _ in range(5):
            renderer.update_scene(e.data, camera="front")
            renderer.render()
        t = time.perf_counter()
        for _ in range(200):
            renderer.update_scene(e.data, camera="front")
            renderer.render()
        out[f"render_ms_{size}px"] = 1e3 * (time.perf_counter() - t) / 200
        renderer.close()
        e.close()
    t = time.perf_counter()
    for _ in range(n_steps):
        mujoco.mj_step(env.model, env.data)
    out["physics_substep_us"] = 1e6 * (time.perf_counter() - t) / n_steps
    out["substeps_per_env_step"] = env._n_substeps
    env.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=100, help="expert episodes per template")
    ap.add_argument("--distractor-episodes", type=int, default=20, help="per template, with 3 distractors")
    ap.add_argument("--speed-steps", type=int, default=2000)
    ap.add_argument("--output", type=Path, default=OUT)
    args = ap.parse_args()
    start = time.perf_counter()
    result = {
        "command": " ".join(["MUJOCO_GL=" + os.environ["MUJOCO_GL"], ".venv/bin/python", *sys.argv]),
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
            "MUJOCO_GL": os.environ["MUJOCO_GL"],
        },
        "speed": speed(args.speed_steps),
    }
    print(json.dumps(result["speed"], indent=2), flush=True)
    result["expert"] = expert_sweep(args.episodes)
    rates = [r["success_rate"] for r in result["expert"].values()]
    result["expert_overall"] = {"success_rate": float(np.mean(rates)), "min_template_success": float(np.min(rates))}
    if args.distractor_episodes:
        result["expert_with_3_distractors"] = expert_sweep(args.distractor_episodes, n_distractors=3, alignment=False)
    result["wall_s"] = time.perf_counter() - start
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.output} in {result['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
