"""Exponential moving average of a module's trainable parameters, kept as buffers so it is checkpointed.

The decay warms up as ``min(decay, (1 + n) / (10 + n))`` after n updates (as diffusers' EMAModel does):
with a constant 0.995, a 300-step run would still sample from weights that are 22% the random
initialisation, which gave plans of pure noise in the quick start.

Sampling reads the averaged weights through `torch.func.functional_call`, so the training weights are
never swapped in place (no state to restore if sampling raises) and frozen parameters are not copied.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


def _buffer_name(param_name: str) -> str:
    return param_name.replace(".", "__")


class ExponentialMovingAverage(nn.Module):
    def __init__(self, model: nn.Module, decay: float):
        super().__init__()
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"EMA decay must be in [0, 1): got {decay=}.")
        self.decay = decay
        self.register_buffer("num_updates", torch.zeros((), dtype=torch.long))
        self.names = [n for n, p in model.named_parameters() if p.requires_grad]
        for name, param in model.named_parameters():
            if param.requires_grad:
                self.register_buffer(_buffer_name(name), param.detach().clone())

    def current_decay(self) -> float:
        n = int(self.num_updates)
        return min(self.decay, (1 + n) / (10 + n))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        """shadow <- d * shadow + (1 - d) * param for every trainable parameter, d = current_decay()."""
        params = dict(model.named_parameters())
        shadows = [getattr(self, _buffer_name(n)) for n in self.names]
        torch._foreach_lerp_(shadows, [params[n].detach() for n in self.names], 1.0 - self.current_decay())
        self.num_updates += 1

    def shadow(self, param_name: str) -> Tensor:
        return getattr(self, _buffer_name(param_name))

    def averaged(self, prefix: str = "") -> dict[str, Tensor]:
        """{parameter name (relative to `prefix`): averaged tensor} for functional_call on a submodule."""
        out = {}
        for name in self.names:
            if name.startswith(prefix):
                out[name[len(prefix):]] = getattr(self, _buffer_name(name))
        return out
