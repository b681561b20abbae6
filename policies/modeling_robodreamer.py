"""RoboDreamer as a LeRobot policy: plan by imagining a short video, act by inverse dynamics, re-plan.

`RoboDreamerPolicy` owns the LeRobot contract (batch keys, shapes, the action queue, EMA updates, the
imagined-video hook of `lerobot-eval`); the maths lives in `lerobot_robodreamer` (world model, U-Net,
sampler, guidance, inverse dynamics, planner).

Batch contract (after the pre-processor):
- training: ``<camera>: (B, K+1, C, H, W)`` in [0, 1] at offsets ``0, s, 2s, ..., K*s`` (s = frame_stride,
  K = plan_frames); ``observation.state: (B, K+1, S)``; ``action: (B, K*s, A)`` with ``action_is_pad``;
  ``task: list[str]``; ``robodreamer_components: list[list[str]]``. With goal modalities taken from the
  episode's last frame, the camera and the state have one more entry, ``K+2``: the goal (dropped here).
- inference: ``<camera>: (B, C, H, W)``, ``observation.state: (B, S)``, ``task``, components.
- goal modalities (optional): ``robodreamer_goal_image (B, 3, H, W)`` in [0, 1] and
  ``robodreamer_goal_sketch (B, 1, H, W)`` from the pre-processor; without the pre-processor, the policy
  finds the goal image itself (``observation.goal_image`` etc., see `find_goal_image`). At inference a
  missing goal image means planning from language alone, exactly as without goal modalities.

Super-resolution cascade: a stage-k checkpoint (``cascade_stage=k``) trains like any other, on frames at its
``image_size``, conditioned on them downsampled to stage k-1's size and upsampled back. A base checkpoint
with ``super_resolution_paths`` loads those stage checkpoints (`from_pretrained`, lazily, outside its own
state dict) and runs them after its own plan at inference.
"""

from __future__ import annotations

import logging
from collections import deque

import numpy as np
import torch
import torch.nn.functional as F
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from lerobot_robodreamer.cascade import check_stage_chain, low_res_condition, refine_plan
from lerobot_robodreamer.frame_autoencoder import FrameAutoencoder
from lerobot_robodreamer.gripper_prior import hold_gripper, instruction_verb
from lerobot_robodreamer.grounding import GroundingMap
from lerobot_robodreamer.image_conditioning import goal_sketch, make_goal_encoder, sketch_to_encoder_input
from lerobot_robodreamer.inverse_dynamics import InverseDynamicsModel, StateInverseDynamics
from lerobot_robodreamer.perceiver import PerceiverResampler
from lerobot_robodreamer.plan_verifier import PlanVerifier
from lerobot_robodreamer.planner import RoboDreamerPlanner, prepare_frames
from lerobot_robodreamer.stall import StallDetector
from lerobot_robodreamer.text_encoding import make_text_encoder
from lerobot_robodreamer.video_unet import VideoUNetConfig
from lerobot_robodreamer.world_model import VideoWorldModel

from .configuration_robodreamer import RoboDreamerConfig
from .model_card import robodreamer_model_card
from .processor_robodreamer import COMPONENTS_KEY, GOAL_IMAGE_KEY, GOAL_SKETCH_KEY, find_goal_image, parse_cached

PREDICTED_VIDEO_MIN_SIZE = 128  # imagined plans are upscaled (nearest) to at least this for viewing
IDM_INSTRUCTION_BUCKETS = 1024  # idm_instruction: hashed word buckets (the benchmark has 20 words, RT-1 a few hundred)


class RoboDreamerPolicy(PreTrainedPolicy):
    config_class = RoboDreamerConfig
    name = "robodreamer"

    def __init__(self, config: RoboDreamerConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.planner = build_planner(config)
        self.last_predicted_latents: Tensor | None = None
        # Super-resolution stages: a plain list, not submodules, so they stay out of this checkpoint.
        self._super_resolution: list[RoboDreamerPolicy] | None = None
        self.reset()

    # ---- LeRobot contract -------------------------------------------------------------------------------
    def get_optim_params(self) -> list[torch.nn.Parameter]:
        """The parameters of the networks in `train_parts` (all of them by default)."""
        parts = [getattr(self.planner, part) for part in self.config.train_parts]
        return [p for part in parts for p in part.parameters() if p.requires_grad]

    def reset(self) -> None:
        """Clear the action queue (the next select_action plans anew), the plan `track_plan` follows and, with
        ``plan_noise="episode"``, the episode's plan noise."""
        self._action_queue: deque[Tensor] = deque()
        self._episode_noise: Tensor | None = None
        self._tracked_plan: Tensor | None = None  # track_plan: the plan being followed, (B, C, T, H, W)
        self._tracked_states: Tensor | None = None  # and, with plan_states, its planned states (B, T, S)
        self._tracked_steps = 0  # how many of its steps the loop has taken
        cfg = self.config
        self._stall = (StallDetector(cfg.stall_replan_steps, cfg.stall_replan_distance, cfg.stall_gripper_closed_above)
                       if cfg.stall_replan_steps else None)  # re-plan when the loop stalls (not in the paper)
        self._releasing: Tensor | None = None  # (B,) steps left of a release after a carry's stall (stall_release_*)

    def update(self) -> None:
        """Called by lerobot-train after every optimizer step: keep the EMA weights used for sampling."""
        if "world_model" in self.config.train_parts:
            self.planner.world_model.update_ema()

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        cfg = self.config
        key = cfg.camera_key
        images = self._require(batch, key)
        expected_t = cfg.plan_frames + 1 + int(cfg.goal_from_last_frame)
        if images.dim() != 5 or images.shape[1] != expected_t:
            goal = " and the episode's last frame (the goal image)" if cfg.goal_from_last_frame else ""
            raise ValueError(
                f"{key} must be (B, {expected_t}, C, H, W) in training (the current frame and {cfg.plan_frames} "
                f"future frames every {cfg.frame_stride} steps{goal}). Got {tuple(images.shape)}."
            )
        self._check_image_shape(key, images.shape[-3:])
        k1 = cfg.plan_frames + 1
        frames = prepare_frames(images[:, :k1], cfg.image_size)  # (B, K+1, C, S, S) in [-1, 1]; goal frame dropped
        loss, info = frames.new_zeros(()), {}
        if "world_model" in cfg.train_parts:  # an IDM-only stage needs neither goals nor instructions
            goals = self._goal_inputs(batch, required=True)
            first, future = frames[:, 0], frames[:, 1:].transpose(1, 2)  # (B, C, S, S), (B, C, K, S, S)
            tasks, components = self._tasks_and_components(batch, images.shape[0])
            low_res = low_res_condition(future, cfg.cascade_resolutions[cfg.cascade_stage - 1]) if cfg.is_super_resolution else None
            states = self._require(batch, OBS_STATE)[:, :k1] if cfg.plan_states else None
            loss, info = self.planner.world_model.loss(future, first, tasks, components, goals=goals, low_res=low_res,
                                                       states=states)
        if "state_inverse_dynamics" in cfg.train_parts:  # the reader of planned states (not in the paper)
            state_loss = self.planner.state_inverse_dynamics_loss(
                self._require(batch, OBS_STATE)[:, :k1], self._require(batch, ACTION), batch.get(f"{ACTION}_is_pad"),
                max_goal_gap=cfg.idm_goal_gap)
            info["state_idm_loss"] = state_loss.item()
            loss = loss + cfg.idm_loss_weight * state_loss
        if "inverse_dynamics" in cfg.train_parts:
            states = self._require(batch, OBS_STATE)[:, :k1]
            actions = self._require(batch, ACTION)
            instructions = self._tasks_and_components(batch, images.shape[0])[0] if cfg.idm_instruction else None
            if cfg.idm_plan_target_key:  # recorded plan frames and their labels (not in the paper)
                k = cfg.plan_frames
                targets = prepare_frames(self._require(batch, cfg.idm_plan_target_key)[:, :k], cfg.image_size)
                gaps = self._require(batch, f"{cfg.idm_plan_target_key}_gap")[:, :k].reshape(images.shape[0], k)
                weights = None
                if cfg.idm_plan_target_aligned_only:  # (B, K+1): only aligned plans teach
                    weights = self._require(batch, f"{cfg.idm_plan_target_key}_aligned")[:, :k].reshape(images.shape[0], k)
                idm_loss = self.planner.plan_target_inverse_dynamics_loss(
                    frames[:, :k], targets, gaps.round().long(), states, actions, batch.get(f"{ACTION}_is_pad"),
                    instructions=instructions, weights=weights)
            else:
                idm_loss = self.planner.inverse_dynamics_loss(frames, states, actions, batch.get(f"{ACTION}_is_pad"),
                                                              plan_noise=cfg.idm_plan_noise, max_goal_gap=cfg.idm_goal_gap,
                                                              instructions=instructions)
            info["idm_loss"] = idm_loss.item()
            if cfg.idm_imagined_plan_weight > 0:  # the IDM on this world model's own plans (not in the paper)
                tasks, components = self._tasks_and_components(batch, images.shape[0])
                imagined = self.planner.imagined_inverse_dynamics_loss(
                    frames[:, 0], states[:, 0], actions, batch.get(f"{ACTION}_is_pad"), tasks, components,
                    plan_frame=cfg.idm_imagined_plan_frame, num_frames=cfg.plan_frames, num_inference_steps=cfg.num_inference_steps,
                    guidance_scale=cfg.guidance_scale, use_ema=cfg.sample_with_ema, batched=cfg.batched_guidance,
                    **self._plan_conditions(batch))
                info["idm_imagined_loss"] = imagined.item()
                idm_loss = idm_loss + cfg.idm_imagined_plan_weight * imagined
            loss = loss + cfg.idm_loss_weight * idm_loss
        return loss, info

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], noise: Tensor | None = None,
                             generator: torch.Generator | None = None) -> Tensor:
        """Plan from the current observation: (B, replan_every, A) normalised actions ((B, frame_stride, A) with
        ``track_plan``, which keeps the plan and reads the rest of its actions in later `select_action` calls)."""
        cfg = self.config
        image, state = self._current_observation(batch)
        tasks, components = self._tasks_and_components(batch, image.shape[0])
        frame = prepare_frames(image, cfg.image_size)
        if noise is None and cfg.plan_noise == "episode":
            noise = self._episode_plan_noise(frame, generator)
        sampling = dict(generator=generator, use_ema=cfg.sample_with_ema, batched=cfg.batched_guidance)
        num_actions = 0 if cfg.track_plan else cfg.replan_every  # track_plan reads the plan itself, below
        actions, video, planned_states = self.planner.plan(
            frame, state, tasks, components,
            num_actions=num_actions, num_frames=cfg.plan_frames,
            num_inference_steps=cfg.num_inference_steps, guidance_scale=cfg.guidance_scale,
            noise=noise, samples=cfg.plan_samples, select=cfg.plan_select, **sampling, **self._plan_conditions(batch),
        )
        actions_video = video  # the plan the actions are read from (the base stage's or the cascade's last)
        for stage in self.super_resolution_stages():  # the cascade: refine the plan stage by stage
            scfg = stage.config
            stage.to(image.device)
            frame = prepare_frames(image, scfg.image_size)
            video = refine_plan(stage.planner.world_model, video, frame, tasks, components, scfg.num_inference_steps,
                                scfg.guidance_scale, **sampling, **stage._plan_conditions(batch))
            if cfg.cascade_actions_from == "last":
                actions = stage.planner.actions_from_plan(frame, video, state, num_actions, tasks)
                actions_video = video
        if cfg.track_plan:  # the first actions, like the later ones, from the real frame and the plan's next frame
            self._tracked_plan, self._tracked_steps = actions_video, 0
            self._tracked_states = planned_states
            actions = self._follow_tracked_plan(batch)
        if cfg.save_predicted_video:
            self.last_predicted_latents = video  # (B, C, T, H, W); lerobot-eval concatenates on dim 2
        return actions

    def _episode_plan_noise(self, frame: Tensor, generator: torch.Generator | None) -> Tensor:
        """The initial plan noise of this episode, drawn at its first plan: ``diffused_shape`` of (B, C, K, S, S)."""
        shape = self.planner.world_model.diffused_shape((frame.shape[0], frame.shape[1], self.config.plan_frames,
                                                         *frame.shape[-2:]))
        if self._episode_noise is None or tuple(self._episode_noise.shape) != tuple(shape):
            self._episode_noise = torch.randn(shape, generator=generator, device=frame.device)
        return self._episode_noise

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], noise: Tensor | None = None,
                      generator: torch.Generator | None = None) -> Tensor:
        """One action per environment, (B, A); plans again every `replan_every` steps (closed loop)."""
        self.eval()
        if self._stall is not None and self._stall.observe(self._current_observation(batch)[1]):
            self._action_queue.clear()  # a stall where no demonstration stalls: imagine a new plan now
            self._tracked_plan = None
            if self.config.stall_release_distance > 0:  # a stall after a carry: every demonstration releases there
                carried = self._stall.stalled_rows & self._stall.carried(self.config.stall_release_distance)
                if self.config.apply_held_gripper and self.config.held_gripper:  # a held verb keeps its command
                    carried &= torch.tensor([v not in self.config.held_gripper for v in self._row_verbs(batch, carried.shape[0])],
                                            device=carried.device)
                left = torch.where(carried, self.config.stall_replan_steps, 0)
                self._releasing = left if self._releasing is None else torch.maximum(self._releasing, left)
        if not self._action_queue:
            if self.plans_next_step():
                chunk = self.predict_action_chunk(batch, noise=noise, generator=generator)
            else:
                chunk = self._follow_tracked_plan(batch)
            if self.config.apply_held_gripper and self.config.held_gripper:  # the gripper prior (not in the paper)
                chunk = hold_gripper(chunk, self._row_verbs(batch, chunk.shape[0]), self.config.held_gripper)
            self._action_queue.extend(chunk.transpose(0, 1))
        action = self._action_queue.popleft()
        if self._releasing is not None and bool((self._releasing > 0).any()):
            action = action.clone()
            action[self._releasing.to(action.device) > 0, -1] = self.config.stall_release_gripper
            self._releasing = (self._releasing - 1).clamp(min=0)
        if self._stall is not None:
            self._stall.acted(action)
        return action

    def _row_verbs(self, batch: dict[str, Tensor], n: int) -> list[str | None]:
        """Each row's instruction verb, from its parsed components (what the gripper prior is keyed by)."""
        return [instruction_verb(c) for c in self._tasks_and_components(batch, n)[1]]

    def plans_next_step(self) -> bool:
        """Whether the next `select_action` imagines a new plan (otherwise it reads queued actions or, with
        ``track_plan``, the next frame of the plan it follows)."""
        if self._action_queue:
            return False
        cfg = self.config
        return not cfg.track_plan or self._tracked_plan is None or \
            self._tracked_steps >= cfg.replan_every

    def tracked_plan_target(self, steps: int) -> tuple[Tensor, Tensor]:
        """``track_plan``: the plan frame the inverse dynamics reads `steps` control steps after the followed plan was
        made, and how many plan frames ahead of the robot it is: ((B, C, H, W) in [-1, 1], (B,) long)."""
        if self._tracked_plan is None:
            raise RuntimeError("No plan is being followed: tracked_plan_target needs track_plan and a plan made.")
        index, gap = self._tracked_index(steps)
        return self._tracked_plan[:, :, index], gap

    def _tracked_index(self, steps: int) -> tuple[int, Tensor]:
        """(the followed plan's frame index read `steps` steps after it was made, (B,) long: how many frames ahead)."""
        last = self._tracked_plan.shape[2] - 1
        passed = steps // self.config.frame_stride  # plan frames the robot has reached
        index = min(passed + self.config.plan_lookahead, last)
        # Plan frame `index` shows step (index + 1) * frame_stride of the plan; the robot is at step
        # passed * frame_stride (or a little after it), so the target is this many frames ahead (read with idm_gap_input).
        gap = torch.full((self._tracked_plan.shape[0],), index + 1 - passed, dtype=torch.long,
                         device=self._tracked_plan.device)
        return index, gap

    @torch.no_grad()
    def _follow_tracked_plan(self, batch: dict[str, Tensor]) -> Tensor:
        """``track_plan``: (B, track_read_every, A) normalised actions from (the real current frame and state, the
        followed plan's next frame), read by the inverse dynamics that made the plan's first actions: the first
        ``track_read_every`` (default: all frame_stride) of the actions it predicts towards that frame."""
        cfg = self.config
        image, state = self._current_observation(batch)
        stages = self.super_resolution_stages()
        reader = stages[-1] if stages and cfg.cascade_actions_from == "last" else self
        frame = prepare_frames(image, reader.config.image_size)
        index, gap = self._tracked_index(self._tracked_steps)
        target = self._tracked_plan[:, :, index]  # (B, C, H, W)
        read_every = cfg.track_read_every or cfg.frame_stride
        self._tracked_steps += read_every
        if cfg.act_from == "states":  # the planned state of the same plan frame, read by the state IDM
            return self.planner.state_inverse_dynamics(state, self._tracked_states[:, index], gap)[:, :read_every]
        tasks = self._tasks_and_components(batch, frame.shape[0])[0] if cfg.idm_instruction else None
        return reader.planner.inverse_dynamics(frame, target, state, gap, tasks)[:, :read_every]

    def generate_model_card(self, *args, **kwargs):
        """LeRobot's card template, with what RoboDreamer is and the paper link (see model_card.py)."""
        return robodreamer_model_card(self, *args, **kwargs)

    def decode_predicted_latents(self, plans: Tensor) -> np.ndarray:
        """Imagined plans (B, C, T, H, W) in [-1, 1] -> the first environment's video (T, H', W', 3) uint8."""
        video = plans[0].transpose(0, 1).float()  # (T, C, H, W)
        scale = max(1, PREDICTED_VIDEO_MIN_SIZE // video.shape[-1])
        if scale > 1:
            video = F.interpolate(video, scale_factor=scale, mode="nearest")
        video = ((video.clamp(-1, 1) + 1) * 127.5).round().to(torch.uint8)
        return video.permute(0, 2, 3, 1).cpu().numpy()

    @classmethod
    def _load_as_safetensor(cls, model: "RoboDreamerPolicy", model_file: str, map_location: str, strict: bool):
        """LeRobot's loading, except for a stage that changes the architecture of a part it trains.

        ``--policy.path=<checkpoint> --policy.train_parts=[<part>]`` with overrides that change that part's shapes:
        - the inverse dynamics at a new plan layout (``--policy.frame_stride=4``: its action head's last layer);
        - a new world model (e.g. ``--policy.latent_world_model=true``), keeping the checkpoint's inverse dynamics;
        - a world model that also plans states (``--policy.plan_states=true``): its U-Net gains state channels.
        The checkpoint's tensors that fit are loaded; a weight that only gained input channels keeps its trained
        ones and starts the new ones at zero; a tensor that also gained output channels (no dimension shrank) keeps
        its trained block and starts the rest from its initialisation; other tensors of another shape start from their initialisation,
        with a warning naming them. A shape mismatch in a part the stage does not train is an error naming the
        tensors. Tensors the checkpoint lacks (a new autoencoder) keep what the config built.
        """
        from safetensors import safe_open
        from safetensors.torch import load_file

        expected = model.state_dict()
        with safe_open(model_file, framework="pt") as f:
            stored = {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}
        mismatched = sorted(k for k, shape in stored.items() if k in expected and shape != tuple(expected[k].shape))
        if not mismatched:
            return super()._load_as_safetensor(model, model_file, map_location, strict)
        trained = tuple(f"planner.{part}." for part in model.config.train_parts)
        frozen = [k for k in mismatched if not k.startswith(trained)]
        if frozen:
            raise ValueError(
                f"{model_file} holds tensors of other shapes than this config builds: "
                + ", ".join(f"{k} {stored[k]} vs {tuple(expected[k].shape)}" for k in frozen[:4])
                + f". Only a part this stage trains may change shape (train_parts={list(model.config.train_parts)}), "
                "e.g. --policy.train_parts=[inverse_dynamics] with a new frame_stride."
            )
        loaded = load_file(model_file, device="cpu")
        state = {k: v for k, v in loaded.items() if k not in mismatched and k in expected}
        widened = [k for k in mismatched if _has_more_input_channels(loaded[k], expected[k])]
        for k in widened:
            # More input channels (e.g. grounding_channels, appended last): the trained weights keep the old
            # channels and the new ones start at zero, so the stage starts from the checkpoint's function.
            state[k] = torch.zeros_like(expected[k])
            state[k][:, : loaded[k].shape[1]] = loaded[k]
        grown = [k for k in mismatched if k not in widened and _only_grew(loaded[k], expected[k])]
        for k in grown:
            # More output channels (plan_states' U-Net output, appended last): the trained block is kept and the new
            # rows keep their initialisation (zeros for the U-Net's output conv, identity for its temporal conv).
            state[k] = expected[k].clone()
            state[k][tuple(slice(0, n) for n in loaded[k].shape)] = loaded[k]
        widened += grown
        fresh = [k for k in mismatched if k not in widened]
        model.load_state_dict(state, strict=False)
        logging.getLogger(__name__).warning(
            "The checkpoint's %s has another architecture: %d tensors start from their initialisation (%s), %d keep "
            "their trained weights on their old input channels and zeros on the new ones (%s), the rest come from the "
            "checkpoint", " and ".join(sorted({k.split(".")[1] for k in mismatched})), len(fresh),
            ", ".join(fresh[:8]) + (" ..." if len(fresh) > 8 else ""), len(widened), ", ".join(widened[:8]))
        return model

    # ---- input checks -----------------------------------------------------------------------------------
    @staticmethod
    def _require(batch: dict, key: str) -> Tensor:
        if key not in batch:
            raise KeyError(f"RoboDreamer expects {key!r} in the batch; it has {sorted(k for k in batch if isinstance(k, str))}.")
        return batch[key]

    def _current_observation(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """An inference batch -> its checked camera image (B, C, H, W) in [0, 1] and state (B, S)."""
        key = self.config.camera_key
        image = self._require(batch, key)
        if image.dim() == 5:  # (B, 1, C, H, W) from a one-step observation history
            image = image[:, -1]
        if image.dim() != 4:
            raise ValueError(f"{key} must be (B, C, H, W) at inference. Got {tuple(image.shape)}.")
        self._check_image_shape(key, image.shape[-3:])
        state = self._require(batch, OBS_STATE)
        state = state[:, -1] if state.dim() == 3 else state
        if not torch.isfinite(state).all():
            raise ValueError(f"{OBS_STATE} has non-finite values (NaN or inf): {state.tolist()}")
        return image, state

    def _check_image_shape(self, key: str, chw: torch.Size) -> None:
        expected = tuple(self.config.image_features[key].shape)
        if tuple(chw) != expected:
            raise ValueError(f"{key} has frames of shape {tuple(chw)}; this policy was configured for {expected} (C, H, W).")

    # ---- multimodal goals and the cascade ----------------------------------------------------------------
    def _goal_inputs(self, batch: dict, required: bool = False) -> dict[str, Tensor] | None:
        """{modality: (B, 3, S, S) in [-1, 1]} for the configured goal modalities, or None without a goal image."""
        cfg = self.config
        if not cfg.goal_modalities:
            return None
        goal = batch.get(GOAL_IMAGE_KEY)
        if goal is None:  # called without the pre-processor: the same lookup as its step
            goal = find_goal_image(batch, cfg.camera_key, cfg.goal_image_key, cfg.plan_frames, cfg.goal_from_last_frame)
        if goal is None:
            if required:
                raise KeyError(
                    f"goal_modalities={cfg.goal_modalities} need a goal image in training: the episode's last frame "
                    f"({cfg.camera_key} with {cfg.plan_frames + 2} frames) or {cfg.goal_image_key!r}."
                )
            return None
        goals = {}
        if "goal_image" in cfg.goal_modalities:
            goals["goal_image"] = prepare_frames(goal, cfg.image_size)
        if "goal_sketch" in cfg.goal_modalities:
            sketch = batch.get(GOAL_SKETCH_KEY)
            if sketch is None:
                sketch = goal_sketch(goal, cfg.sketch_canny_low, cfg.sketch_canny_high)
            goals["goal_sketch"] = sketch_to_encoder_input(prepare_frames(sketch.to(goal.device), cfg.image_size))
        return goals

    def _plan_conditions(self, batch: dict) -> dict:
        """The components composed at inference (`plan_with`): language and the goals the batch brings."""
        plan_with = self.config.plan_with
        goals = self._goal_inputs(batch)
        goals = {m: g for m, g in goals.items() if m in plan_with} if goals else None
        use_language = "language" in plan_with or not goals  # no goal image: language, as without goals
        return {"goals": goals or None, "use_language": use_language}

    def super_resolution_stages(self) -> list["RoboDreamerPolicy"]:
        """The stage 1, 2, ... policies of `super_resolution_paths`, loaded on first use and checked."""
        if self._super_resolution is None:
            cfg = self.config
            stages = []
            for path in cfg.super_resolution_paths:
                try:
                    stage_cfg = PreTrainedConfig.from_pretrained(path)
                except (OSError, FileNotFoundError) as err:
                    raise OSError(f"Could not load the super-resolution stage {path!r}: expected a pretrained_model folder.") from err
                if not isinstance(stage_cfg, RoboDreamerConfig):
                    raise ValueError(f"{path!r} holds a {type(stage_cfg).__name__}, not a RoboDreamer checkpoint.")
                stage_cfg.device = cfg.device  # run where the base runs, whatever device the stage was trained on
                # strict: a stage whose weights do not match its config must fail here, not plan from random weights
                stages.append(RoboDreamerPolicy.from_pretrained(path, config=stage_cfg, strict=True).eval())
            check_stage_chain(cfg.image_size, cfg.plan_frames, cfg.frame_stride, [s.config for s in stages])
            self._super_resolution = stages
        return self._super_resolution

    def _tasks_and_components(self, batch: dict, batch_size: int) -> tuple[list[str], list[list[str]]]:
        tasks = batch.get("task")
        if tasks is None:
            raise KeyError("RoboDreamer expects 'task' (the instruction, list[str]) in the batch.")
        tasks = [tasks] if isinstance(tasks, str) else list(tasks)
        if len(tasks) != batch_size:
            raise ValueError(f"'task' has {len(tasks)} entries for a batch of {batch_size}.")
        for i, t in enumerate(tasks):
            if not isinstance(t, str) or not t.strip():
                raise ValueError(f"task[{i}] is empty: RoboDreamer needs a non-empty instruction per sample. Got {t!r}.")
        components = batch.get(COMPONENTS_KEY)
        if components is None:  # called without the pre-processor: parse here, same parser
            components = [parse_cached(t) for t in tasks]
        return tasks, [list(c) for c in components]


def _has_more_input_channels(stored: Tensor, built: Tensor) -> bool:
    """Whether a built weight is a stored one with more input channels (dim 1), every other dim the same."""
    return (stored.ndim == built.ndim >= 2 and stored.shape[1] < built.shape[1]
            and stored.shape[:1] + stored.shape[2:] == built.shape[:1] + built.shape[2:])


def _only_grew(stored: Tensor, built: Tensor) -> bool:
    """Whether a built tensor is a stored one grown in some dimensions (none shrank, the same number of dims)."""
    return stored.ndim == built.ndim and all(s <= b for s, b in zip(stored.shape, built.shape))


def build_planner(config: RoboDreamerConfig) -> RoboDreamerPlanner:
    """All the networks of a RoboDreamer policy, from its config."""
    autoencoder = None
    if config.latent_world_model:
        autoencoder = FrameAutoencoder(config.autoencoder_channels, config.autoencoder_latent_channels,
                                       config.image_size, config.autoencoder_path)
    unet_config = VideoUNetConfig(
        in_channels=config.autoencoder_latent_channels if autoencoder is not None else 3,
        channels=tuple(config.unet_channels),
        attention_levels=tuple(config.attention_levels),
        res_blocks_per_level=config.res_blocks_per_level,
        cond_dim=config.cond_dim,
        attention_heads=config.attention_heads,
        temporal_attention=config.temporal_attention,
        norm_groups=config.norm_groups,
        extra_video_channels=3 if config.is_super_resolution else 0,
        noise_level_conditioning=config.is_super_resolution,
        goal_channels=3 if config.goal_image_channels else 0,  # the sketch enters as 3 channels too (HWC3)
        grounding_channels=config.grounding_channels,
        state_channels=config.robot_state_feature.shape[0] if config.plan_states else 0,
    )
    text_encoder = make_text_encoder(
        config.text_encoder, config.cond_dim, config.text_encoder_path, config.text_vocab_size, config.text_max_tokens,
        config.text_ngrams,
    )
    goal_encoder = None
    if config.goal_modalities:
        goal_encoder = make_goal_encoder(config.image_condition_encoder, config.goal_modalities, config.cond_dim,
                                         config.image_size, config.image_condition_encoder_path,
                                         config.image_condition_channels, config.goal_token_norm)
    perceiver = None
    if config.use_perceiver:
        perceiver = PerceiverResampler(config.cond_dim, config.perceiver_latents, config.perceiver_layers,
                                       config.attention_heads)
    grounding = None
    if config.grounding_channels:
        grounding = GroundingMap(config.cond_dim, config.grounding_channels, config.grounding_width,
                                 downsampling=autoencoder.downsampling if autoencoder is not None else 1)
    world_model = VideoWorldModel(
        unet_config,
        text_encoder,
        num_train_timesteps=config.num_train_timesteps,
        prediction_type=config.prediction_type,
        min_snr_gamma=config.min_snr_gamma,
        composition=config.composition,
        whole_instruction_prob=config.whole_instruction_prob,
        condition_dropout_prob=config.condition_dropout_prob,
        max_training_components=config.max_training_components,
        compose_whole_instruction=config.compose_whole_instruction,
        component_weights=tuple(config.component_weights),
        diffuse_residual=config.diffuse_residual,
        motion_loss_weight=config.motion_loss_weight,
        ema_decay=config.ema_decay,
        goal_encoder=goal_encoder,
        perceiver=perceiver,
        goal_modalities=config.goal_modalities,
        goal_condition_prob=config.goal_condition_prob,
        goal_only_prob=config.goal_only_prob,
        low_res_noise_aug_max=config.low_res_noise_aug_max,
        low_res_noise_aug_sample=config.low_res_noise_aug_sample,
        autoencoder=autoencoder,
        grounding=grounding,
        grounding_loss_weight=config.grounding_loss_weight,
        grounding_target=config.grounding_target,
        grounding_teacher_forcing=config.grounding_teacher_forcing,
        grounding_shared=config.grounding_shared,
    )
    inverse_dynamics = InverseDynamicsModel(
        state_dim=config.robot_state_feature.shape[0],
        action_dim=config.action_feature.shape[0],
        actions_per_pair=config.frame_stride,
        hidden_dim=config.idm_hidden_dim,
        pretrained_path=config.idm_pretrained_path,
        backbone=config.idm_backbone,
        max_gap=config.idm_goal_gap if config.idm_gap_input else None,
        keypoints=config.idm_keypoints,
        image_size=config.image_size,
        instruction_buckets=IDM_INSTRUCTION_BUCKETS if config.idm_instruction else 0,
    )
    state_inverse_dynamics = None
    if config.plan_states:
        state_inverse_dynamics = StateInverseDynamics(config.robot_state_feature.shape[0], config.action_feature.shape[0],
                                                      config.frame_stride, config.idm_hidden_dim, config.plan_frames)
    verifier = None
    if config.plan_select == "verifier":  # its weights come from `robodreamer-train-verifier`, not lerobot-train
        verifier = PlanVerifier(image_size=config.image_size, width=config.verifier_width, dim=config.verifier_dim)
    return RoboDreamerPlanner(world_model, inverse_dynamics, config.frame_stride, state_inverse_dynamics, verifier)
