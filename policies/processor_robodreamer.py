"""Processor pipelines of the RoboDreamer policy.

Pre-processor:  rename -> add batch dim -> parse task into components [-> goal image -> goal sketch]
                -> device -> normalise
Post-processor: unnormalise -> cpu

The standard steps are kept under their standard names, because `lerobot-eval` and fine-tuning override
them by name. The RoboDreamer steps write into `complementary_data`, which reaches the policy in training
and in evaluation alike (so the model sees the same inputs in both):
- `robodreamer_parse_task`: the parsed components of each `task` -> ``robodreamer_components``;
- `robodreamer_goal_image` (only with `goal_modalities`): the goal image ``(B, 3, H, W)`` in [0, 1] ->
  ``robodreamer_goal_image``: in training the episode's last frame (the extra camera frame of
  `goal_frame_offset`) or the dataset's goal feature; at inference an explicit goal image when the caller
  or the environment provides one; absent otherwise (the policy then plans from language alone);
- `robodreamer_goal_sketch` (only with "goal_sketch"): ``cv2.Canny`` of that goal image, the ControlNet
  "canny" annotator -> ``robodreamer_goal_sketch`` ``(B, 1, H, W)`` in {0, 1}.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import torch
from lerobot.configs import PipelineFeatureType, PolicyFeature
from lerobot.processor import EnvTransition, PolicyAction, PolicyProcessorPipeline, TransitionKey
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines
from lerobot.processor.pipeline import ComplementaryDataProcessorStep, ProcessorStep, ProcessorStepRegistry
from torch import Tensor

from lerobot_robodreamer.image_conditioning import as_image_batch, goal_sketch
from lerobot_robodreamer.language import parse_instruction

from .configuration_robodreamer import GOAL_IMAGE_FALLBACK_KEYS, RoboDreamerConfig

COMPONENTS_KEY = "robodreamer_components"
GOAL_IMAGE_KEY = "robodreamer_goal_image"
GOAL_SKETCH_KEY = "robodreamer_goal_sketch"


def find_goal_image(data: dict[str, Any], camera_key: str, goal_image_key: str, plan_frames: int,
                    from_last_frame: bool) -> Tensor | None:
    """The goal image of a batch (or observation dict), ``(B, 3, H, W)`` in [0, 1], or None.

    Shared by the `robodreamer_goal_image` step and the policy (called without the pre-processor).
    An explicit goal image wins; else, in training with ``from_last_frame``, the camera tensor is
    ``(B, plan_frames + 2, C, H, W)`` and its last frame is the episode's final frame.
    """
    for key in (goal_image_key, *GOAL_IMAGE_FALLBACK_KEYS):
        value = data.get(key)
        if value is not None:
            if isinstance(value, Tensor) and value.dim() == 5:  # a dataset feature under delta indices
                value = value[:, 0]
            return as_image_batch(value, key)
    camera = data.get(camera_key)
    if from_last_frame and isinstance(camera, Tensor) and camera.dim() == 5 and camera.shape[1] == plan_frames + 2:
        return camera[:, -1]
    return None


@ProcessorStepRegistry.register(name="robodreamer_goal_image")
@dataclass
class GoalImageProcessorStep(ProcessorStep):
    """Observation (+ complementary data) -> ``complementary_data["robodreamer_goal_image"]`` when there is one."""

    camera_key: str = "observation.image"
    goal_image_key: str = "observation.goal_image"
    plan_frames: int = 4
    from_last_frame: bool = True

    def __call__(self, transition: EnvTransition) -> EnvTransition:
        observation = transition.get(TransitionKey.OBSERVATION) or {}
        complementary = dict(transition.get(TransitionKey.COMPLEMENTARY_DATA) or {})
        goal = find_goal_image({**complementary, **observation}, self.camera_key, self.goal_image_key,
                               self.plan_frames, self.from_last_frame)
        if goal is None:
            return transition
        complementary[GOAL_IMAGE_KEY] = goal
        return {**transition, TransitionKey.COMPLEMENTARY_DATA: complementary}

    def get_config(self) -> dict[str, Any]:
        return {"camera_key": self.camera_key, "goal_image_key": self.goal_image_key,
                "plan_frames": self.plan_frames, "from_last_frame": self.from_last_frame}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features


@ProcessorStepRegistry.register(name="robodreamer_goal_sketch")
@dataclass
class GoalSketchProcessorStep(ComplementaryDataProcessorStep):
    """``robodreamer_goal_image`` -> ``robodreamer_goal_sketch``: ``cv2.Canny(goal, low, high) / 255``, (B, 1, H, W)."""

    low: int = 100
    high: int = 200

    def complementary_data(self, complementary_data: dict[str, Any]) -> dict[str, Any]:
        goal = complementary_data.get(GOAL_IMAGE_KEY)
        if goal is None:
            return complementary_data
        return {**complementary_data, GOAL_SKETCH_KEY: goal_sketch(goal, self.low, self.high)}

    def get_config(self) -> dict[str, Any]:
        return {"low": self.low, "high": self.high}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features


@lru_cache(maxsize=65_536)
def parse_cached(task: str) -> tuple[str, ...]:
    """The parser's components of one task string, memoised (tasks repeat every batch and every plan)."""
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
                components.append(list(parse_cached(text)))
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
    goal_steps: list[ProcessorStep] = []
    if config.goal_modalities:  # only then: the default pipeline stays exactly what it was
        goal_steps.append(GoalImageProcessorStep(config.camera_key, config.goal_image_key, config.plan_frames,
                                                 config.goal_from_last_frame))
        if "goal_sketch" in config.goal_modalities:
            goal_steps.append(GoalSketchProcessorStep(config.sketch_canny_low, config.sketch_canny_high))
    return make_policy_processor_pipelines(
        input_steps=[s.rename_observations, s.add_batch_dim, ParseTaskProcessorStep(), *goal_steps, s.to_device,
                     s.normalize],
        output_steps=[s.unnormalize, s.to_cpu],
    )
