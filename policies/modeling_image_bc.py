"""Image-BC, the paper's behaviour-cloning baseline, as a LeRobot policy (`--policy.type=robodreamer_image_bc`).

The current camera frame, the instruction and the robot state -> the next `chunk_size` actions, regressed
directly (no imagined video, no inverse dynamics). Same text encoder, frame preprocessing and image
backbones as RoboDreamer (see configuration_image_bc.py).

Batch contract (after the pre-processor; training and inference alike, ``observation_delta_indices`` is
None so there is no time axis):
- ``<camera>: (B, C, H, W)`` in [0, 1] (``(B, 1, C, H, W)`` is accepted too), C, H, W as configured;
- ``observation.state: (B, S)`` normalised; ``task: list[str]`` of length B, non-empty;
- training only: ``action: (B, chunk_size, A)`` normalised, with ``action_is_pad: (B, chunk_size)``.
"""

from __future__ import annotations

from collections import deque

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor, nn

from lerobot_robodreamer.gripper_prior import hold_gripper, task_verb
from lerobot_robodreamer.image_backbones import make_image_backbone
from lerobot_robodreamer.planner import prepare_frames
from lerobot_robodreamer.text_encoding import make_text_encoder

from .configuration_image_bc import ImageBCConfig
from .model_card import DESCRIPTION as ROBODREAMER_DESCRIPTION
from .model_card import PAPER_URL, robodreamer_model_card

TASK_KEY = "task"
CARD_DESCRIPTION = (
    f"Image-BC baseline of RoboDreamer ([arXiv 2404.12377]({PAPER_URL}), Zhou et al., ICML 2024): a "
    "language-conditioned behaviour-cloning policy that maps the current camera image, the whole instruction "
    "and the robot state directly to a chunk of actions, with RoboDreamer's text encoder and image backbone "
    "but no video planning. Trained with the "
    "[lerobot_policy_robodreamer](https://pypi.org/project/lerobot_policy_robodreamer/) plugin "
    "(`--policy.type=robodreamer_image_bc`)."
)


def pool_text(tokens: Tensor, mask: Tensor) -> Tensor:
    """Masked mean of text tokens ``(B, L, D)`` with ``mask (B, L)`` -> ``(B, D)``: the same pooling as the
    video U-Net's FiLM path (video_unet.py), so padding never contributes."""
    mask_f = mask.unsqueeze(-1).to(tokens.dtype)
    return (tokens * mask_f).sum(1) / mask_f.sum(1).clamp(min=1.0)


class ImageBCNetwork(nn.Module):
    """forward(frame (B, 3, S, S) in [-1, 1], tasks list[str], state (B, S_dim)) -> actions (B, chunk, A).

    Image features are FiLM-modulated by the pooled instruction (the text decides what in the image
    matters), then concatenated with the pooled instruction and the state (so the text also reaches the
    head directly) and fed to a two-layer MLP.
    """

    def __init__(self, config: ImageBCConfig, state_dim: int, action_dim: int):
        super().__init__()
        self.chunk_size = config.chunk_size
        self.action_dim = action_dim
        self.backbone, feature_dim = make_image_backbone(config.image_backbone, 3, config.image_backbone_path)
        self.text_encoder = make_text_encoder(config.text_encoder, config.cond_dim, config.text_encoder_path,
                                              config.text_vocab_size, config.text_max_tokens, config.text_ngrams)
        self.film = nn.Linear(config.cond_dim, 2 * feature_dim)
        # Zero-initialised: FiLM starts as the identity and the image features start as the backbone's.
        nn.init.zeros_(self.film.weight)
        nn.init.zeros_(self.film.bias)
        self.head = nn.Sequential(
            nn.Linear(feature_dim + config.cond_dim + state_dim, config.hidden_dim), nn.ReLU(),
            nn.Linear(config.hidden_dim, config.hidden_dim), nn.ReLU(),
            nn.Linear(config.hidden_dim, config.chunk_size * action_dim),
        )

    def forward(self, frame: Tensor, tasks: list[str], state: Tensor) -> Tensor:
        features = self.backbone(frame)  # (B, F)
        text = pool_text(*self.text_encoder(tasks))  # (B, D)
        scale, shift = self.film(text).chunk(2, dim=-1)  # (B, F) each
        features = features * (1 + scale) + shift
        out = self.head(torch.cat([features, text, state], dim=-1))  # (B, chunk * A)
        return out.view(-1, self.chunk_size, self.action_dim)


class ImageBCPolicy(PreTrainedPolicy):
    config_class = ImageBCConfig
    name = "robodreamer_image_bc"

    def __init__(self, config: ImageBCConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()  # the base class does not call it
        self.config = config
        self.model = ImageBCNetwork(config, config.robot_state_feature.shape[0], config.action_feature.shape[0])
        self.reset()

    # ---- LeRobot contract -------------------------------------------------------------------------------
    def get_optim_params(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]  # a frozen pretrained text encoder stays out

    def reset(self) -> None:
        """Clear the action queue: the next select_action predicts a new chunk."""
        self._action_queue: deque[Tensor] = deque()

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """MSE between predicted and dataset actions (both normalised), padded steps excluded."""
        pred = self._predict(batch)  # (B, chunk, A)
        actions = self._require(batch, ACTION)
        if tuple(actions.shape) != tuple(pred.shape):
            raise ValueError(f"{ACTION!r} must be (B, chunk_size, A) = {tuple(pred.shape)}. Got {tuple(actions.shape)}.")
        err = (pred - actions).pow(2).mean(-1)  # (B, chunk)
        is_pad = batch.get(f"{ACTION}_is_pad")
        if is_pad is None:
            loss = err.mean()
        else:
            keep = (~is_pad.bool()).to(err.dtype)
            loss = (err * keep).sum() / keep.sum().clamp(min=1.0)
        return loss, {"bc_loss": loss.item()}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The next chunk of normalised actions for the current observation: (B, chunk_size, A)."""
        return self._predict(batch)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """One action per environment, (B, A); predicts a new chunk every `chunk_size` steps."""
        self.eval()
        if not self._action_queue:
            chunk = self.predict_action_chunk(batch)
            if self.config.apply_held_gripper and self.config.held_gripper:  # the gripper prior (not in the paper)
                chunk = hold_gripper(chunk, [task_verb(t) for t in self._tasks(batch, chunk.shape[0])],
                                     self.config.held_gripper)
            self._action_queue.extend(chunk.transpose(0, 1))
        return self._action_queue.popleft()

    def generate_model_card(self, *args, **kwargs):
        """RoboDreamer's card (LeRobot's template, without LeRobot's network round trip to huggingface.co,
        see model_card.py) with this baseline's description and tags."""
        card = robodreamer_model_card(self, *args, **kwargs)
        if ROBODREAMER_DESCRIPTION in card.text:
            card.text = card.text.replace(ROBODREAMER_DESCRIPTION, CARD_DESCRIPTION, 1)
        else:
            card.text = f"{CARD_DESCRIPTION}\n\n{card.text}"
        card.data.tags = sorted((set(card.data.tags) - {"world-model", "video-planning"}) | {"behavior-cloning"})
        return card

    # ---- inputs -----------------------------------------------------------------------------------------
    def _predict(self, batch: dict) -> Tensor:
        cfg = self.config
        key = cfg.camera_key
        image = self._require(batch, key)
        if image.dim() == 5 and image.shape[1] == 1:  # (B, 1, C, H, W): a one-step observation history
            image = image[:, 0]
        if image.dim() != 4 or tuple(image.shape[1:]) != tuple(cfg.image_features[key].shape):
            raise ValueError(
                f"{key} must be (B, C, H, W) = (B, {', '.join(map(str, cfg.image_features[key].shape))}) in [0, 1], "
                f"the current frame only. Got {tuple(image.shape)}."
            )
        state = self._require(batch, OBS_STATE)
        if state.dim() == 3 and state.shape[1] == 1:
            state = state[:, 0]
        state_dim = cfg.robot_state_feature.shape[0]
        if state.dim() != 2 or state.shape != (image.shape[0], state_dim):
            raise ValueError(f"{OBS_STATE} must be (B, {state_dim}) with B = {image.shape[0]}. Got {tuple(state.shape)}.")
        if not torch.isfinite(state).all():
            raise ValueError(f"{OBS_STATE} has non-finite values (NaN or inf).")
        tasks = self._tasks(batch, image.shape[0])
        return self.model(prepare_frames(image, cfg.image_size), tasks, state.float())

    @staticmethod
    def _require(batch: dict, key: str) -> Tensor:
        if key not in batch:
            raise KeyError(f"Image-BC expects {key!r} in the batch; it has {sorted(k for k in batch if isinstance(k, str))}.")
        return batch[key]

    @staticmethod
    def _tasks(batch: dict, batch_size: int) -> list[str]:
        tasks = batch.get(TASK_KEY)
        if tasks is None:
            raise KeyError(f"Image-BC expects {TASK_KEY!r} (the instruction, list[str]) in the batch.")
        tasks = [tasks] if isinstance(tasks, str) else list(tasks)
        if len(tasks) != batch_size:
            raise ValueError(f"{TASK_KEY!r} has {len(tasks)} entries for a batch of {batch_size}.")
        for i, t in enumerate(tasks):
            if not isinstance(t, str) or not t.strip():
                raise ValueError(f"{TASK_KEY}[{i}] is empty: Image-BC needs a non-empty instruction per sample. Got {t!r}.")
        return tasks
