"""FLOP counting, the machine's matrix-multiply peak and its bf16 support, for the benchmarks.

Helpers of `bench_policy.py` (they measure, never assert):
- `count_flops(fn)`: FLOPs of one call, by `torch.utils.flop_counter.FlopCounterMode` (matmuls, convolutions
  and attention; element-wise ops, norms and the optimizer are not counted, as is usual). The count runs with
  autograd enabled so that `nn.MultiheadAttention` takes its plain path (linear + scaled_dot_product_attention):
  its no-grad inference fast path is one fused op that the counter has no formula for and would count as 0.
  The CPU flash-attention kernels get the formulas torch has for the CUDA ones (torch 2.11 has none for them).
- `matmul_peak_gflops(dtype, n)`: best-of-several GFLOP/s of one large square `torch.matmul`, the reference
  for "fraction of peak".
- `bf16_support()`: what torch and /proc/cpuinfo say about bf16 on this CPU.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode, sdpa_backward_flop_count, sdpa_flop_count


def _cpu_sdpa_flop(query_shape, key_shape, value_shape, *args, out_shape=None, **kwargs) -> int:
    return sdpa_flop_count(query_shape, key_shape, value_shape)


def _cpu_sdpa_backward_flop(grad_out_shape, query_shape, key_shape, value_shape, *args, out_shape=None, **kwargs) -> int:
    return sdpa_backward_flop_count(grad_out_shape, query_shape, key_shape, value_shape)


_aten = torch.ops.aten
CPU_ATTENTION_FORMULAS = {  # FlopCounterMode wraps these to receive shapes
    op: formula
    for name, formula in (
        ("_scaled_dot_product_flash_attention_for_cpu", _cpu_sdpa_flop),
        ("_scaled_dot_product_flash_attention_for_cpu_backward", _cpu_sdpa_backward_flop),
    )
    if (op := getattr(_aten, name, None)) is not None
}

CPU_FLAGS = ("avx2", "fma", "avx512f", "avx512_bf16", "avx512_fp16", "avx_vnni", "amx_tile", "amx_bf16", "amx_int8",
             "amx_fp16")


def count_flops(fn: Callable[[], object]) -> dict:
    """{"flops": total, "by_op": {op: flops}} of one call of fn (run once, under autograd)."""
    with torch.enable_grad(), FlopCounterMode(display=False, custom_mapping=CPU_ATTENTION_FORMULAS) as counter:
        fn()
    by_op = {str(op): int(n) for op, n in counter.get_flop_counts().get("Global", {}).items()}
    return {"flops": int(counter.get_total_flops()), "by_op": by_op}


def matmul_peak_gflops(dtype: torch.dtype, n: int = 2048, repeats: int = 5) -> dict:
    """Best GFLOP/s over `repeats` timed (n x n) @ (n x n) products, after one warm-up product."""
    g = torch.Generator().manual_seed(0)
    a = torch.randn(n, n, generator=g).to(dtype)
    b = torch.randn(n, n, generator=g).to(dtype)
    out = torch.empty(n, n, dtype=dtype)
    torch.matmul(a, b, out=out)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        torch.matmul(a, b, out=out)
        best = min(best, time.perf_counter() - start)
    return {"n": n, "repeats": repeats, "best_s": best, "gflops": 2 * n**3 / best / 1e9}


def _cpuinfo() -> tuple[str | None, set[str]]:
    path = Path("/proc/cpuinfo")
    if not path.exists():
        return None, set()
    model, flags = None, set()
    for line in path.read_text().splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and model is None:
            model = value.strip()
        elif key == "flags" and not flags:
            flags = set(value.split())
    return model, flags


def bf16_support() -> dict:
    """torch's view (`cpu_capability`, oneDNN's bf16 check, autocast availability) and the CPU's flags.

    `supported` is oneDNN's own check (what makes torch use bf16 kernels rather than emulate them);
    `native_bf16_dot` says whether the CPU has bf16 dot-product instructions (AVX512_BF16 or AMX-BF16),
    without which bf16 compute is converted to fp32 and rarely faster.
    """
    model, flags = _cpuinfo()
    try:
        onednn_bf16 = bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        onednn_bf16 = False
    try:
        autocast_available = bool(torch.amp.is_autocast_available("cpu"))
    except AttributeError:
        autocast_available = True
    return {
        "cpu_model": model,
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "mkldnn_available": torch.backends.mkldnn.is_available(),
        "mkldnn_bf16_supported": onednn_bf16,
        "autocast_cpu_available": autocast_available,
        "cpu_flags": {f: f in flags for f in CPU_FLAGS},
        "native_bf16_dot": "avx512_bf16" in flags or "amx_bf16" in flags,
        "supported": onednn_bf16 and autocast_available,
    }
