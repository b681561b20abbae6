"""The optimizer preset of both plugin policies: LeRobot's AdamW with PyTorch's fused kernel (not in the paper).

LeRobot's `AdamWConfig` builds `torch.optim.AdamW` with its default implementation, which on the CPU is a loop
over the parameter tensors: about 17 ms a step for the ~260 tensors of the CPU recipe's policy at one thread, against
about 3 ms for the fused kernel, which does the same update in one pass (a scratch timing of the optimizer alone;
`benchmarks/bench_world_model_throughput.py`'s `_unfused` row times the whole step without it). Same maths, so only
float rounding differs.

Registered as ``--optimizer.type=robodreamer_adamw``; a training run's `train_config.json` names it, and LeRobot's
CLIs import this plugin before they parse one, so resuming finds it.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.optim import AdamWConfig, OptimizerConfig


@OptimizerConfig.register_subclass("robodreamer_adamw")
@dataclass
class FusedAdamWConfig(AdamWConfig):
    """`AdamWConfig` plus `fused` (true: `torch.optim.AdamW(fused=True)`; false: PyTorch's default path).

    `AdamWConfig.build` passes every field but `grad_clip_norm` to `torch.optim.AdamW`, so `fused` reaches it.
    """

    fused: bool = True
