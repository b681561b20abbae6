"""Inverse dynamics: two consecutive plan frames + robot state -> the actions between them.

Paper appendix: a ResNet-18 backbone followed by an MLP, trained on real consecutive frames of the
dataset. Frames are stacked on channels (6 input channels). The backbone comes from
`image_backbones` (ResNet-18 by default; ``"small_cnn"`` for small CPU checkpoints).

With ``max_gap`` (not in the paper) the model also reads how many plan frames ahead frame_b is: an IDM trained on
pairs up to G frames apart (``idm_goal_gap``) otherwise cannot tell a near subgoal from a far one that looks alike,
and the actions towards them differ (a push goes behind the block first).

With ``keypoints`` (not in the paper) the head also reads K spatial-softmax keypoints (LeRobot's `SpatialSoftmax`,
as in its diffusion policy) of the small CNN's stride-4 feature map: where things are in the two frames, which the
backbone's global average pool blurs and a far subgoal needs (the approach behind a block to push it).

With ``instruction_buckets`` (not in the paper) the head also reads the instruction as a bag of hashed words: a plan's
last frame shows where a block ends, not how it got there, and read alone it makes the IDM carry a block it was told
to push (a carried block fails "push").

`StateInverseDynamics` (not in the paper) reads no frames: the current state and a planned state G frames ahead ->
the actions after the current one, for a world model that also plans the robot state (``plan_states``).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lerobot_robodreamer.image_backbones import SMALL_CNN_WIDTHS, make_image_backbone
from lerobot_robodreamer.text_encoding import hash_words, padded_ids

KEYPOINT_STAGE = 2  # the keypoints read the small CNN after this many of its stride-2 stages (stride 4)


class InverseDynamicsModel(nn.Module):
    """forward(frame_a (B,C,H,W), frame_b (B,C,H,W), state (B,S), gap (B,) long | None) -> (B, actions_per_pair, A).

    ``actions_per_pair`` is the frame stride of the plan: the number of control steps between two frames.
    Frames are in [-1, 1]; state and actions are normalised by the policy's processors.
    ``max_gap`` = G: ``gap`` (how many frames frame_b is ahead of frame_a; default 1, clamped to [1, G]) adds a
    learned vector to the head's first layer. The vectors start at zero, so the model starts as the same model
    without gap input (a checkpoint trained without it loads, and continues unchanged). ``None``: gap is ignored.
    ``keypoints`` = K > 0 (``small_cnn`` only, needs ``image_size``): the (B, K, 2) keypoints of the stride-4 feature
    map, flattened, go through a zero-initialised linear layer into the head's first layer, so a checkpoint trained
    without them also continues unchanged.
    ``instruction_buckets`` = V > 0: ``instructions`` (B strings) are required; the mean of their words' learned
    vectors (hashed into V buckets, `text_encoding.hash_words`) is added to the head's first layer. The vectors
    start at zero, so a checkpoint trained without them continues unchanged.
    """

    def __init__(self, state_dim: int, action_dim: int, actions_per_pair: int, hidden_dim: int = 256,
                 image_channels: int = 3, pretrained_path: str | None = None, backbone: str = "resnet18",
                 max_gap: int | None = None, keypoints: int = 0, image_size: int | None = None,
                 instruction_buckets: int = 0):
        super().__init__()
        self.action_dim = action_dim
        self.actions_per_pair = actions_per_pair
        self.backbone, feature_dim = make_image_backbone(backbone, 2 * image_channels, pretrained_path)
        self.head = nn.Sequential(
            nn.Linear(feature_dim + state_dim, hidden_dim), nn.ReLU(),
            nn.Linear(hidden_dim, hidden_dim), nn.ReLU(),
            nn.Linear(hidden_dim, actions_per_pair * action_dim),
        )
        self.max_gap = max_gap
        self.gap_embedding = None
        if max_gap is not None:
            if max_gap < 1:
                raise ValueError(f"max_gap must be >= 1 frames (or None for no gap input), got {max_gap}.")
            self.gap_embedding = nn.Embedding(max_gap + 1, hidden_dim)  # row 0 unused: gaps are >= 1
            nn.init.zeros_(self.gap_embedding.weight)
        self.keypoints = None
        if keypoints:
            if backbone != "small_cnn" or keypoints < 0 or not image_size or image_size % 2**KEYPOINT_STAGE:
                raise ValueError(f"keypoints (K > 0) read the small_cnn backbone's stride-{2**KEYPOINT_STAGE} feature map, "
                                 f"so they need backbone='small_cnn' and an image_size divisible by {2**KEYPOINT_STAGE}. "
                                 f"Got keypoints={keypoints}, backbone={backbone!r}, image_size={image_size}.")
            from lerobot.policies.diffusion.modeling_diffusion import SpatialSoftmax

            side = image_size // 2**KEYPOINT_STAGE
            self.keypoints = SpatialSoftmax((SMALL_CNN_WIDTHS[KEYPOINT_STAGE - 1], side, side), num_kp=keypoints)
            self.keypoint_proj = nn.Linear(2 * keypoints, hidden_dim)
            nn.init.zeros_(self.keypoint_proj.weight)  # starts as the model without keypoints
            nn.init.zeros_(self.keypoint_proj.bias)
        self.instruction_buckets = instruction_buckets
        self.instruction_embedding = None
        if instruction_buckets:
            if instruction_buckets < 2:
                raise ValueError(f"instruction_buckets must be >= 2 (bucket 0 is padding), got {instruction_buckets}.")
            self.instruction_embedding = nn.EmbeddingBag(instruction_buckets, hidden_dim, mode="mean", padding_idx=0)
            nn.init.zeros_(self.instruction_embedding.weight)  # starts as the model without the instruction

    def forward(self, frame_a: Tensor, frame_b: Tensor, state: Tensor, gap: Tensor | None = None,
                instructions: list[str] | None = None) -> Tensor:
        pair = torch.cat([frame_a, frame_b], dim=1)
        if self.keypoints is None:
            features = self.backbone(pair)  # (B, feature_dim)
        else:
            stage = 2 * KEYPOINT_STAGE  # two conv layers per stage
            feature_map = self.backbone[:stage](pair)  # (B, C, H/4, W/4)
            features = self.backbone[stage:](feature_map)
        hidden = self.head[0](torch.cat([features, state], dim=-1))  # (B, hidden_dim), before the first ReLU
        if self.keypoints is not None:
            hidden = hidden + self.keypoint_proj(self.keypoints(feature_map).flatten(1))  # (B, 2K) -> (B, hidden_dim)
        if self.instruction_embedding is not None:
            hidden = hidden + self.instruction_embedding(self._word_ids(instructions, hidden.shape[0], hidden.device))
        if self.gap_embedding is not None:
            if gap is None:
                gap = torch.ones(hidden.shape[0], dtype=torch.long, device=hidden.device)
            hidden = hidden + self.gap_embedding(gap.long().clamp(1, self.max_gap))
        out = self.head[1:](hidden)
        return out.view(-1, self.actions_per_pair, self.action_dim)

    def _word_ids(self, instructions: list[str] | None, batch_size: int, device: torch.device) -> Tensor:
        """B instructions -> (B, L) hashed word ids, 0-padded (EmbeddingBag's padding_idx)."""
        if instructions is None or len(instructions) != batch_size:
            got = None if instructions is None else f"{len(instructions)} strings"
            raise ValueError(f"This inverse dynamics reads the instruction (instruction_buckets="
                             f"{self.instruction_buckets}): pass instructions, one per row ({batch_size}). Got {got}.")
        # inverse_dynamics_loss repeats each row's instruction once per frame pair: padded_ids hashes it once
        return padded_ids(instructions, lambda text: hash_words(text, self.instruction_buckets, max_tokens=32), device)


class StateInverseDynamics(nn.Module):
    """forward(state (B,S), target (B,S), gap (B,) long | None) -> (B, actions_per_pair, A). Not in the paper.

    The inverse dynamics of a state plan: the actions that take the robot from ``state`` towards ``target``, the
    planned state ``gap`` plan frames ahead (1..max_gap; default 1). States and actions are normalised by the
    policy's processors. An MLP on (state, target - state, the gap's learned vector): a few thousand parameters
    that train in the world model's stage, on the same batches' state pairs.
    """

    def __init__(self, state_dim: int, action_dim: int, actions_per_pair: int, hidden_dim: int = 256, max_gap: int = 1):
        super().__init__()
        if max_gap < 1:
            raise ValueError(f"max_gap must be >= 1 plan frames, got {max_gap}.")
        self.action_dim, self.actions_per_pair, self.max_gap = action_dim, actions_per_pair, max_gap
        self.gap_embedding = nn.Embedding(max_gap + 1, hidden_dim)  # row 0 unused: gaps are >= 1
        self.inp = nn.Linear(2 * state_dim, hidden_dim)
        self.mlp = nn.Sequential(nn.ReLU(), nn.Linear(hidden_dim, hidden_dim), nn.ReLU(),
                                 nn.Linear(hidden_dim, actions_per_pair * action_dim))

    def forward(self, state: Tensor, target: Tensor, gap: Tensor | None = None) -> Tensor:
        if gap is None:
            gap = torch.ones(state.shape[0], dtype=torch.long, device=state.device)
        hidden = self.inp(torch.cat([state, target - state], -1)) + self.gap_embedding(gap.long().clamp(1, self.max_gap))
        return self.mlp(hidden).view(-1, self.actions_per_pair, self.action_dim)
