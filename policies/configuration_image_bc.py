"""Configuration of the Image-BC baseline (`--policy.type=robodreamer_image_bc`).

The paper's behaviour-cloning baseline: the current camera image, the instruction (the whole sentence)
and the robot state -> a chunk of actions, with no imagined video. It shares RoboDreamer's text encoder
(same field names and defaults as `RoboDreamerConfig`), frame preprocessing (`image_size`) and image
backbones, so that a comparison isolates planning by video generation, not the encoders.

The type is namespaced (`robodreamer_image_bc`, not `image_bc`) so it can never clash with a LeRobot
built-in or another plugin in the draccus choice registry.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import DiffuserSchedulerConfig

from lerobot_robodreamer.image_backbones import IMAGE_BACKBONES
from lerobot_robodreamer.text_encoding import check_text_encoder_fields

from .configuration_robodreamer import GOAL_IMAGE_FALLBACK_KEYS
from .optimizer_robodreamer import FusedAdamWConfig

# Goal-image features (datasets written for RoboDreamer's goal modalities) are never the default camera:
# the baseline sees the current frame only, as RoboDreamer's world model does.
GOAL_IMAGE_KEYS = ("observation.goal_image", *GOAL_IMAGE_FALLBACK_KEYS)


@PreTrainedConfig.register_subclass("robodreamer_image_bc")
@dataclass
class ImageBCConfig(PreTrainedConfig):
    # Inputs
    image_key: str | None = None  # camera the policy looks at; None = the first image feature
    image_size: int = 32  # frames are resized to image_size x image_size, as in RoboDreamer

    # Image backbone (lerobot_robodreamer.image_backbones)
    image_backbone: str = "resnet18"  # or "small_cnn" (~0.6 M parameters) for small CPU checkpoints
    image_backbone_path: str | None = None  # optional local torchvision ResNet-18 state dict

    # Text conditioning: the same encoder and fields as RoboDreamerConfig (lerobot_robodreamer.text_encoding)
    text_encoder: str = "hashed"  # "hashed" (trains from scratch, offline) or "pretrained" (frozen HF encoder)
    text_encoder_path: str | None = None  # local directory or Hub id for text_encoder="pretrained"
    cond_dim: int = 64
    text_vocab_size: int = 4096
    text_max_tokens: int = 16
    text_ngrams: int = 1  # hashed encoder: 2 adds word-bigram embeddings ("near red" != "move red")

    # Policy head
    hidden_dim: int = 256
    # Actions predicted, and executed, per inference: 4 = RoboDreamer's replan_every, so both policies
    # close the loop equally often.
    chunk_size: int = 4

    # Not in the paper: the gripper prior per verb, as RoboDreamerConfig's fields of the same names
    # (lerobot_robodreamer.gripper_prior; benchmarks/recipes/gripper_prior.py writes it). Empty = off.
    held_gripper: dict[str, float] = field(default_factory=dict)
    apply_held_gripper: bool = True

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            # Images arrive in [0, 1] and are mapped to [-1, 1] inside the model (prepare_frames).
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,
        }
    )

    # Training presets (same style and defaults as RoboDreamerConfig)
    optimizer_lr: float = 3e-4
    optimizer_betas: tuple[float, float] = (0.9, 0.999)
    optimizer_weight_decay: float = 0.0
    optimizer_grad_clip_norm: float = 1.0
    # AdamW's fused kernel (not in the paper): the same update, a CPU world-model step 2-3 % faster
    optimizer_fused: bool = True
    scheduler_name: str = "cosine"
    scheduler_warmup_steps: int = 100

    def __post_init__(self):
        super().__post_init__()
        check_text_encoder_fields(self.text_encoder, self.text_encoder_path, self.text_ngrams)
        if self.image_backbone not in IMAGE_BACKBONES:
            raise ValueError(f"image_backbone must be one of {IMAGE_BACKBONES}. Got {self.image_backbone=}.")
        if self.chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1. Got {self.chunk_size=}.")
        if self.image_size < 8:
            raise ValueError(f"image_size must be >= 8. Got {self.image_size=}.")

    # ---- the LeRobot contract ---------------------------------------------------------------------------
    @property
    def observation_delta_indices(self) -> None:
        return None  # the current frame only

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.chunk_size))

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> FusedAdamWConfig:
        return FusedAdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
            fused=self.optimizer_fused,
        )

    def get_scheduler_preset(self) -> DiffuserSchedulerConfig:
        return DiffuserSchedulerConfig(name=self.scheduler_name, num_warmup_steps=self.scheduler_warmup_steps)

    @property
    def camera_key(self) -> str:
        if self.image_key is not None:
            return self.image_key
        cameras = [k for k in self.image_features if k not in GOAL_IMAGE_KEYS]
        if not cameras:
            raise ValueError(f"Image-BC needs a camera among the input features (type VISUAL, not a goal image). Got {list(self.input_features)}.")
        return cameras[0]

    def validate_features(self) -> None:
        if not self.image_features:
            raise ValueError(
                f"Image-BC needs at least one image input feature (type VISUAL). Got {list(self.input_features)}."
            )
        if self.image_key is not None and self.image_key not in self.image_features:
            raise ValueError(f"image_key={self.image_key!r} is not an image input feature; have {list(self.image_features)}.")
        shape = self.image_features[self.camera_key].shape
        if len(shape) != 3 or shape[0] != 3:
            raise ValueError(f"{self.camera_key} must be an RGB image of shape (3, H, W). Got {shape}.")
        if self.robot_state_feature is None:
            raise ValueError("Image-BC needs `observation.state` among the input features; the dataset has none.")
        if self.action_feature is None or len(self.action_feature.shape) != 1:
            raise ValueError(f"Image-BC needs a 1-D `action` output feature. Got {self.action_feature}.")
