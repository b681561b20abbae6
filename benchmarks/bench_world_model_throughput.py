"""World-model training throughput: clips per second of the CPU recipe's pixel U-Net against the latent one.

A clip is one training window: the current frame and its plan frames. Every variant trains the world model
alone (``train_parts=[world_model]``: forward, backward, AdamW, EMA) at batch ``--batch-size``, in one process,
the variants' steps interleaved so that load drifts hit all alike. Measured, never asserted:

- ``pixel_recipe``: what the CPU recipe trained until now (benchmarks/recipes/cpu.json, row "robodreamer"):
  32 px, 4 plan frames every 8 steps, goal-image and goal-sketch components;
- ``pixel_language``: the same network, language components only;
- ``pixel_new_layout``: language only, at the layout the decoder needs (8 plan frames every 4 steps);
- ``latent`` (not in the paper): the new layout diffused as 4 x 8 x 8 latents of a frozen `AutoencoderKL`,
  with its encoder's memo warm (the steady state of a run: each dataset frame is encoded once, then read back);
- ``latent_cold``: the same with the memo cleared before every step (every frame encoded: a run's first epoch);
- ``latent_stage4``: the latent model with the shipped composed checkpoint's fourth-stage flags (grounding maps of
  the components' roles, shared, teacher-forced; the motion-weighted loss): what the shipped recipe trains today;
- ``latent_stage4_one_component`` (not in the paper): the same with ``max_training_components=1``, one U-Net pass
  per clip instead of the hybrid objective's ~1.35 on two-component instructions;
- ``latent_stage4_one_component_unfused``: the same with PyTorch's default AdamW path instead of the preset's fused
  kernel (``optimizer_fused=false``; ``pixel_recipe`` trained that way), which the other variants use;
- ``latent_stage4_one_component_b32``: the one-component stage at batch 32 whatever ``--batch-size`` says (its
  per-step costs shared by twice the clips);
- ``latent_stage4_8_latent_channels``: the shipped fourth stage's config on 8 x 8 x 8 latents (an autoencoder with 8
  latent channels instead of 4, the same U-Net grid), the latent that keeps stacking (docs/results.md, session 30).

Timings do not depend on the weights, so the autoencoder is untrained here. The result JSON records the CPU,
the threads, the per-step times and each variant's clips/s relative to ``pixel_recipe``.

Run: ``.venv/bin/python benchmarks/bench_world_model_throughput.py [--threads 1] [--repeats 5]
[--output benchmarks/results/world_model_throughput.json]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
from pathlib import Path

import torch
from lerobot.utils.constants import OBS_STATE

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_policy import CAMERA, make_policy, make_train_step, timed_interleaved  # noqa: E402

# The old recipe trained with PyTorch's default AdamW path; every newer variant uses the preset's fused kernel.
PIXEL_RECIPE = dict(image_size=32, plan_frames=4, frame_stride=8, replan_every=4, idm_backbone="small_cnn",
                    train_parts=("world_model",), optimizer_fused=False)
NEW_LAYOUT = dict(PIXEL_RECIPE, plan_frames=8, frame_stride=4, optimizer_fused=True)
LATENT = dict(NEW_LAYOUT, latent_world_model=True, unet_channels=(32, 64), attention_levels=(False, True))  # world_model_cpu.sh
# benchmarks/recipes/stage4_flags.sh's STAGE4_FLAGS, with the composed model's --policy.grounding_shared=true
STAGE4 = dict(LATENT, grounding_channels=4, grounding_target="roles", grounding_teacher_forcing=0.5,
              motion_loss_weight=10.0, grounding_shared=True)
VARIANTS = {
    "pixel_recipe": dict(PIXEL_RECIPE, goal_modalities=("goal_image", "goal_sketch"), goal_token_norm=False),
    "pixel_language": PIXEL_RECIPE,
    "pixel_new_layout": NEW_LAYOUT,
    "latent": LATENT,
    "latent_cold": LATENT,
    "latent_stage4": STAGE4,
    "latent_stage4_one_component": dict(STAGE4, max_training_components=1),
    "latent_stage4_one_component_unfused": dict(STAGE4, max_training_components=1, optimizer_fused=False),
    "latent_stage4_one_component_b32": dict(STAGE4, max_training_components=1),
    "latent_stage4_8_latent_channels": dict(STAGE4, autoencoder_latent_channels=8),
}
# variants whose step takes another batch than --batch-size (clips/s is per clip, so they compare all the same)
VARIANT_BATCH = {"latent_stage4_one_component_b32": 32}


def build_step(name: str, batch_size: int, latent_unet: tuple[int, ...] | None = None):
    overrides = dict(VARIANTS[name])
    if latent_unet and overrides.get("latent_world_model"):
        overrides.update(unet_channels=latent_unet, attention_levels=(False,) * (len(latent_unet) - 1) + (True,))
    policy = make_policy(**overrides)
    wm = policy.planner.world_model
    if wm.is_latent:
        wm.autoencoder.is_trained.fill_(True)  # timing only: the weights do not matter
    step = make_train_step(policy, batch_size)
    if policy.config.goal_from_last_frame:  # the episode's last frame rides along as one more frame
        batch = step.batch
        for key in (CAMERA, OBS_STATE):
            batch[key] = torch.cat([batch[key], batch[key][:, -1:]], dim=1)
    if name == "latent_cold":
        def cold(seed: int) -> None:
            wm.autoencoder._cache.clear()
            step(seed)
        return policy, cold
    return policy, step


def cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        return next(line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name"))
    except (OSError, subprocess.CalledProcessError, StopIteration):
        return platform.processor()


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--variants", default=",".join(VARIANTS), help=f"comma-separated, of {list(VARIANTS)}")
    p.add_argument("--latent-unet-channels", type=lambda v: tuple(int(c) for c in v.split(",")), default=None,
                   help=f"the latent variants' U-Net widths (default {LATENT['unet_channels']}), attention at the coarsest level")
    p.add_argument("--output", default="benchmarks/results/world_model_throughput.json")
    args = p.parse_args(argv)
    names = [v for v in args.variants.split(",") if v]
    unknown = [v for v in names if v not in VARIANTS]
    if unknown:
        p.error(f"unknown variants {unknown}; choose from {list(VARIANTS)}")
    torch.set_num_threads(args.threads)
    batch = {name: VARIANT_BATCH.get(name, args.batch_size) for name in names}
    built = {name: build_step(name, batch[name], args.latent_unet_channels) for name in names}
    times = timed_interleaved({name: step for name, (_, step) in built.items()}, args.repeats, warmup=1)
    result = {"cpu": cpu_model(), "threads": args.threads, "batch_size": args.batch_size, "repeats": args.repeats,
              "variants": {}}
    for name, (policy, _) in built.items():
        cfg = policy.config
        median = statistics.median(times[name])
        result["variants"][name] = {
            "config": {k: list(getattr(cfg, k)) if isinstance(v, tuple) else getattr(cfg, k) for k, v in VARIANTS[name].items()},
            "unet_parameters": sum(p.numel() for p in policy.planner.world_model.denoiser.unet.parameters()),
            "frames_per_clip": cfg.plan_frames + 1, "batch_size": batch[name],
            "step_s_median": median, "clips_per_s": batch[name] / median, "step_s": times[name],
        }
    if "pixel_recipe" in result["variants"]:
        base = result["variants"]["pixel_recipe"]["clips_per_s"]
        for v in result["variants"].values():
            v["clips_per_s_vs_pixel_recipe"] = v["clips_per_s"] / base
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    for name, v in result["variants"].items():
        print(f"{name:18s} {v['step_s_median']:.3f} s/step  {v['clips_per_s']:.1f} clips/s  "
              f"x{v.get('clips_per_s_vs_pixel_recipe', float('nan')):.2f}  unet {v['unet_parameters'] / 1e6:.2f} M")
    return result


if __name__ == "__main__":
    main()
