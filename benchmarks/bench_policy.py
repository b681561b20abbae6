"""Training throughput and plan latency of the RoboDreamer policy at its default config, in one process.

Measures (never asserts):
- training samples/s (forward + backward + AdamW step + EMA update) at batch 8,
- plan latency (ms) of one `predict_action_chunk` for a 2-component instruction, batched composition
  (the N+1 predictions of a DDIM step in one forward pass) vs sequential (one pass per condition),
- plan latency over a sweep of DDIM steps.

Run: `make bench` or `.venv/bin/python benchmarks/bench_policy.py [--repeats 5] [--threads 2]`.
Results go to benchmarks/results/policy.json. Ratios measured in the same process are the numbers to
compare across machines; absolute times vary 10-30% between runs on shared CPUs.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_policy_robodreamer import RoboDreamerConfig, RoboDreamerPolicy

CAMERA = "observation.image"
INSTRUCTION = "move red block near blue block"
COMPONENTS = ["move red block", "near blue block"]


def make_policy(**overrides) -> RoboDreamerPolicy:
    cfg = RoboDreamerConfig(
        device="cpu",
        input_features={
            CAMERA: PolicyFeature(FeatureType.VISUAL, (3, 64, 64)),
            OBS_STATE: PolicyFeature(FeatureType.STATE, (4,)),
        },
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (4,))},
        **overrides,
    )
    return RoboDreamerPolicy(cfg)


def timed(fn, repeats: int, warmup: int = 1) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return out


def bench_training(policy: RoboDreamerPolicy, batch_size: int, repeats: int) -> dict:
    cfg = policy.config
    k, s = cfg.plan_frames, cfg.frame_stride
    g = torch.Generator().manual_seed(0)
    batch = {
        CAMERA: torch.rand(batch_size, k + 1, 3, 64, 64, generator=g),
        OBS_STATE: torch.randn(batch_size, k + 1, 4, generator=g),
        ACTION: torch.randn(batch_size, k * s, 4, generator=g),
        f"{ACTION}_is_pad": torch.zeros(batch_size, k * s, dtype=torch.bool),
        "task": [INSTRUCTION] * batch_size,
        "robodreamer_components": [COMPONENTS] * batch_size,
    }
    optimizer = cfg.get_optimizer_preset().build(policy.get_optim_params())
    policy.train()

    def step():
        loss, _ = policy(batch)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.get_optim_params(), cfg.optimizer_grad_clip_norm)
        optimizer.step()
        policy.update()

    times = timed(step, repeats)
    return {
        "batch_size": batch_size,
        "step_s_median": statistics.median(times),
        "samples_per_s": batch_size / statistics.median(times),
    }


def bench_plan(policy: RoboDreamerPolicy, repeats: int, batched: bool, steps: int) -> float:
    policy.config.batched_guidance = batched
    policy.config.num_inference_steps = steps
    obs = {
        CAMERA: torch.rand(1, 3, 64, 64),
        OBS_STATE: torch.randn(1, 4),
        "task": [INSTRUCTION],
        "robodreamer_components": [COMPONENTS],
    }
    policy.eval()
    times = timed(lambda: policy.predict_action_chunk(obs, generator=torch.Generator().manual_seed(0)), repeats)
    return 1000 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--output", type=Path, default=Path(__file__).parent / "results" / "policy.json")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    policy = make_policy()
    cfg = policy.config
    n_params = sum(p.numel() for p in policy.parameters())
    n_unet = sum(p.numel() for p in policy.planner.world_model.denoiser.unet.parameters())

    training = bench_training(policy, batch_size=8, repeats=args.repeats)
    default_steps = cfg.num_inference_steps
    batched = bench_plan(policy, args.repeats, batched=True, steps=default_steps)
    sequential = bench_plan(policy, args.repeats, batched=False, steps=default_steps)
    sweep = {steps: bench_plan(policy, args.repeats, batched=True, steps=steps) for steps in (5, 10, 20, 50)}

    result = {
        "command": "python benchmarks/bench_policy.py " + f"--repeats {args.repeats} --threads {args.threads}",
        "machine": {"cpu_threads": args.threads, "platform": platform.platform(), "torch": torch.__version__},
        "config": {
            "image_size": cfg.image_size,
            "plan_frames": cfg.plan_frames,
            "unet_channels": list(cfg.unet_channels),
            "num_inference_steps": default_steps,
            "components": len(COMPONENTS),
        },
        "parameters": {"total": n_params, "unet": n_unet},
        "training": training,
        "plan_latency_ms": {
            "batched": batched,
            "sequential": sequential,
            "sequential_over_batched": sequential / batched,
        },
        "plan_latency_ms_by_ddim_steps": sweep,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
