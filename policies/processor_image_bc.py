"""Processor pipelines of the Image-BC baseline: LeRobot's default steps, nothing of its own.

Pre-processor:  rename -> add batch dim -> device -> normalise (state and action MEAN_STD, images IDENTITY)
Post-processor: unnormalise -> cpu

The standard steps keep their standard names, which `lerobot-eval` and fine-tuning override by name.
`task` passes through as complementary data and reaches the policy unchanged (the whole sentence is
encoded by the policy; there is no parse step, unlike RoboDreamer).
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline
from lerobot.processor.factory import make_default_pre_post_processors

from .configuration_image_bc import ImageBCConfig


def make_robodreamer_image_bc_pre_post_processors(
    config: ImageBCConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """`make_<type>_pre_post_processors`: the name LeRobot's factory derives for `robodreamer_image_bc`."""
    return make_default_pre_post_processors(config, dataset_stats)
