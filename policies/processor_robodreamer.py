"""Processor pipelines of the RoboDreamer policy.

Pre-processor:  rename -> add batch dim -> parse task into components -> device -> normalise
Post-processor: unnormalise -> cpu

The standard steps are kept under their standard names, because `lerobot-eval` and fine-tuning override
them by name. The one RoboDreamer step, `robodreamer_parse_task`, writes the parsed components of each
`task` string into `complementary_data["robodreamer_components"]`, which reaches the policy in training
and in evaluation alike (so the model sees the same parse in both).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import torch
from lerobot.configs import PipelineFeatureType, PolicyFeature
from lerobot.processor import PolicyAction, PolicyProcessorPipeline
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines
from lerobot.processor.pipeline import ComplementaryDataProcessorStep, ProcessorStepRegistry

from lerobot_robodreamer.language import parse_instruction

from .configuration_robodreamer import RoboDreamerConfig

COMPONENTS_KEY = "robodreamer_components"


@lru_cache(maxsize=65_536)
def _parse_cached(task: str) -> tuple[str, ...]:
    return tuple(parse_instruction(task))


@ProcessorStepRegistry.register(name="robodreamer_parse_task")
class ParseTaskProcessorStep(ComplementaryDataProcessorStep):
    """`task` (str or list[str]) -> `robodreamer_components` (list[list[str]]), one list per sample."""

    def complementary_data(self, complementary_data: dict[str, Any]) -> dict[str, Any]:
        task = complementary_data.get("task")
        if task is None:
            raise ValueError(
                "RoboDreamer needs the instruction: the batch has no 'task' (expected a str or list[str] per sample)."
            )
        tasks = [task] if isinstance(task, str) else list(task)
        components = []
        for i, text in enumerate(tasks):
            try:
                components.append(list(_parse_cached(text)))
            except (ValueError, TypeError) as err:
                raise ValueError(f"task[{i}]={text!r} cannot be parsed into components: {err}") from err
        return {**complementary_data, COMPONENTS_KEY: components}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features


def make_robodreamer_pre_post_processors(
    config: RoboDreamerConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    s = make_default_policy_processor_steps(config, dataset_stats)
    return make_policy_processor_pipelines(
        input_steps=[s.rename_observations, s.add_batch_dim, ParseTaskProcessorStep(), s.to_device, s.normalize],
        output_steps=[s.unnormalize, s.to_cpu],
    )
