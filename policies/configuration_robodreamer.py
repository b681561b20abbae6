"""Configuration of the RoboDreamer policy (`--policy.type=robodreamer`).

Glossary, paper symbol -> field:

| paper                                   | field                                  |
|-----------------------------------------|----------------------------------------|
| components l_i of the instruction L     | parsed by the `robodreamer_parse_task` processor step |
| guidance weight w                       | `guidance_scale`                       |
| plan length (frames after the current)  | `plan_frames`                          |
| frame sampling interval                 | `frame_stride` (control steps between plan frames) |
| diffusion steps T / DDIM steps          | `num_train_timesteps` / `num_inference_steps` |
| hybrid objective subset S'              | `whole_instruction_prob`, `condition_dropout_prob` |
| non-compositional baseline ("w/o")      | `composition="monolithic"`             |
| closed-loop re-planning                 | `replan_every`                         |

Defaults are a CPU recipe (32x32, 4 generated frames, ~1 M-parameter U-Net) that trains at a useful rate
on two cores. The paper's scale is a configuration, not a code change, e.g.
``--policy.image_size=64 --policy.plan_frames=7 --policy.frame_stride=5 --policy.unet_channels='[128,256,512,1024]'
--policy.attention_levels='[false,false,true,true]' --policy.num_train_timesteps=200 --policy.num_inference_steps=100
--policy.guidance_scale=5``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamWConfig, DiffuserSchedulerConfig


@PreTrainedConfig.register_subclass("robodreamer")
@dataclass
class RoboDreamerConfig(PreTrainedConfig):
    # Inputs
    image_key: str | None = None  # camera the world model imagines; None = the first image feature
    image_size: int = 32  # frames are resized to image_size x image_size (paper: 64 for the base model)

    # The video plan
    plan_frames: int = 4  # frames generated after the current one (paper: 7)
    frame_stride: int = 4  # control steps between two plan frames (paper: 5 on RT-1)

    # Video U-Net (lerobot_robodreamer.video_unet)
    unet_channels: tuple[int, ...] = (16, 32, 64)  # per level (paper: 128 x (1, 2, 4, 8))
    attention_levels: tuple[bool, ...] = (False, True, True)  # spatial self- + cross-attention per level
    res_blocks_per_level: int = 1
    attention_heads: int = 4
    norm_groups: int = 8
    temporal_attention: bool = False  # paper appendix: last encoder and first decoder block

    # Text conditioning (lerobot_robodreamer.text_encoding)
    text_encoder: str = "hashed"  # "hashed" (trains from scratch, offline) or "pretrained" (frozen HF encoder)
    text_encoder_path: str | None = None  # local directory or Hub id for text_encoder="pretrained"
    cond_dim: int = 64
    text_vocab_size: int = 4096
    text_max_tokens: int = 16

    # Diffusion (lerobot_robodreamer.diffusion)
    num_train_timesteps: int = 200
    num_inference_steps: int = 20  # DDIM steps (paper code: 100); a sweep is in benchmarks/
    prediction_type: str = "v_prediction"
    min_snr_gamma: float = 5.0
    # Departure from the paper on purpose: diffuse the change from the current frame, which is exactly
    # zero on the static background that a CPU-sized model would otherwise spend its capacity on.
    diffuse_residual: bool = True
    ema_decay: float = 0.995
    sample_with_ema: bool = True

    # Composition (lerobot_robodreamer.guidance)
    composition: str = "compositional"  # or "monolithic": condition on the whole sentence (the baseline)
    guidance_scale: float = 3.0  # w; the reference code uses 5 at 337 M parameters
    whole_instruction_prob: float = 0.2  # hybrid objective: train on the whole sentence this often
    condition_dropout_prob: float = 0.1  # learned null condition, for the unconditional score
    batched_guidance: bool = True  # all N+1 predictions of a DDIM step in one forward pass

    # Inverse dynamics (lerobot_robodreamer.inverse_dynamics)
    idm_hidden_dim: int = 256
    idm_loss_weight: float = 1.0
    idm_pretrained_path: str | None = None  # optional local torchvision ResNet-18 state dict

    # Closed-loop control
    replan_every: int = 4  # actions executed from one plan before re-planning (<= plan_frames * frame_stride)
    save_predicted_video: bool = False  # lerobot-eval writes the imagined plans as pred_episode_N.mp4

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            # Images arrive in [0, 1] and are mapped to [-1, 1] inside the model.
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,
        }
    )

    # Training presets
    optimizer_lr: float = 3e-4  # paper: 5e-5 at batch 256 and 337 M parameters
    optimizer_betas: tuple[float, float] = (0.9, 0.999)
    optimizer_weight_decay: float = 0.0
    optimizer_grad_clip_norm: float = 1.0
    scheduler_name: str = "cosine"
    scheduler_warmup_steps: int = 100

    def __post_init__(self):
        super().__post_init__()
        if self.composition not in ("compositional", "monolithic"):
            raise ValueError(f"composition must be 'compositional' or 'monolithic'. Got {self.composition=}.")
        if self.text_encoder not in ("hashed", "pretrained"):
            raise ValueError(f"text_encoder must be 'hashed' or 'pretrained'. Got {self.text_encoder=}.")
        if self.text_encoder == "pretrained" and not self.text_encoder_path:
            raise ValueError("text_encoder='pretrained' needs text_encoder_path (a local directory or Hub id).")
        if len(self.attention_levels) != len(self.unet_channels):
            raise ValueError(
                f"attention_levels needs one flag per U-Net level. Got {self.attention_levels=} and {self.unet_channels=}."
            )
        downsampling = 2 ** (len(self.unet_channels) - 1)
        if self.image_size % downsampling:
            raise ValueError(
                f"image_size must be divisible by 2 ** (len(unet_channels) - 1) = {downsampling}. "
                f"Got {self.image_size=} and {self.unet_channels=}."
            )
        if self.plan_frames < 1 or self.frame_stride < 1:
            raise ValueError(f"plan_frames and frame_stride must be >= 1. Got {self.plan_frames=}, {self.frame_stride=}.")
        if not 1 <= self.replan_every <= self.plan_frames * self.frame_stride:
            raise ValueError(
                f"replan_every must be in [1, plan_frames * frame_stride = {self.plan_frames * self.frame_stride}]. "
                f"Got {self.replan_every=}."
            )
        if self.prediction_type not in ("v_prediction", "epsilon", "sample"):
            raise ValueError(f"prediction_type must be v_prediction, epsilon or sample. Got {self.prediction_type=}.")

    # ---- the LeRobot contract ---------------------------------------------------------------------------
    @property
    def observation_delta_indices(self) -> list[int]:
        """The current frame and the plan's future frames, every `frame_stride` control steps."""
        return [k * self.frame_stride for k in range(self.plan_frames + 1)]

    @property
    def action_delta_indices(self) -> list[int]:
        """Every action of the plan window: the inverse-dynamics targets between consecutive frames."""
        return list(range(self.plan_frames * self.frame_stride))

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> DiffuserSchedulerConfig:
        return DiffuserSchedulerConfig(name=self.scheduler_name, num_warmup_steps=self.scheduler_warmup_steps)

    @property
    def camera_key(self) -> str:
        if self.image_key is not None:
            return self.image_key
        if not self.image_features:
            raise ValueError("RoboDreamer needs one camera among the input features; none of type VISUAL was given.")
        return next(iter(self.image_features))

    def validate_features(self) -> None:
        if not self.image_features:
            raise ValueError(
                f"RoboDreamer needs at least one image input feature (type VISUAL). Got {list(self.input_features)}."
            )
        if self.image_key is not None and self.image_key not in self.image_features:
            raise ValueError(f"image_key={self.image_key!r} is not an image input feature; have {list(self.image_features)}.")
        shape = self.image_features[self.camera_key].shape
        if len(shape) != 3 or shape[0] != 3:
            raise ValueError(f"{self.camera_key} must be an RGB image of shape (3, H, W). Got {shape}.")
        if self.robot_state_feature is None:
            raise ValueError("RoboDreamer's inverse dynamics needs `observation.state`; the dataset has none.")
        if self.action_feature is None or len(self.action_feature.shape) != 1:
            raise ValueError(f"RoboDreamer needs a 1-D `action` output feature. Got {self.action_feature}.")
