"""Smoke test of benchmarks/bench_policy.py: `--quick` runs every part and writes the expected keys.

Benchmarks measure, tests never assert timings: only the JSON's structure is checked here.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_policy.py"


def test_bench_policy_quick_writes_every_key(tmp_path):
    out = tmp_path / "policy.json"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    run = subprocess.run([sys.executable, str(BENCH), "--quick", "--threads", "1", "--parts",
                          "train,plan,ddim,bf16,flops,memory,paper,paper_train", "--output", str(out)],
                         env=env, capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stderr[-3000:]
    result = json.loads(out.read_text())

    assert result["errors"] == {}
    for key in ("command", "settings", "machine", "config", "parameters", "training", "plan_latency_ms",
                "plan_latency_ms_by_ddim_steps", "bf16", "flops", "peak_memory_mb", "paper"):
        assert key in result, key
    assert {"batch_size", "step_s_median", "samples_per_s"} <= result["training"].keys()
    assert {"batched", "sequential", "sequential_over_batched"} <= result["plan_latency_ms"].keys()
    assert {"supported", "cpu_capability", "cpu_flags"} <= result["bf16"]["support"].keys()
    if result["bf16"]["support"]["supported"]:
        plan = result["bf16"]["default"]["plan"]
        assert "autocast_error" in plan or {"fp32_over_bf16", "error"} <= plan.keys()
        assert "paper" in result["bf16"]
    assert "fp32" in result["flops"]["matmul_peak"]
    flops = result["flops"]
    assert flops["unet_forward"]["flops"] > 0 and flops["training_step"]["flops_mean"] > 0
    assert {"gflops", "fraction_of_peak"} <= flops["unet_forward"]["fp32"].keys()
    assert {"batched", "sequential"} <= flops["plan"].keys()
    for phase in ("train_default", "plan_default", "plan_paper", "train_paper"):
        assert result["peak_memory_mb"][phase]["peak_rss_mb"] > 0, phase
    paper = result["paper"]
    assert {"config", "parameters", "parameters_full_width", "plan_latency_ms", "flops", "training"} <= paper.keys()
    assert {"batched", "sequential", "extrapolated"} <= paper["plan_latency_ms"].keys()


def test_world_model_throughput_records_each_variant_against_the_old_recipe(tmp_path):
    """bench_world_model_throughput.py: every variant's step times and clips/s relative to pixel_recipe, with the
    config it ran; the old recipe keeps PyTorch's default AdamW path, the unfused row says so, the others fuse."""
    out = tmp_path / "throughput.json"
    script = BENCH.with_name("bench_world_model_throughput.py")
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    run = subprocess.run([sys.executable, str(script), "--batch-size", "2", "--repeats", "1", "--variants",
                          "pixel_recipe,latent_stage4_one_component,latent_stage4_one_component_unfused",
                          "--output", str(out)], env=env, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    result = json.loads(out.read_text())
    variants = result["variants"]
    assert set(variants) == {"pixel_recipe", "latent_stage4_one_component", "latent_stage4_one_component_unfused"}
    assert variants["pixel_recipe"]["clips_per_s_vs_pixel_recipe"] == 1.0
    for v in variants.values():
        assert len(v["step_s"]) == 1 and v["clips_per_s"] > 0 and v["frames_per_clip"] in (5, 9)
    assert variants["pixel_recipe"]["config"]["optimizer_fused"] is False
    assert variants["latent_stage4_one_component"]["config"]["optimizer_fused"] is True
    assert variants["latent_stage4_one_component_unfused"]["config"]["optimizer_fused"] is False
    assert variants["latent_stage4_one_component"]["config"]["max_training_components"] == 1
