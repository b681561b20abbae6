"""torch.compile of the latent U-Net's training step against eager, interleaved in one process (session 22).

Usage: taskset -c 0 .venv/bin/python benchmarks/results/compile_check/compile_check.py
Measured once, AMD EPYC, one thread, batch 16: compile + first step 10.9 s, second step 387.5 s (the backward
compiles), then median 0.99 s per step compiled against 0.98 s eager over 6 interleaved steps: no speed-up, so the
world-model recipe stays eager. A timing, not asserted.
"""
import sys, time, statistics, torch
sys.path.insert(0, "benchmarks")
from bench_world_model_throughput import build_step
torch.set_num_threads(1)
p0, s0 = build_step("latent", 16)
p1, s1 = build_step("latent", 16)
wm = p1.planner.world_model
wm.denoiser.unet.compile()
t = time.time(); s1(0); print("compile+first", time.time() - t, flush=True)
t = time.time(); s1(1); print("second", time.time() - t, flush=True)
ts = {0: [], 1: []}
for r in range(6):
    for k, s in ((0, s0), (1, s1)):
        t = time.time(); s(r + 2); ts[k].append(time.time() - t)
print({k: statistics.median(v) for k, v in ts.items()}, ts)
