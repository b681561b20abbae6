"""The compositional video world model: conditions + video U-Net + diffusion, for training and sampling.

`VideoWorldModel` owns the maths of RoboDreamer's video part:

- `loss`: the hybrid objective (eq. 4), extended to multimodal components (eq. 7): per sample, a random
  non-empty subset S' of its parsed language components (or, with `whole_instruction_prob`, the whole
  sentence; or, with `condition_dropout_prob`, the learned null condition) and of its goal-image /
  goal-sketch components; the network run once per chosen condition (all of them in one flat batch),
  predictions averaged per sample (per group, eq. 7), then the min-SNR-weighted regression loss.
- `sample`: DDIM with compositional classifier-free guidance (eq. 1 / eq. 6, Algorithm 2) from the EMA
  weights; slots [null, l_1..l_N, m_1..m_K] of a step in one forward pass, each component weighted 1/(N+K).

`composition="monolithic"` is the baseline of the paper: the whole instruction is the single language
condition in training and sampling, same network and budget.

Plans are videos ``(B, C, T, H, W)`` in [-1, 1] of the T frames after the current one. With
`diffuse_residual`, the network diffuses ``(future - reference) / 2``: the reference is the current frame,
or, for a super-resolution stage of the cascade, the upsampled low-resolution plan it refines.
Goal inputs are ``{modality: (B, 3, H, W)}`` in [-1, 1] (`image_conditioning`).

With an `autoencoder` (a latent world model, not in the paper), every method still takes and returns frames;
inside, the frames are encoded to the frozen autoencoder's standardised latents, the U-Net diffuses those,
and `sample` decodes the plan back to frames.

With a `grounding` network (not in the paper), every language condition slot also gets a grounding map of the
current frame (`grounding.GroundingMap`) on the U-Net's input channels, and its first channel a dense auxiliary
target, the plan's `change_map`, weighted by `grounding_loss_weight`.
"""

from __future__ import annotations

import random

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.func import functional_call

from lerobot_robodreamer.conditioning import Condition, ConditionSampling, GoalRef, average_by_group, encode_condition_table
from lerobot_robodreamer.diffusion import VideoSampler, make_scheduler, min_snr_weight, training_target
from lerobot_robodreamer.ema import ExponentialMovingAverage
from lerobot_robodreamer.frame_autoencoder import FrameAutoencoder
from lerobot_robodreamer.grounding import GROUNDING_TARGETS, GroundingMap, change_map, condition_role, role_target
from lerobot_robodreamer.guidance import compose_predictions
from lerobot_robodreamer.video_unet import VideoUNet, VideoUNetConfig

COMPOSITIONS = ("compositional", "monolithic")

# State maps carry the normalised state times this: the sampler clips the diffused residual (future - current) / 2 to
# [-1, 1], and a 32-step plan moves the TCP or the fingers by up to about 3 standard deviations.
STATE_MAP_SCALE = 0.5

class ConditionalDenoiser(nn.Module):
    """The trainable parts: the U-Net, the text encoder, the learned null condition (one token) and, when
    enabled, the goal-image / sketch encoder, the Perceiver resampler shared by all conditions and the grounding
    network."""

    def __init__(self, unet: VideoUNet, text_encoder: nn.Module, cond_dim: int, goal_encoder: nn.Module | None = None,
                 perceiver: nn.Module | None = None, grounding: nn.Module | None = None):
        super().__init__()
        self.unet = unet
        self.text_encoder = text_encoder
        self.null_token = nn.Parameter(torch.randn(1, cond_dim) * 0.02)
        # Registered only when used, so that the default model's state dict is what it always was.
        if goal_encoder is not None:
            self.goal_encoder = goal_encoder
        if perceiver is not None:
            self.perceiver = perceiver
        if grounding is not None:
            self.grounding = grounding


def motion_weights(future: Tensor, first_frame: Tensor, strength: float) -> Tensor:
    """Per-position loss weights ``(B, 1, T, H, W)`` that grow with how much the plan changes there.

    future: ``(B, C, T, H, W)`` and first_frame ``(B, C, H, W)``, in the space the U-Net diffuses. The weight is
    ``1 + strength * m / mean(m)``, m the mean absolute change from the current frame over channels, then scaled to
    mean 1 per sample, so the loss keeps its size. Why (not in the paper): the blocks and the gripper that the
    instruction decides cover a few percent of a frame, so an unweighted loss is almost all the static table.
    """
    change = (future - first_frame[:, :, None]).abs().mean(1, keepdim=True)  # (B, 1, T, H, W)
    dims = tuple(range(1, change.dim()))
    weights = 1 + strength * change / change.mean(dims, keepdim=True).clamp(min=1e-6)
    return weights / weights.mean(dims, keepdim=True)


def language_slots(condition_lists: list[list[Condition]], slots: int, device) -> Tensor:
    """``(B, slots)`` bool: which condition slots hold a language component (not null, goal or padding)."""
    return torch.tensor([[k < len(row) and isinstance(row[k], str) for k in range(slots)] for row in condition_lists],
                        device=device)


class VideoWorldModel(nn.Module):
    """Args beyond the U-Net config and encoders (each a policy config field of the same name):
    goal_modalities: the multimodal components this model is trained with (subset of GOAL_MODALITIES).
    goal_condition_prob / goal_only_prob: their rates in the training subsets (see `ConditionSampling`).
    max_training_components: the largest language subset a training sample draws (0 = all, the paper's eq. 4;
        1 = one component per sample, not in the paper: see `ConditionSampling.max_components`).
    compose_whole_instruction: at sampling, the sentence is one more expert beside the components (not in the paper).
    component_weights: (not in the paper) the language experts' relative weights at sampling, by their position in
        the composed list (the verb phrase first, then each relation; with `compose_whole_instruction` the sentence
        last). () = equal weights, the paper's 1/N. A row with fewer experts uses the first ones, one with more
        repeats the last weight; each row's language weights are scaled to the language share N / (N + K) of
        eq. 6 (K goal components keep 1 / (N + K) each).
    low_res_noise_aug_max / low_res_noise_aug_sample: a super-resolution stage's augmentation of its
        low-resolution input, as a fraction of the diffusion schedule (uniform in [0, max] in training,
        fixed at sampling; Imagen's conditioning augmentation).
    motion_loss_weight: > 0 weights the loss toward what changes in the plan (`motion_weights`; not in the paper).
    autoencoder: a frozen `FrameAutoencoder` whose latents the U-Net diffuses (its ``in_channels`` are then the
        latent channels); None diffuses pixels, as the paper does.
    grounding: a `GroundingMap` whose maps fill the U-Net's ``grounding_channels`` (not in the paper); None = none.
    grounding_loss_weight: the weight of its auxiliary `change_map` loss (0 = the maps learn from denoising only).
    grounding_target: "change" (every language condition's first map channel learns the plan's change map) or
        "roles" (channel 0 where the object leaves, learned by the verb phrase, channel 1 where it arrives, learned
        by a relation: `grounding.role_target`; needs 2 grounding channels).
    grounding_teacher_forcing: > 0 (not in the paper): the U-Net reads the maps' target channels as probabilities (the
        sigmoids of their logits), and in training each language condition gets its true target there instead, with
        this probability, so the U-Net learns to draw what an exact map says while the map is still being learned.
    The U-Net's ``state_channels`` S > 0 (not in the paper): the model also plans the robot state. Each plan frame
    carries its (normalised) state as S constant maps after the frame's channels, and the current frame the current
    state, diffused like the frames (residual to the current ones). Training then needs ``states`` (B, T+1, S),
    sampling the current state; `sample` with ``return_states`` also returns the planned states (B, T, S), the
    spatial mean of their maps. Why: the frames draw where a block goes but not the gripper's path to it, which a
    push needs; a few numbers per frame are a target the loss cannot overlook among the table's pixels.
    grounding_shared: (not in the paper) every language pass reads one canvas, the channel-wise maximum of the maps
        of all the instruction's components (each still computed from its own component alone), instead of its own
        component's map; the tokens stay per component. With the roles target the verb phrase draws where the object
        leaves and the relation where it arrives, and every pass sees both.
    """

    def __init__(
        self,
        unet_config: VideoUNetConfig,
        text_encoder: nn.Module,
        num_train_timesteps: int = 200,
        prediction_type: str = "v_prediction",
        min_snr_gamma: float = 5.0,
        composition: str = "compositional",
        whole_instruction_prob: float = 0.2,
        condition_dropout_prob: float = 0.1,
        diffuse_residual: bool = True,
        ema_decay: float = 0.995,
        goal_encoder: nn.Module | None = None,
        perceiver: nn.Module | None = None,
        goal_modalities: tuple[str, ...] = (),
        goal_condition_prob: float = 0.5,
        goal_only_prob: float = 0.2,
        low_res_noise_aug_max: float = 0.25,
        low_res_noise_aug_sample: float = 0.1,
        autoencoder: FrameAutoencoder | None = None,
        motion_loss_weight: float = 0.0,
        grounding: GroundingMap | None = None,
        grounding_loss_weight: float = 0.1,
        grounding_target: str = "change",
        grounding_teacher_forcing: float = 0.0,
        grounding_shared: bool = False,
        max_training_components: int = 0,
        compose_whole_instruction: bool = False,
        component_weights: tuple[float, ...] = (),
    ):
        super().__init__()
        if composition not in COMPOSITIONS:
            raise ValueError(f"composition must be one of {COMPOSITIONS}: got {composition!r}.")
        if goal_modalities and goal_encoder is None:
            raise ValueError(f"goal_modalities={goal_modalities} need a goal encoder.")
        self.composition = composition
        self.compose_whole_instruction = compose_whole_instruction
        if any(not w > 0 for w in component_weights):
            raise ValueError(f"component_weights must all be > 0 (relative weights). Got {component_weights=}.")
        self.component_weights = tuple(float(w) for w in component_weights)
        self.sampling = ConditionSampling(composition, whole_instruction_prob, condition_dropout_prob,
                                          goal_condition_prob, goal_only_prob, max_training_components)
        self.goal_modalities = tuple(goal_modalities)
        self.min_snr_gamma = min_snr_gamma
        if motion_loss_weight < 0:
            raise ValueError(f"motion_loss_weight must be >= 0 (0 = the paper's unweighted loss): got {motion_loss_weight}.")
        self.motion_loss_weight = motion_loss_weight
        self.diffuse_residual = diffuse_residual
        self.is_super_resolution = unet_config.extra_video_channels > 0
        self.goal_channels = unet_config.goal_channels
        if self.goal_channels and not goal_modalities:
            raise ValueError(f"goal_channels={self.goal_channels} need goal_modalities (the goal images they carry).")
        self.low_res_noise_aug_max = low_res_noise_aug_max
        self.low_res_noise_aug_sample = low_res_noise_aug_sample
        self.scheduler = make_scheduler(num_train_timesteps, prediction_type)
        if (grounding.channels if grounding is not None else 0) != unet_config.grounding_channels:
            raise ValueError(f"The U-Net's grounding_channels ({unet_config.grounding_channels}) must be the grounding "
                             f"network's channels ({None if grounding is None else grounding.channels}).")
        if grounding_loss_weight < 0:
            raise ValueError(f"grounding_loss_weight must be >= 0: got {grounding_loss_weight}.")
        self.grounding_loss_weight = grounding_loss_weight
        if grounding_target not in GROUNDING_TARGETS:
            raise ValueError(f"grounding_target must be one of {GROUNDING_TARGETS}: got {grounding_target!r}.")
        self.grounding_target = grounding_target
        self.grounding_target_channels = 2 if grounding_target == "roles" else 1
        if grounding is not None and grounding.channels < self.grounding_target_channels:
            raise ValueError(f"grounding_target={grounding_target!r} needs {self.grounding_target_channels} grounding "
                             f"channels: got {grounding.channels}.")
        if not 0.0 <= grounding_teacher_forcing <= 1.0:
            raise ValueError(f"grounding_teacher_forcing must be in [0, 1]: got {grounding_teacher_forcing}.")
        self.grounding_teacher_forcing = grounding_teacher_forcing
        self.grounding_shared = grounding_shared
        self.state_channels = unet_config.state_channels
        if self.state_channels and (self.is_super_resolution or self.goal_channels):
            raise ValueError("A world model that plans states (state_channels) supports neither cascade stages nor goal "
                             "channels.")
        self.denoiser = ConditionalDenoiser(VideoUNet(unet_config), text_encoder, unet_config.cond_dim, goal_encoder, perceiver,
                                            grounding)
        self.ema = ExponentialMovingAverage(self.denoiser, ema_decay)
        if autoencoder is not None:
            if self.is_super_resolution:
                raise ValueError("A latent world model (autoencoder) does not support cascade stages.")
            if unet_config.in_channels != autoencoder.vae.config.latent_channels:
                raise ValueError(f"The U-Net's in_channels ({unet_config.in_channels}) must be the autoencoder's latent "
                                 f"channels ({autoencoder.vae.config.latent_channels}).")
            self.autoencoder = autoencoder  # registered only when used: pixel models keep their state dict

    @property
    def is_latent(self) -> bool:
        return hasattr(self, "autoencoder")

    def diffused_shape(self, video_shape: tuple[int, ...]) -> tuple[int, ...]:
        """The shape the U-Net diffuses for a plan video of ``(B, C, T, H, W)``: the same, or its latents', with
        ``state_channels`` more channels."""
        b, c, t, h, w = video_shape
        if self.is_latent:
            f = self.autoencoder.downsampling
            c, h, w = self.autoencoder.vae.config.latent_channels, h // f, w // f
        return (b, c + self.state_channels, t, h, w)

    def _encode(self, future: Tensor, first_frame: Tensor, states: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Frames -> what the U-Net diffuses: the same frames, or a latent model's latents (memoised: training and
        probing read the same dataset frames again and again), with the states (B, T+1, S) as maps (`state_maps`)."""
        if self.is_latent:
            ae = self.autoencoder
            future, first_frame = ae.encode_video(future, memoise=True), ae.encode(first_frame, memoise=True)
        if not self.state_channels:
            return future, first_frame
        maps = self.state_maps(states, future.shape[2] + 1, future.shape[-1])  # (B, S, T+1, h, w)
        return torch.cat([future, maps[:, :, 1:]], 1), torch.cat([first_frame, maps[:, :, 0]], 1)

    def state_maps(self, states: Tensor | None, num_states: int, size: int) -> Tensor:
        """states (B, N, S) -> (B, S, N, size, size) constant maps, checked against ``state_channels``."""
        if states is None or states.dim() != 3 or states.shape[1:] != (num_states, self.state_channels):
            got = None if states is None else tuple(states.shape)
            raise ValueError(f"This world model plans the robot state (state_channels={self.state_channels}): it needs "
                             f"states of shape (B, {num_states}, {self.state_channels}) (the current one first). Got {got}.")
        maps = STATE_MAP_SCALE * states.transpose(1, 2)[..., None, None]
        return maps.expand(-1, -1, -1, size, size).to(torch.float32)

    def constant_state_noise(self, noise: Tensor) -> Tensor:
        """Noise (B, C + S, T, h, w) -> the same with each state map's noise one draw per frame (its top-left value),
        so a state map stays constant through the diffusion: the U-Net then learns the state's path, not to
        reproduce per-position noise that the maps' mean would average away anyway."""
        if not self.state_channels:
            return noise
        c = noise.shape[1] - self.state_channels
        return torch.cat([noise[:, :c], noise[:, c:, :, :1, :1].expand_as(noise[:, c:])], 1)

    def split_states(self, diffused: Tensor) -> tuple[Tensor, Tensor | None]:
        """What the U-Net diffuses (B, C + S, T, h, w) -> the frames' part and the states (B, T, S) (None without)."""
        if not self.state_channels:
            return diffused, None
        c = diffused.shape[1] - self.state_channels
        return diffused[:, :c], diffused[:, c:].mean((-2, -1)).transpose(1, 2) / STATE_MAP_SCALE

    # ---- conditions -------------------------------------------------------------------------------------
    def conditions_for(self, instruction: str, components: list[str]) -> list[str]:
        """The language conditions composed at sampling time for one sample: its components, or the sentence
        (with `compose_whole_instruction`, the components and then the sentence, unless it is the one component)."""
        if self.composition == "monolithic" or not components:
            return [instruction]
        if self.compose_whole_instruction and list(components) != [instruction]:
            return [*components, instruction]
        return list(components)

    def sample_training_conditions(self, instruction: str, components: list[str], rng: random.Random,
                                   goal_modalities: tuple[str, ...] = (), row: int = 0) -> list[Condition]:
        """The hybrid objective's choice of conditions for one training sample (row `row` of the batch)."""
        return self.sampling.sample(instruction, components, rng, goal_modalities, row)

    def encode_conditions(self, condition_lists: list[list[Condition]], use_ema: bool = False,
                          goals: dict[str, Tensor] | None = None) -> tuple[Tensor, Tensor]:
        """Conditions (``None`` = null, str, `GoalRef`) -> tokens ``(B, S, L, D)`` and mask ``(B, S, L)``.

        Rows are padded to the longest list with null slots (mask them out with the component mask).
        Every distinct string and goal image is encoded once per call.
        """
        d = self.denoiser

        def run(name: str):
            module = getattr(d, name)
            if not use_ema:
                return module
            averaged = self.ema.averaged(name + ".")
            return lambda *args: functional_call(module, averaged, args, strict=False)

        null = self.ema.shadow("null_token") if use_ema else d.null_token  # (1, D)
        return encode_condition_table(
            condition_lists, null, run("text_encoder"),
            goal_fn=run("goal_encoder") if hasattr(d, "goal_encoder") else None, goals=goals,
            perceiver_fn=run("perceiver") if hasattr(d, "perceiver") else None,
        )

    def goal_channel_inputs(self, condition_lists: list[list[Condition]], goals: dict[str, Tensor] | None,
                            like: Tensor) -> Tensor | None:
        """With goal channels: per condition slot, its goal image ``(B, S, C_g, H, W)`` (zeros for the null and
        language slots, and for padding); None without goal channels. like: a frame ``(B, C, H, W)`` of what the
        U-Net diffuses: a latent model's goal images are area-averaged down to its latent grid (not in the paper;
        the goal stays in pixel colours, which says where each block ends)."""
        if not self.goal_channels:
            return None
        slots = max(len(row) for row in condition_lists)
        out = like.new_zeros(len(condition_lists), slots, self.goal_channels, *like.shape[-2:])
        for b, row in enumerate(condition_lists):
            for k, c in enumerate(row):
                if isinstance(c, GoalRef):
                    goal = goals[c.modality][c.row]
                    if goal.shape[-2:] != like.shape[-2:]:
                        goal = F.interpolate(goal[None], size=like.shape[-2:], mode="area")[0]
                    out[b, k] = goal
        return out

    @property
    def has_grounding(self) -> bool:
        return hasattr(self.denoiser, "grounding")

    def grounding_maps(self, condition_lists: list[list[Condition]], tokens: Tensor, mask: Tensor, frame: Tensor,
                       use_ema: bool = False) -> Tensor | None:
        """With grounding: per condition slot, its map ``(B, S, G, h, w)`` (zeros for the null and goal slots and for
        padding); None without. tokens ``(B, S, L, D)``, mask ``(B, S, L)``: the slots' encoded conditions;
        frame: the current frame ``(B, 3, H, W)`` in pixels, [-1, 1]."""
        if not self.has_grounding:
            return None
        b, slots = tokens.shape[:2]
        module = self.denoiser.grounding
        net = (lambda *a: functional_call(module, self.ema.averaged("grounding."), a, strict=False)) if use_ema else module
        frames = frame[:, None].expand(b, slots, *frame.shape[1:]).reshape(b * slots, *frame.shape[1:])
        maps = net(frames, tokens.reshape(b * slots, *tokens.shape[2:]), mask.reshape(b * slots, -1))
        is_language = language_slots(condition_lists, slots, maps.device)
        return maps.view(b, slots, *maps.shape[1:]) * is_language[:, :, None, None, None].to(maps.dtype)

    def grounding_inputs(self, maps: Tensor, condition_lists: list[list[Condition]]) -> Tensor:
        """What the U-Net reads of `grounding_maps`' maps ``(B, S, G, h, w)``: the maps, or with teacher forcing their
        target channels as probabilities (still zero for the null and goal slots)."""
        if not self.grounding_teacher_forcing:
            return maps
        slots = maps.shape[1]
        is_language = language_slots(condition_lists, slots, maps.device)
        k = self.grounding_target_channels
        probability = maps[:, :, :k].sigmoid() * is_language[:, :, None, None, None].to(maps.dtype)
        return torch.cat([probability, maps[:, :, k:]], dim=2)

    @torch.no_grad()
    def grounding_canvas(self, frame: Tensor, instructions: list[str], components: list[list[str]],
                         use_ema: bool = True) -> Tensor:
        """Where the instruction says an object leaves and arrives: ``(B, 2, h, w)`` probabilities, channel 0 the
        departure and channel 1 the arrival, the maximum over the sampled language slots (what `shared_canvas`
        shows the U-Net). frame: the current frame ``(B, 3, H, W)`` in pixels, [-1, 1]. Needs
        ``grounding_target="roles"``, whose first two channels have those meanings."""
        if not self.has_grounding or self.grounding_target != "roles":
            raise ValueError("grounding_canvas needs a world model with grounding maps and grounding_target='roles'; "
                             f"this one has grounding={self.has_grounding}, grounding_target={self.grounding_target!r}.")
        conditions = self.sampling_conditions(instructions, components)  # slot 0 the null, slot 1 a language one
        tokens, mask = self.encode_conditions(conditions, use_ema=use_ema)
        maps = self.grounding_maps(conditions, tokens, mask, frame, use_ema=use_ema)  # (B, S, G, h, w) logits
        return self.shared_canvas(maps, conditions)[:, 1, :2].sigmoid()  # the maximum of logits is that of probabilities

    @staticmethod
    def shared_canvas(maps: Tensor, condition_lists: list[list[Condition]]) -> Tensor:
        """``(B, S, G, h, w)`` -> the same shape, every language slot of a row holding the row's canvas: the
        channel-wise maximum of its language slots' maps (logits: the maximum of the probabilities); zeros elsewhere."""
        slots = maps.shape[1]
        is_language = language_slots(condition_lists, slots, maps.device)[:, :, None, None, None]
        lowest = torch.finfo(maps.dtype).min
        canvas = torch.where(is_language, maps, torch.full_like(maps, lowest)).amax(1, keepdim=True)
        return torch.where(is_language, canvas.expand_as(maps), torch.zeros_like(maps))

    # ---- training ---------------------------------------------------------------------------------------
    def to_target(self, future: Tensor, first_frame: Tensor, low_res: Tensor | None = None) -> Tensor:
        if not self.diffuse_residual:
            return future
        reference = low_res if low_res is not None else first_frame[:, :, None]
        return (future - reference) / 2

    def from_target(self, x0: Tensor, first_frame: Tensor, low_res: Tensor | None = None) -> Tensor:
        reference = low_res if low_res is not None else first_frame[:, :, None]
        out = reference + 2 * x0 if self.diffuse_residual else x0
        if self.is_latent:  # latents are standardised, not in [-1, 1]
            return out
        c = out.shape[1] - self.state_channels  # pixels are clamped to [-1, 1]; normalised states are not
        return torch.cat([out[:, :c].clamp(-1, 1), out[:, c:]], 1)

    def _low_res_context(self, low_res: Tensor | None, level: float | None, generator: torch.Generator | None) -> tuple[Tensor, ...]:
        """A super-resolution stage's extra network inputs: the noise-augmented low-res plan and its level."""
        if not self.is_super_resolution:
            if low_res is not None:
                raise ValueError("low_res was given to a base (not super-resolution) world model.")
            return ()
        if low_res is None:
            raise ValueError("A super-resolution world model needs low_res, the upsampled low-resolution plan (B, C, T, H, W).")
        b, steps = low_res.shape[0], self.scheduler.config.num_train_timesteps
        if level is None:  # training: a random level per sample in [0, max]
            frac = torch.rand(b, generator=generator, device=low_res.device) * self.low_res_noise_aug_max
        else:
            frac = torch.full((b,), float(level), device=low_res.device)
        t_aug = (frac * (steps - 1)).round().long()
        noise = torch.randn(low_res.shape, generator=generator, device=low_res.device)
        augmented = torch.where((t_aug > 0).view(b, 1, 1, 1, 1), self.scheduler.add_noise(low_res, noise, t_aug), low_res)
        return augmented, t_aug

    def loss(self, future: Tensor, first_frame: Tensor, instructions: list[str], components: list[list[str]],
             generator: torch.Generator | None = None, rng: random.Random | None = None,
             goals: dict[str, Tensor] | None = None, low_res: Tensor | None = None,
             chosen: list[list[Condition]] | None = None, states: Tensor | None = None) -> tuple[Tensor, dict]:
        """Hybrid denoising loss. future: (B, C, T, H, W), first_frame: (B, C, H, W), both in [-1, 1].

        states: (B, T+1, S) normalised robot states of the current and the plan frames (``state_channels`` only).

        goals: {modality: (B, 3, H, W)} for the model's goal modalities; low_res: (B, C, T, H, W), the
        upsampled low-resolution plan (super-resolution stages only); chosen: the conditions per sample,
        instead of drawing them (tests; e.g. ``[["move red block", GoalRef("goal_image", 0)], ...]``).
        """
        rng = rng or random.Random(int(torch.randint(0, 2**31 - 1, (1,), generator=generator)))
        b, device = future.shape[0], future.device
        pixel_future, pixel_frame = future, first_frame
        future, first_frame = self._encode(future, first_frame, states)
        x0 = self.to_target(future, first_frame, low_res)
        noise = self.constant_state_noise(torch.randn(x0.shape, generator=generator, device=device))
        t = torch.randint(0, self.scheduler.config.num_train_timesteps, (b,), generator=generator, device=device)
        noisy = self.scheduler.add_noise(x0, noise, t)
        context = self._low_res_context(low_res, None, generator)

        available = tuple(m for m in self.goal_modalities if goals is not None and m in goals)
        if chosen is None:
            chosen = [self.sample_training_conditions(i, c, rng, available, row)
                      for row, (i, c) in enumerate(zip(instructions, components))]
        language = torch.tensor([isinstance(s, str) for row in chosen for s in row], device=device)  # (M,)
        map_target = forced = canvas = shared_loss = None
        if self.has_grounding and bool(language.any()):
            size = first_frame.shape[-1]
            if self.grounding_shared:
                canvas, shared_loss = self._shared_training_canvas(pixel_future, pixel_frame, instructions, components, size)
            else:
                rows = [(k, s) for k, row in enumerate(chosen) for s in row if isinstance(s, str)]
                owner = torch.tensor([k for k, _ in rows], device=device)
                map_target = self._map_targets(pixel_future, pixel_frame, owner, [s for _, s in rows], instructions,
                                               components, size)  # (M_l, K, h, w)
            if self.grounding_teacher_forcing:  # the targets a forced row reads, built only when some row may
                if self.grounding_shared:  # every language pass reads the canvas, whose true target is the sentence's
                    owner = torch.tensor([k for k, row in enumerate(chosen) for _ in row], device=device)
                    whole = [instructions[k] for k in owner.tolist()]
                    forced_target = self._map_targets(pixel_future, pixel_frame, owner, whole, instructions, components, size)
                else:
                    forced_target = torch.zeros(len(language), *map_target.shape[1:], device=device, dtype=map_target.dtype)
                    forced_target[language] = map_target
                use = language & (torch.rand(len(language), generator=generator, device=device) < self.grounding_teacher_forcing)
                forced = (use, forced_target)
        averaged, maps = self._composed_prediction(noisy, t, first_frame, chosen, goals, context, pixel_frame=pixel_frame,
                                                   forced_maps=forced, shared_maps=canvas)

        target = training_target(self.scheduler, x0, noise, t)
        squared = (averaged - target).pow(2)
        if self.motion_loss_weight:  # the frames' change decides where to weigh; the state maps keep weight 1
            c = future.shape[1] - self.state_channels
            weights = motion_weights(future[:, :c], first_frame[:, :c], self.motion_loss_weight)  # (B, 1, T, h, w)
            squared = torch.cat([squared[:, :c] * weights, squared[:, c:]], 1)
        per_sample = squared.flatten(1).mean(1)
        weight = min_snr_weight(self.scheduler, t, self.min_snr_gamma)
        loss = (weight * per_sample).mean()
        info = {"diffusion_loss": loss.item(), "conditions_per_sample": sum(map(len, chosen)) / b}
        if self.state_channels:  # the states' share of the error, unweighted: how well the path is learned
            info["state_loss"] = squared[:, -self.state_channels:].mean().item()
        if maps is not None:
            grounding_loss = shared_loss
            if map_target is not None:
                grounding_loss = F.binary_cross_entropy_with_logits(maps[language, : map_target.shape[1]], map_target)
            if grounding_loss is not None:
                info["grounding_loss"] = grounding_loss.item()
                if self.grounding_loss_weight:
                    loss = loss + self.grounding_loss_weight * grounding_loss
        if self.goal_modalities:
            info["goal_conditions_per_sample"] = sum(isinstance(s, GoalRef) for row in chosen for s in row) / b
        return loss, info

    def _map_targets(self, pixel_future: Tensor, pixel_frame: Tensor, owner: Tensor, conditions: list[str],
                     instructions: list[str], components: list[list[str]], size: int) -> Tensor:
        """The grounding target ``(N, K, size, size)`` of language conditions, condition i conditioning clip owner[i]:
        the change map, or with the roles target the part `condition_role` says the condition names."""
        if self.grounding_target == "change":
            return change_map(pixel_future[owner], pixel_frame[owner], size)
        roles = [condition_role(c, instructions[k], components[k]) for k, c in zip(owner.tolist(), conditions)]
        return role_target(pixel_future[owner], pixel_frame[owner], size, roles)

    def _shared_training_canvas(self, pixel_future: Tensor, pixel_frame: Tensor, instructions: list[str],
                                components: list[list[str]], size: int) -> tuple[Tensor, Tensor]:
        """`grounding_shared` in training: the canvas of every sample's components ``(B, G, h, w)``, whatever subset
        the hybrid objective draws (sampling composes them all), and the components' map loss."""
        rows = [list(c) if c and self.composition == "compositional" else [i] for i, c in zip(instructions, components)]
        tokens, mask = self.encode_conditions(rows)
        maps = self.grounding_maps(rows, tokens, mask, pixel_frame)  # (B, S, G, h, w)
        owner = torch.tensor([k for k, row in enumerate(rows) for _ in row], device=maps.device)
        slot = torch.tensor([j for row in rows for j in range(len(row))], device=maps.device)
        target = self._map_targets(pixel_future, pixel_frame, owner, [c for row in rows for c in row], instructions,
                                   components, size)
        loss = F.binary_cross_entropy_with_logits(maps[owner, slot, : target.shape[1]], target)
        return self.shared_canvas(maps, rows)[:, 0], loss

    def _composed_prediction(self, noisy: Tensor, t: Tensor, first_frame: Tensor, chosen: list[list[Condition]],
                             goals: dict[str, Tensor] | None, context: tuple[Tensor, ...], use_ema: bool = False,
                             pixel_frame: Tensor | None = None, forced_maps: tuple[Tensor, Tensor] | None = None,
                             shared_maps: Tensor | None = None) -> tuple[Tensor, Tensor | None]:
        """The network run once per chosen condition (one flat batch of M rows), averaged per sample (eq. 4 / 7).

        Returns the averaged prediction and, with grounding, the M rows' maps ``(M, G, h, w)`` (else None);
        pixel_frame: the current frame in pixels (what the grounding network reads; default first_frame);
        forced_maps: (rows ``(M,)`` bool, maps ``(M, K, h, w)``): the U-Net reads those rows' first K map channels
        from these maps instead (teacher forcing); shared_maps: ``(B, G, h, w)``, the maps every language row of a
        sample reads instead of its own (`grounding_shared`)."""
        device = noisy.device
        owner = torch.tensor([k for k, row in enumerate(chosen) for _ in row], device=device)  # (M,)
        flat = [s for row in chosen for s in row]
        is_goal = torch.tensor([isinstance(s, GoalRef) for s in flat], dtype=torch.bool, device=device)
        tokens, mask = self.encode_conditions([[s] for s in flat], use_ema=use_ema, goals=goals)  # (M, 1, L, D)
        unet = self._ema_unet if use_ema else self.denoiser.unet
        goal_image = self.goal_channel_inputs([[s] for s in flat], goals, first_frame)  # (M, 1, C_g, H, W) or None
        kwargs = {} if goal_image is None else {"goal_image": goal_image[:, 0]}
        frame = first_frame if pixel_frame is None else pixel_frame
        if shared_maps is not None:
            language = torch.tensor([isinstance(s, str) for s in flat], device=device)
            maps = (shared_maps[owner] * language[:, None, None, None].to(shared_maps.dtype))[:, None]  # (M, 1, G, h, w)
        else:
            maps = self.grounding_maps([[s] for s in flat], tokens, mask, frame[owner], use_ema=use_ema)  # (M, 1, G, h, w)
        if maps is not None:
            unet_maps = self.grounding_inputs(maps, [[s] for s in flat])[:, 0]
            maps = maps[:, 0]
            if forced_maps is not None:
                use, forced = forced_maps
                k = forced.shape[1]
                unet_maps = torch.cat([torch.where(use[:, None, None, None], forced, unet_maps[:, :k]), unet_maps[:, k:]], 1)
            kwargs["grounding"] = unet_maps
        pred = unet(noisy[owner], t[owner], first_frame[owner], tokens[:, 0], mask[:, 0], *(c[owner] for c in context),
                    **kwargs)
        return average_by_group(pred, owner, is_goal, len(chosen)), maps

    @torch.no_grad()
    def denoising_error(self, future: Tensor, first_frame: Tensor, conditions: list[list[Condition]], noise: Tensor,
                        timesteps: Tensor, use_ema: bool = True, goals: dict[str, Tensor] | None = None,
                        guidance_scale: float = 1.0, states: Tensor | None = None) -> Tensor:
        """Per-sample squared error ``(B,)`` of the composed prediction of the diffusion target (v), unweighted.

        The training objective's error for given conditions (a list per sample, averaged as in training),
        noise of shape ``diffused_shape(future.shape)`` and diffusion steps ``(B,)``: with the same noise and steps, two condition
        sets can be compared per sample, e.g. the true instruction against a counterfactual one
        (`benchmarks/tabletop_grounding_probe.py`). Reads the EMA weights by default, as sampling does.
        ``guidance_scale`` w != 1 scores the guided prediction ``null + w * (composed - null)`` instead,
        what a sampling step at that scale is given (the composed prediction is w = 1). ``states`` (B, T+1, S): a
        state-planning model's (as in `loss`).
        """
        if self.is_super_resolution:
            raise ValueError("denoising_error is defined for a base world model, not a super-resolution stage.")
        pixel_frame = first_frame
        future, first_frame = self._encode(future, first_frame, states)
        x0 = self.to_target(future, first_frame)
        noise = self.constant_state_noise(noise)
        noisy = self.scheduler.add_noise(x0, noise, timesteps)
        pred, _ = self._composed_prediction(noisy, timesteps, first_frame, conditions, goals, (), use_ema=use_ema,
                                            pixel_frame=pixel_frame)
        if guidance_scale != 1.0:
            null, _ = self._composed_prediction(noisy, timesteps, first_frame, [[None]] * len(conditions), None, (),
                                                use_ema=use_ema, pixel_frame=pixel_frame)
            pred = compose_predictions(null, pred[:, None], guidance_scale)  # the sampler's guidance, one composed slot
        return (pred - training_target(self.scheduler, x0, noise, timesteps)).pow(2).flatten(1).mean(1)

    # ---- sampling ---------------------------------------------------------------------------------------
    def _ema_unet(self, *args: Tensor, **kwargs: Tensor) -> Tensor:
        return functional_call(self.denoiser.unet, self.ema.averaged("unet."), args, kwargs, strict=False)

    def sampling_conditions(self, instructions: list[str], components: list[list[str]], goal_modalities: tuple[str, ...] = (),
                            use_language: bool = True) -> list[list[Condition]]:
        """Per sample the slot layout [null, l_1..l_N, m_1..m_K] composed at sampling time (eq. 6)."""
        rows = []
        for b, (instruction, comps) in enumerate(zip(instructions, components)):
            language = self.conditions_for(instruction, comps) if use_language else []
            rows.append([None, *language, *(GoalRef(m, b) for m in goal_modalities)])
        if any(len(r) == 1 for r in rows):
            raise ValueError("Sampling needs at least one condition: language (use_language) or a goal modality.")
        return rows

    def sampling_weights(self, conditions: list[list[Condition]], n: int, device) -> Tensor | None:
        """(B, n) weights of each row's composed experts (`component_weights`), or None for the paper's equal ones.

        conditions: `sampling_conditions`' rows [null, l_1..l_N, m_1..m_K]; n: the padded number of experts."""
        if not self.component_weights:
            return None
        weights = torch.zeros(len(conditions), n, device=device)
        for b, row in enumerate(conditions):
            experts = row[1:]
            language = [k for k, s in enumerate(experts) if isinstance(s, str)]
            relative = torch.tensor([self.component_weights[min(i, len(self.component_weights) - 1)]
                                     for i in range(len(language))], device=device)
            weights[b, language] = relative / relative.sum() * len(language) / len(experts)
            weights[b, [k for k in range(len(experts)) if k not in language]] = 1.0 / len(experts)
        return weights

    @torch.no_grad()
    def sample(self, first_frame: Tensor, instructions: list[str], components: list[list[str]], num_frames: int,
               num_inference_steps: int, guidance_scale: float, generator: torch.Generator | None = None,
               noise: Tensor | None = None, use_ema: bool = True, batched: bool = True,
               goals: dict[str, Tensor] | None = None, use_language: bool = True, low_res: Tensor | None = None,
               state: Tensor | None = None, return_states: bool = False) -> Tensor | tuple[Tensor, Tensor]:
        """Imagine the next `num_frames` frames. first_frame: (B, C, H, W) in [-1, 1] -> (B, C, T, H, W).

        goals: {modality: (B, 3, H, W)}: every modality given (and trained) is one more component;
        use_language=False composes the goal components only; low_res: a super-resolution stage's input.
        state: (B, S), the current normalised robot state (needed with ``state_channels``); return_states: also
        return the planned states (B, T, S) of a state-planning model.
        """
        if return_states and not self.state_channels:
            raise ValueError("return_states needs a world model that plans states (state_channels > 0).")
        modalities = tuple(m for m in self.goal_modalities if goals is not None and m in goals)
        pixel_frame = first_frame
        if self.is_latent:  # noise, when given, is in the latent shape: `diffused_shape`
            first_frame = self.autoencoder.encode(first_frame)
        if self.state_channels:
            first_frame = torch.cat([first_frame, self.state_maps(None if state is None else state[:, None], 1,
                                                                  first_frame.shape[-1])[:, :, 0]], 1)
        conditions = self.sampling_conditions(instructions, components, modalities, use_language)
        tokens, token_mask = self.encode_conditions(conditions, use_ema=use_ema, goals=goals)  # (B, S, L, D)
        n = tokens.shape[1] - 1
        component_mask = torch.zeros(len(conditions), n, dtype=torch.bool, device=first_frame.device)
        for b, row in enumerate(conditions):
            component_mask[b, : len(row) - 1] = True
        component_weights = self.sampling_weights(conditions, n, first_frame.device)
        c, h, w = first_frame.shape[1:]
        context = self._low_res_context(low_res, self.low_res_noise_aug_sample, generator) if self.is_super_resolution else ()
        goal_image = self.goal_channel_inputs(conditions, goals, first_frame)  # (B, S, C_g, H, W) or None
        maps = self.grounding_maps(conditions, tokens, token_mask, pixel_frame, use_ema=use_ema)  # (B, S, G, h, w) or None
        if maps is not None:
            if self.grounding_shared:
                maps = self.shared_canvas(maps, conditions)
            maps = self.grounding_inputs(maps, conditions)
        slot_inputs = {name: v for name, v in (("goal_image", goal_image), ("grounding", maps)) if v is not None}
        sampler = VideoSampler(self.scheduler, num_inference_steps, guidance_scale)
        shape = (first_frame.shape[0], c, num_frames, h, w)
        if self.state_channels:  # the state maps' initial noise is constant per frame, as in training
            noise = noise if noise is not None else torch.randn(shape, generator=generator, device=first_frame.device)
            noise = self.constant_state_noise(noise)
        x0 = sampler.sample(
            self._ema_unet if use_ema else self.denoiser.unet,
            first_frame, tokens, token_mask, component_mask,
            shape=shape, generator=generator, noise=noise, batched=batched,
            context=context, slot_inputs=slot_inputs or None, component_weights=component_weights,
        )
        plan, states = self.split_states(self.from_target(x0, first_frame, low_res))
        if self.is_latent:
            plan = self.autoencoder.decode_video(plan)
        return (plan, states) if return_states else plan

    @torch.no_grad()
    def update_ema(self) -> None:
        self.ema.update(self.denoiser)
