"""The ``robodreamer_tabletop`` EnvConfig: the tabletop benchmark for ``lerobot-eval``.

    lerobot-eval --policy.path=OUT/checkpoints/last/pretrained_model --env.type=robodreamer_tabletop \\
        --env.task=test_unseen --eval.n_episodes=4 --eval.batch_size=4 --policy.device=cpu

``--env.task`` is a split name (``train``, ``test_unseen``, ``test_seen``), one template instruction,
or a comma-separated list of them. Every instruction becomes its own suite (``{instruction: {0: vec}}``),
so ``eval_info.json`` reports ``pc_success`` per instruction under ``per_group`` and over all of them
under ``overall``; ``--eval.n_episodes`` counts episodes *per instruction*. Evaluation seeds
(``--seed``, default 1000) stay below the demonstrations' ``DEMO_SEED_BASE``.

Import-light: no mujoco and no env module until `create_envs` builds the envs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import _LazyAsyncVectorEnv, freeze_after_episode_end
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_IMAGES, OBS_STATE

from .layout import LAYOUT_SEEDS
from .split import DEFAULT_SPLIT, resolve_task
from .world import CONTROL_HZ, DEFAULT_GRASP_RULE, GRASP_RULES

ENV_TYPE = "robodreamer_tabletop"


def make_tabletop_env(instruction: str, **kwargs) -> gym.Env:
    """Module-level factory (picklable for AsyncVectorEnv workers)."""
    from .env import RoboDreamerTabletopEnv

    return RoboDreamerTabletopEnv(task=instruction, **kwargs)


@EnvConfig.register_subclass(ENV_TYPE)
@dataclass
class RoboDreamerTabletopEnvConfig(EnvConfig):
    """Config of the tabletop benchmark; fields other than `task` mirror `RoboDreamerTabletopEnv`."""

    task: str | None = "test_unseen"
    fps: int = CONTROL_HZ
    episode_length: int = 80
    image_size: int = 64
    n_distractors: int = 0
    max_displacement: float = 0.04
    split_version: str = DEFAULT_SPLIT
    # Evaluate only the first N instructions of `task` (quick checks); None = all of them.
    max_instructions: int | None = None
    # Give the policy the task's goal image (the expert's final frame from the same seed) as a second
    # camera: observations become `observation.images.image` + `observation.images.goal_image`, so a
    # policy trained on `observation.image` needs `--rename_map='{"observation.images.image": "observation.image"}'`.
    goal_image: bool = False
    # "sparse" (1 on success) or "progress" (also partial credit: lerobot-eval's avg_max_reward becomes the
    # mean best progress per episode; see RoboDreamerTabletopEnv.progress). pc_success is the same for both.
    reward_type: str = "sparse"
    # "episode" (the recorded benchmark) or "instruction": each instruction's layouts drawn from the seed and its
    # text, so colour-swapped instructions stop sharing their geometry (see RoboDreamerTabletopEnv).
    layout_seed: str = "episode"
    # "inner_faces" (a block is grasped only between the fingers' inner faces where they are now; the default since
    # session 42) or "open_gap" (the rule of every number recorded before it; see RoboDreamerTabletopEnv).
    grasp_rule: str = DEFAULT_GRASP_RULE
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(4,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(4,)),
        }
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {ACTION: ACTION, "agent_pos": OBS_STATE, "pixels": OBS_IMAGE}
    )

    def __post_init__(self):
        if self.fps != CONTROL_HZ:
            raise ValueError(f"fps={self.fps} is not supported: the tabletop env runs at {CONTROL_HZ} Hz.")
        if self.layout_seed not in LAYOUT_SEEDS:
            raise ValueError(f"layout_seed={self.layout_seed!r}: expected one of {LAYOUT_SEEDS}.")
        if self.grasp_rule not in GRASP_RULES:
            raise ValueError(f"grasp_rule={self.grasp_rule!r}: expected one of {GRASP_RULES}.")
        if self.max_instructions is not None and self.max_instructions < 1:
            raise ValueError(f"max_instructions={self.max_instructions} must be >= 1 (or None for all).")
        frame = PolicyFeature(type=FeatureType.VISUAL, shape=(self.image_size, self.image_size, 3))
        if self.goal_image:
            self.features["pixels/image"] = frame
            self.features["pixels/goal_image"] = frame
            self.features_map.update({"pixels/image": f"{OBS_IMAGES}.image", "pixels/goal_image": f"{OBS_IMAGES}.goal_image"})
        else:
            self.features["pixels"] = frame
        self.instructions()  # fail at config time (CLI parsing) on an unknown split or instruction

    @property
    def gym_kwargs(self) -> dict:
        return {
            "image_size": self.image_size,
            "n_distractors": self.n_distractors,
            "max_displacement": self.max_displacement,
            "episode_length": self.episode_length,
            "goal_image_in_observation": self.goal_image,
            "reward_type": self.reward_type,
            "layout_seed": self.layout_seed,
            "grasp_rule": self.grasp_rule,
        }

    def instructions(self) -> list[str]:
        """The instruction texts `task` resolves to (ValueError for an unknown split or instruction)."""
        texts = [ins.text for ins in resolve_task(self.task or "", self.split_version)]
        return texts[: self.max_instructions] if self.max_instructions else texts

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """{instruction: {0: VectorEnv of n_envs envs}}, built from callables (no gym.make ids)."""
        if not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs must be a positive int, got {n_envs!r}.")
        out: dict[str, dict[int, gym.vector.VectorEnv]] = {}
        spaces = None
        for text in self.instructions():
            fns = [partial(make_tabletop_env, text, **self.gym_kwargs) for _ in range(n_envs)]
            if use_async_envs and n_envs > 1:
                # Workers start on first use, one task at a time (LeRobot's own lazy wrapper).
                vec = _LazyAsyncVectorEnv(fns, *(spaces or (None, None, None)))
                spaces = spaces or (vec.observation_space, vec.action_space, vec.metadata)
            else:
                vec = gym.vector.SyncVectorEnv(
                    [freeze_after_episode_end(fn) for fn in fns], autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP
                )
            out[text] = {0: vec}
        return out
