"""Training throughput, plan latency, bf16, FLOP/s and peak memory of the RoboDreamer policy, in one process.

Measures (never asserts), each part selectable with ``--parts`` (default: all but ``paper_train``):
- ``train``: training samples/s (forward + backward + AdamW step + EMA update) at batch 8, default config;
- ``plan``: plan latency (ms) of one `predict_action_chunk` for a 2-component instruction, batched composition
  (the N+1 predictions of a DDIM step in one forward pass) vs sequential (one pass per condition);
- ``ddim``: plan latency over a sweep of DDIM steps;
- ``bf16``: plan latency and training step time under ``torch.autocast("cpu", dtype=torch.bfloat16)`` against
  fp32 (interleaved repeats, same process), the CPU's bf16 support, and the bf16 error: plans and actions from
  the same noise, max |bf16 - fp32|, on weights whose zero-initialised output convs are re-drawn (an untrained
  U-Net otherwise predicts exactly 0 and the error would read 0); with ``paper`` also at the paper config;
- ``flops``: FLOPs of one U-Net forward and one training step (`torch.utils.flop_counter`), divided by their
  measured times, against this machine's matmul peak measured in the same run (fp32 and bf16);
- ``memory``: peak RSS (``ru_maxrss``) of training at the default batch and of planning, each phase in its own
  process forked before any model is built, so that the phases do not mask each other (with ``paper`` also
  planning at the paper config; with ``paper_train`` its training too);
- ``paper``: plan latency at the paper-scale config of `RoboDreamerConfig`'s docstring (64 px, 7 frames,
  U-Net channels 128-256-512-1024, attention at the 2 coarsest levels, 100 DDIM steps, w = 5), batched vs
  sequential, measured at ``--paper-steps`` DDIM steps and extrapolated linearly to 100; parameter counts;
- ``paper_train`` (opt-in): one training step at the paper config, batch ``--paper-batch``.

Run: `make bench` or `.venv/bin/python benchmarks/bench_policy.py [--repeats 5] [--threads 2] [--parts ...]`;
`--quick` is a smoke test (tiny repeats and steps, a narrowed "paper" U-Net: its numbers mean nothing).
Results go to benchmarks/results/policy.json (`--output` to write elsewhere). Ratios measured in the same
process are the numbers to compare across machines; absolute times vary 10-30% between runs on shared CPUs.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing
import os
import platform
import resource
import statistics
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import nn

from lerobot_policy_robodreamer import RoboDreamerConfig, RoboDreamerPolicy
from lerobot_robodreamer.video_unet import VideoUNet

sys.path.insert(0, str(Path(__file__).resolve().parent))
from flops import bf16_support, count_flops, matmul_peak_gflops  # noqa: E402

CAMERA = "observation.image"
INSTRUCTION = "move red block near blue block"
COMPONENTS = ["move red block", "near blue block"]
SLOTS = 1 + len(COMPONENTS)  # [null, l_1, l_2]: the batch of one batched guidance step
PARTS = ("train", "plan", "ddim", "bf16", "flops", "memory", "paper", "paper_train")
DEFAULT_PARTS = tuple(p for p in PARTS if p != "paper_train")

# The paper's scale, from RoboDreamerConfig's docstring.
PAPER_OVERRIDES = dict(
    image_size=64, plan_frames=7, frame_stride=5, unet_channels=(128, 256, 512, 1024),
    attention_levels=(False, False, True, True), num_train_timesteps=200, num_inference_steps=100, guidance_scale=5.0,
)
# --quick only: the paper's layout (64 px, 7 frames, 4 levels) at 1/8 of its width, to exercise the code path.
QUICK_PAPER_OVERRIDES = {**PAPER_OVERRIDES, "unet_channels": (16, 32, 64, 128)}


@dataclass
class Settings:
    repeats: int
    warmup: int
    threads: int
    batch_size: int
    plan_steps: int | None  # None = the config's num_inference_steps
    ddim_sweep: tuple[int, ...]
    matmul_n: int
    matmul_repeats: int
    paper_steps: int
    paper_repeats: int
    paper_batch: int
    quick: bool

    @property
    def paper_overrides(self) -> dict:
        return QUICK_PAPER_OVERRIDES if self.quick else PAPER_OVERRIDES


# ---- building blocks --------------------------------------------------------------------------------------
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


@torch.no_grad()
def redraw_zero_init(policy: RoboDreamerPolicy) -> None:
    """Re-draw the U-Net layers initialised to zero (each ResBlock's second conv, the output conv) with
    PyTorch's default init and copy the weights into the EMA that sampling reads: a freshly built U-Net
    predicts exactly 0, which would make any bf16-vs-fp32 plan error read 0. Costs nothing in time."""
    wm = policy.planner.world_model
    for module in wm.denoiser.unet.modules():
        if isinstance(module, (nn.Conv1d, nn.Conv2d, nn.Conv3d, nn.Linear)) and not module.weight.any():
            module.reset_parameters()
    params = dict(wm.denoiser.named_parameters())
    for name in wm.ema.names:
        wm.ema.shadow(name).copy_(params[name])


def parameter_counts(policy: RoboDreamerPolicy) -> dict:
    return {
        "total": sum(p.numel() for p in policy.parameters()),
        "unet": sum(p.numel() for p in policy.planner.world_model.denoiser.unet.parameters()),
    }


def config_summary(cfg: RoboDreamerConfig) -> dict:
    return {
        "image_size": cfg.image_size,
        "plan_frames": cfg.plan_frames,
        "unet_channels": list(cfg.unet_channels),
        "attention_levels": list(cfg.attention_levels),
        "num_inference_steps": cfg.num_inference_steps,
        "guidance_scale": cfg.guidance_scale,
        "components": len(COMPONENTS),
    }


def autocast(bf16: bool):
    return torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else contextlib.nullcontext()


def timed(fn, repeats: int, warmup: int = 1) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return out


def timed_interleaved(fns: dict[str, Callable[[int], object]], repeats: int, warmup: int = 1) -> dict[str, list[float]]:
    """Times of fn(i) for each fn, the repeats of the variants interleaved (a, b, a, b, ...) so that a drift
    in machine load hits every variant alike; fn(10_000 + k) for the k-th warm-up call."""
    for k in range(warmup):
        for fn in fns.values():
            fn(10_000 + k)
    out = {name: [] for name in fns}
    for i in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn(i)
            out[name].append(time.perf_counter() - start)
    return out


def maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux


# ---- training ---------------------------------------------------------------------------------------------
def training_batch(cfg: RoboDreamerConfig, batch_size: int) -> dict:
    k, s = cfg.plan_frames, cfg.frame_stride
    g = torch.Generator().manual_seed(0)
    return {
        CAMERA: torch.rand(batch_size, k + 1, 3, 64, 64, generator=g),
        OBS_STATE: torch.randn(batch_size, k + 1, 4, generator=g),
        ACTION: torch.randn(batch_size, k * s, 4, generator=g),
        f"{ACTION}_is_pad": torch.zeros(batch_size, k * s, dtype=torch.bool),
        "task": [INSTRUCTION] * batch_size,
        "robodreamer_components": [COMPONENTS] * batch_size,
    }


def make_train_step(policy: RoboDreamerPolicy, batch_size: int) -> Callable[..., None]:
    """step(seed, bf16=False): one optimizer step. The seed fixes the hybrid objective's draw of conditions
    (and the noise), so steps with the same seed do the same work, in fp32 or under bf16 autocast."""
    cfg = policy.config
    batch = training_batch(cfg, batch_size)
    optimizer = cfg.get_optimizer_preset().build(policy.get_optim_params())
    policy.train()

    def step(seed: int, bf16: bool = False) -> None:
        torch.manual_seed(seed)
        with autocast(bf16):
            loss, _ = policy(batch)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.get_optim_params(), cfg.optimizer_grad_clip_norm)
        optimizer.step()
        policy.update()

    step.batch = batch
    return step


def bench_training(policy: RoboDreamerPolicy, batch_size: int, repeats: int, warmup: int = 1) -> dict:
    step = make_train_step(policy, batch_size)
    times = timed_interleaved({"fp32": step}, repeats, warmup)["fp32"]
    return {
        "batch_size": batch_size,
        "step_s_median": statistics.median(times),
        "samples_per_s": batch_size / statistics.median(times),
        "step_s": times,  # step i used seed i (see flops.training_step)
    }


# ---- planning ---------------------------------------------------------------------------------------------
def plan_observation() -> dict:
    g = torch.Generator().manual_seed(1)
    return {
        CAMERA: torch.rand(1, 3, 64, 64, generator=g),
        OBS_STATE: torch.randn(1, 4, generator=g),
        "task": [INSTRUCTION],
        "robodreamer_components": [COMPONENTS],
    }


def plan_once(policy: RoboDreamerPolicy, batched: bool, steps: int, bf16: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """One plan from the fixed observation and noise (generator seed 0): (actions, imagined video)."""
    policy.config.batched_guidance = batched
    policy.config.num_inference_steps = steps
    policy.config.save_predicted_video = True
    policy.eval()
    with autocast(bf16):
        actions = policy.predict_action_chunk(plan_observation(), generator=torch.Generator().manual_seed(0))
    return actions.float(), policy.last_predicted_latents.float()


def bench_plan(policy: RoboDreamerPolicy, repeats: int, batched: bool, steps: int, warmup: int = 1) -> float:
    """Median latency (ms) of one plan."""
    default = policy.config.num_inference_steps
    times = timed(lambda: plan_once(policy, batched, steps), repeats, warmup)
    policy.config.num_inference_steps = default
    return 1000 * statistics.median(times)


def plan_error(reference: tuple[torch.Tensor, torch.Tensor], other: tuple[torch.Tensor, torch.Tensor]) -> dict:
    (a_ref, v_ref), (a, v) = reference, other
    return {
        "video_max_abs": (v - v_ref).abs().max().item(),  # frames in [-1, 1]
        "video_mean_abs": (v - v_ref).abs().mean().item(),
        "actions_max_abs": (a - a_ref).abs().max().item(),  # normalised actions
        "actions_rms_fp32": a_ref.pow(2).mean().sqrt().item(),  # the scale to read actions_max_abs against
    }


# ---- bf16 -------------------------------------------------------------------------------------------------
def bench_bf16_plan(policy: RoboDreamerPolicy, steps: int, repeats: int, warmup: int,
                    fp32_plan: tuple[torch.Tensor, torch.Tensor] | None = None) -> dict:
    """bf16 vs fp32 batched plan latency (interleaved repeats) and the bf16 plan's error from the same noise."""
    default = policy.config.num_inference_steps
    out: dict = {"ddim_steps": steps}
    reference = fp32_plan if fp32_plan is not None else plan_once(policy, True, steps)
    try:
        out["error"] = plan_error(reference, plan_once(policy, True, steps, bf16=True))
        times = timed_interleaved({"fp32": lambda i: plan_once(policy, True, steps),
                                   "bf16": lambda i: plan_once(policy, True, steps, bf16=True)}, repeats, warmup)
        out["fp32_ms"] = 1000 * statistics.median(times["fp32"])
        out["bf16_ms"] = 1000 * statistics.median(times["bf16"])
        out["fp32_over_bf16"] = out["fp32_ms"] / out["bf16_ms"]
    except Exception as exc:  # an op autocast cannot run: record it, go on
        out["autocast_error"] = f"{type(exc).__name__}: {exc}"
    policy.config.num_inference_steps = default
    return out


def bench_bf16_training(policy: RoboDreamerPolicy, batch_size: int, repeats: int, warmup: int) -> dict:
    step = make_train_step(policy, batch_size)
    out: dict = {"batch_size": batch_size}
    try:
        with torch.no_grad():  # the loss of the same draw and weights, fp32 vs bf16
            losses = {}
            for bf16 in (False, True):
                torch.manual_seed(0)
                with autocast(bf16):
                    losses[bf16] = policy(step.batch)[0].float().item()
        out["loss_fp32"], out["loss_bf16"] = losses[False], losses[True]
        out["loss_rel_diff"] = abs(losses[True] - losses[False]) / max(abs(losses[False]), 1e-12)
        times = timed_interleaved({"fp32": lambda i: step(i), "bf16": lambda i: step(i, bf16=True)}, repeats, warmup)
        out["fp32_step_s"] = statistics.median(times["fp32"])
        out["bf16_step_s"] = statistics.median(times["bf16"])
        out["fp32_over_bf16"] = out["fp32_step_s"] / out["bf16_step_s"]
    except Exception as exc:
        out["autocast_error"] = f"{type(exc).__name__}: {exc}"
    return out


# ---- FLOPs ------------------------------------------------------------------------------------------------
def unet_inputs(cfg: RoboDreamerConfig, batch: int, device: str = "cpu") -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(2) if device == "cpu" else None
    s, tokens = cfg.image_size, cfg.text_max_tokens
    return (
        torch.randn(batch, 3, cfg.plan_frames, s, s, generator=g, device=device),
        torch.full((batch,), cfg.num_train_timesteps // 2, device=device),
        torch.randn(batch, 3, s, s, generator=g, device=device),
        torch.randn(batch, tokens, cfg.cond_dim, generator=g, device=device),
        torch.ones(batch, tokens, dtype=torch.bool, device=device),
    )


def unet_forward_flops(policy: RoboDreamerPolicy, batch: int, on_meta: bool = False) -> dict:
    """FLOPs of one U-Net forward at `batch`; on_meta counts on a shape-only copy (no compute: the
    paper-scale U-Net is ~1.7 TFLOP per guidance step)."""
    cfg = policy.config
    if on_meta:
        with torch.device("meta"):
            unet = VideoUNet(policy.planner.world_model.denoiser.unet.cfg)
        args = unet_inputs(cfg, batch, "meta")
    else:
        unet, args = policy.planner.world_model.denoiser.unet, unet_inputs(cfg, batch)
    counted = count_flops(lambda: unet(*args))
    counted["batch"] = batch
    counted["counted_on"] = "meta" if on_meta else "cpu"
    return counted


def gflops_and_fraction(flops: float, seconds: float, peak: dict | None) -> dict:
    gflops = flops / seconds / 1e9
    return {"gflops": gflops, "fraction_of_peak": gflops / peak["gflops"] if peak else None}


def bench_flops(policy: RoboDreamerPolicy, settings: Settings, support: dict, result: dict) -> dict:
    out: dict = {"matmul_peak": {"fp32": matmul_peak_gflops(torch.float32, settings.matmul_n, settings.matmul_repeats)}}
    if support["supported"]:
        out["matmul_peak"]["bf16"] = matmul_peak_gflops(torch.bfloat16, settings.matmul_n, settings.matmul_repeats)
    peak32, peak16 = out["matmul_peak"]["fp32"], out["matmul_peak"].get("bf16")

    # One U-Net forward at the batch of a batched guidance step, timed under no_grad as in sampling.
    unet = policy.planner.world_model.denoiser.unet.eval()
    fwd = unet_forward_flops(policy, SLOTS)
    args = unet_inputs(policy.config, SLOTS)
    repeats = max(settings.repeats, 3)
    with torch.no_grad():
        t32 = statistics.median(timed(lambda: unet(*args), repeats, settings.warmup))
        fwd.update(fp32_ms=1000 * t32, fp32=gflops_and_fraction(fwd["flops"], t32, peak32))
        if support["supported"]:
            try:
                with autocast(True):
                    t16 = statistics.median(timed(lambda: unet(*args), repeats, settings.warmup))
                fwd.update(bf16_ms=1000 * t16, bf16=gflops_and_fraction(fwd["flops"], t16, peak16))
            except Exception as exc:
                fwd["bf16_autocast_error"] = f"{type(exc).__name__}: {exc}"
    out["unet_forward"] = fwd

    # Whole plans: U-Net FLOPs only (steps x forward at SLOTS; text encoding and inverse dynamics are < 1%).
    if "plan_latency_ms" in result:
        steps = result["config"]["num_inference_steps"]
        plan_flops = steps * fwd["flops"]
        out["plan"] = {"ddim_steps": steps, "unet_flops": plan_flops}
        for mode in ("batched", "sequential"):
            out["plan"][mode] = gflops_and_fraction(plan_flops, result["plan_latency_ms"][mode] / 1000, peak32)

    # Training steps: the FLOPs of step i (seed i) over its time, the times from `train` when it ran.
    step = make_train_step(policy, settings.batch_size)
    if "step_s" in result.get("training", {}):
        times = result["training"]["step_s"]
    else:
        times = timed_interleaved({"fp32": step}, settings.repeats, settings.warmup)["fp32"]
    counts = [count_flops(lambda i=i: step(i)) for i in range(len(times))]
    total = sum(c["flops"] for c in counts)
    out["training_step"] = {
        "batch_size": settings.batch_size,
        "flops_mean": total / len(counts),
        "by_op_seed0": counts[0]["by_op"],
        "note": "forward + backward of the whole policy (U-Net, text encoder, inverse dynamics); the optimizer "
                "and element-wise ops are not counted",
        **gflops_and_fraction(total, sum(times), peak32),
    }
    return out


# ---- paper config -----------------------------------------------------------------------------------------
def bench_paper(settings: Settings, support: dict, parts: set[str], result: dict) -> dict:
    torch.manual_seed(0)
    policy = make_policy(**settings.paper_overrides)
    redraw_zero_init(policy)
    cfg = policy.config
    full_steps = cfg.num_inference_steps
    steps = settings.paper_steps
    out: dict = {"config": config_summary(cfg), "parameters": parameter_counts(policy)}
    if settings.quick:
        out["quick_note"] = "--quick: the paper layout at 1/8 of its width; parameters_full_width is the real count"
        with torch.device("meta"):
            out["parameters_full_width"] = parameter_counts(make_policy(**PAPER_OVERRIDES))

    if "paper" in parts:
        # Warm-up: one 1-step plan per mode (a paper-scale DDIM step takes seconds; its first-call cost is small).
        times: dict[str, list[float]] = {}
        plans = {}
        for batched in (True, False):
            mode = "batched" if batched else "sequential"
            for _ in range(settings.warmup):
                plan_once(policy, batched, 1)
            times[mode] = []
            for _ in range(settings.paper_repeats):
                start = time.perf_counter()
                plans[mode] = plan_once(policy, batched, steps)
                times[mode].append(time.perf_counter() - start)
        measured = {mode: 1000 * statistics.median(t) for mode, t in times.items()}
        out["plan_latency_ms"] = {
            "ddim_steps_measured": steps,
            "repeats": settings.paper_repeats,
            "batched": measured["batched"],
            "sequential": measured["sequential"],
            "sequential_over_batched": measured["sequential"] / measured["batched"],
            "batched_per_step": measured["batched"] / steps,
            "sequential_per_step": measured["sequential"] / steps,
            "extrapolated": {
                "ddim_steps": full_steps,
                "batched": measured["batched"] / steps * full_steps,
                "sequential": measured["sequential"] / steps * full_steps,
                "method": "linear through the origin (measured / steps * full steps): latency is linear in DDIM "
                          "steps with a negligible intercept (see plan_latency_ms_by_ddim_steps)",
            },
            "batched_vs_sequential_plan_max_abs": (plans["batched"][1] - plans["sequential"][1]).abs().max().item(),
        }

        if "flops" in parts:
            fwd = unet_forward_flops(policy, SLOTS, on_meta=True)
            peak = result.get("flops", {}).get("matmul_peak", {}).get("fp32")
            out["flops"] = {
                "unet_forward": fwd,
                "plan_step": {mode: gflops_and_fraction(fwd["flops"], measured[mode] / steps / 1000, peak)
                              for mode in ("batched", "sequential")},
            }

        if "bf16" in parts and support["supported"]:
            bf16 = {"ddim_steps": steps, "repeats": settings.paper_repeats}
            try:
                for _ in range(settings.warmup):
                    plan_once(policy, True, 1, bf16=True)
                t16 = []
                for _ in range(settings.paper_repeats):
                    start = time.perf_counter()
                    plan16 = plan_once(policy, True, steps, bf16=True)
                    t16.append(time.perf_counter() - start)
                bf16["error"] = plan_error(plans["batched"], plan16)
                bf16["fp32_ms"] = measured["batched"]
                bf16["bf16_ms"] = 1000 * statistics.median(t16)
                bf16["fp32_over_bf16"] = bf16["fp32_ms"] / bf16["bf16_ms"]
                bf16["note"] = "fp32 and bf16 plans measured one after the other (not interleaved) at paper scale"
                peak16 = result.get("flops", {}).get("matmul_peak", {}).get("bf16")
                if "flops" in out:
                    bf16["plan_step"] = gflops_and_fraction(out["flops"]["unet_forward"]["flops"],
                                                            bf16["bf16_ms"] / steps / 1000, peak16)
            except Exception as exc:
                bf16["autocast_error"] = f"{type(exc).__name__}: {exc}"
            result.setdefault("bf16", {})["paper"] = bf16

    if "paper_train" in parts:
        out["training"] = bench_training(policy, settings.paper_batch, settings.paper_repeats, settings.warmup)
    return out


# ---- peak memory: one forked process per phase ------------------------------------------------------------
def _memory_phase(phase: str, settings: Settings) -> dict:
    at_start = maxrss_mb()
    overrides = settings.paper_overrides if phase.endswith("_paper") else {}
    policy = make_policy(**overrides)
    built = maxrss_mb()
    if phase.startswith("train"):
        batch = settings.paper_batch if phase.endswith("_paper") else settings.batch_size
        step = make_train_step(policy, batch)
        for seed in range(2):
            step(seed)
        detail = {"batch_size": batch, "steps": 2}
    else:
        steps = 1 if phase.endswith("_paper") else settings.plan_steps or policy.config.num_inference_steps
        plans = 1 if phase.endswith("_paper") else 2
        for _ in range(plans):
            plan_once(policy, True, steps)
        detail = {"ddim_steps": steps, "plans": plans, "composition": "batched"}
    peak = maxrss_mb()
    return {**detail, "rss_at_fork_mb": at_start, "peak_after_build_mb": built, "peak_rss_mb": peak,
            "phase_increase_mb": peak - built}


def _memory_child(phase: str, settings: Settings, conn) -> None:
    try:
        conn.send(_memory_phase(phase, settings))
    except Exception as exc:
        conn.send({"error": f"{type(exc).__name__}: {exc}"})
    conn.close()


def bench_memory(phases: list[str], settings: Settings) -> dict:
    """Peak RSS of each phase in a process forked from this one before it built anything: each child starts
    at this process's resident size (the imports, rss_at_fork_mb) and reports its own ru_maxrss."""
    try:
        ctx = multiprocessing.get_context("fork")
    except ValueError as exc:
        return {"error": f"no fork on this platform: {exc}"}
    out = {}
    for phase in phases:
        parent, child = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_memory_child, args=(phase, settings, child))
        proc.start()
        child.close()
        try:
            out[phase] = parent.recv()
        except EOFError:
            out[phase] = {"error": "the child died"}
        proc.join()
        if proc.exitcode:
            out[phase]["exitcode"] = proc.exitcode
    out["note"] = ("ru_maxrss of a forked process (imports included); plan_paper runs 1 DDIM step, the peak of "
                   "planning does not grow with the number of steps")
    return out


# ---- main -------------------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None = None) -> tuple[argparse.Namespace, Settings, set[str]]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=None, help="timed repeats per measure (default 5; --quick 1)")
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--output", type=Path, default=Path(__file__).parent / "results" / "policy.json")
    parser.add_argument("--parts", default=",".join(DEFAULT_PARTS),
                        help=f"comma-separated subset of {','.join(PARTS)} (default: all but paper_train)")
    parser.add_argument("--quick", action="store_true",
                        help="smoke test: 1 repeat, no warm-up, batch 2, 2 DDIM steps, a narrowed paper U-Net")
    parser.add_argument("--paper-steps", type=int, default=None, help="DDIM steps measured at the paper config (default 2)")
    parser.add_argument("--paper-repeats", type=int, default=None, help="repeats at the paper config (default 2)")
    parser.add_argument("--paper-batch", type=int, default=1, help="training batch of paper_train")
    parser.add_argument("--matmul-n", type=int, default=None, help="size of the square matmul of the peak (default 2048)")
    args = parser.parse_args(argv)
    parts = {p.strip() for p in args.parts.split(",") if p.strip()}
    unknown = parts - set(PARTS)
    if unknown:
        parser.error(f"unknown parts {sorted(unknown)}; choose from {PARTS}")
    q = args.quick
    settings = Settings(
        repeats=args.repeats or (1 if q else 5),
        warmup=0 if q else 1,
        threads=args.threads,
        batch_size=2 if q else 8,
        plan_steps=2 if q else None,
        ddim_sweep=(1, 2) if q else (5, 10, 20, 50),
        matmul_n=args.matmul_n or (256 if q else 2048),
        matmul_repeats=2 if q else 5,
        paper_steps=args.paper_steps or (1 if q else 2),
        paper_repeats=args.paper_repeats or (1 if q else 2),
        paper_batch=args.paper_batch,
        quick=q,
    )
    return args, settings, parts


def run_part(result: dict, name: str, fn: Callable[[], object]) -> None:
    """Run one part; a failure is recorded in result["errors"] and the other parts still run."""
    try:
        fn()
    except Exception as exc:
        traceback.print_exc()
        result.setdefault("errors", {})[name] = f"{type(exc).__name__}: {exc}"


def main(argv: list[str] | None = None) -> dict:
    args, settings, parts = parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    started = time.perf_counter()
    support = bf16_support()
    env = {k: os.environ[k] for k in ("OMP_NUM_THREADS", "OMP_WAIT_POLICY", "MALLOC_MMAP_MAX_", "MALLOC_TRIM_THRESHOLD_")
           if k in os.environ}
    result: dict = {
        "command": " ".join(["python benchmarks/bench_policy.py", *(sys.argv[1:] if argv is None else argv)]),
        "settings": {**asdict(settings), "parts": sorted(parts, key=PARTS.index)},
        "machine": {"cpu_threads": args.threads, "platform": platform.platform(), "torch": torch.__version__,
                    "cpu_model": support["cpu_model"], "cpu_capability": support["cpu_capability"], "env": env},
        "errors": {},
    }

    # Memory first: the children fork from a process that has built nothing and run no parallel region yet.
    if "memory" in parts:
        phases = ["train_default", "plan_default"]
        phases += ["plan_paper"] if "paper" in parts else []
        phases += ["train_paper"] if "paper_train" in parts else []
        run_part(result, "memory", lambda: result.__setitem__("peak_memory_mb", bench_memory(phases, settings)))

    policy = make_policy()
    cfg = policy.config
    plan_steps = settings.plan_steps or cfg.num_inference_steps
    result["config"] = {
        "image_size": cfg.image_size,
        "plan_frames": cfg.plan_frames,
        "unet_channels": list(cfg.unet_channels),
        "num_inference_steps": plan_steps,
        "components": len(COMPONENTS),
    }
    result["parameters"] = parameter_counts(policy)

    if "train" in parts:
        run_part(result, "train", lambda: result.__setitem__(
            "training", bench_training(policy, settings.batch_size, settings.repeats, settings.warmup)))

    if "plan" in parts:
        def plan_part():
            batched = bench_plan(policy, settings.repeats, True, plan_steps, settings.warmup)
            sequential = bench_plan(policy, settings.repeats, False, plan_steps, settings.warmup)
            result["plan_latency_ms"] = {"batched": batched, "sequential": sequential,
                                         "sequential_over_batched": sequential / batched}
        run_part(result, "plan", plan_part)

    if "ddim" in parts:
        run_part(result, "ddim", lambda: result.__setitem__("plan_latency_ms_by_ddim_steps", {
            steps: bench_plan(policy, settings.repeats, True, steps, settings.warmup) for steps in settings.ddim_sweep}))

    if "bf16" in parts:
        def bf16_part():
            out = result.setdefault("bf16", {})
            out["support"] = support
            if not support["supported"]:
                out["skipped"] = "torch reports no bf16 support on this CPU (mkldnn_bf16_supported / autocast)"
                return
            torch.manual_seed(0)
            noisy = make_policy()  # a fresh default policy with the zero-initialised layers re-drawn
            redraw_zero_init(noisy)
            out["default"] = {
                "plan": bench_bf16_plan(noisy, plan_steps, settings.repeats, settings.warmup),
                "training": bench_bf16_training(noisy, settings.batch_size, settings.repeats, settings.warmup),
                "weights": "random init, zero-initialised output convs re-drawn (an untrained U-Net predicts 0)",
            }
        run_part(result, "bf16", bf16_part)

    if "flops" in parts:
        run_part(result, "flops", lambda: result.__setitem__("flops", bench_flops(policy, settings, support, result)))

    if "paper" in parts or "paper_train" in parts:
        run_part(result, "paper", lambda: result.__setitem__("paper", bench_paper(settings, support, parts, result)))

    result["process_peak_rss_mb"] = maxrss_mb()
    result["wall_s"] = time.perf_counter() - started
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
