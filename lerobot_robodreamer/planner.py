"""The planner: imagine a video plan with the world model, then read actions off it with inverse dynamics.

Training uses real data for both parts (the video model regresses the future frames of the dataset; the
inverse-dynamics model regresses the actions between real consecutive frames), as in the paper. Optionally (not in
the paper) the inverse dynamics also learns from the world model's own imagined plans.
At inference the inverse dynamics reads the imagined frames; the robot state of the first pair is the
real current state and, for later pairs, the current state again (the imagined future has no state).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lerobot_robodreamer.grounding import map_agreement
from lerobot_robodreamer.inverse_dynamics import InverseDynamicsModel, StateInverseDynamics
from lerobot_robodreamer.plan_verifier import PlanVerifier
from lerobot_robodreamer.world_model import VideoWorldModel


def prepare_frames(images: Tensor, size: int) -> Tensor:
    """Camera images in [0, 1], ``(..., C, H, W)`` -> ``(..., C, size, size)`` in [-1, 1].

    The one image transform of the model, used in training and at inference alike.
    """
    lead = images.shape[:-3]
    flat = images.reshape(-1, *images.shape[-3:]).float()
    if flat.shape[-2:] != (size, size):
        flat = F.interpolate(flat, size=(size, size), mode="bilinear", antialias=True, align_corners=False)
    return (flat.clamp(0, 1) * 2 - 1).reshape(*lead, flat.shape[1], size, size)


def masked_action_mse(pred: Tensor, target: Tensor, is_pad: Tensor | None, weights: Tensor | None = None) -> Tensor:
    """pred, target (N, T, A), is_pad (N, T) or None, weights (N, T) or None -> the (weighted) MSE over the steps
    that are not padding; a step of weight 0 counts as padding."""
    err = (pred - target).pow(2).mean(-1)  # (N, T)
    if is_pad is None and weights is None:
        return err.mean()
    valid = torch.ones_like(err) if is_pad is None else (~is_pad).to(err.dtype)
    if weights is not None:
        valid = valid * weights.to(err.dtype)
    return (err * valid).sum() / valid.sum().clamp(min=1.0)


def goal_gaps(batch: int, pairs: int, max_goal_gap: int, device: torch.device) -> Tensor:
    """(batch, pairs) long: for the pair starting at frame k of a K-pair window, a gap g uniform in
    [1, min(max_goal_gap, K - k)] (all 1 at max_goal_gap = 1), so that frame k + g stays in the window."""
    if max_goal_gap <= 1:
        return torch.ones(batch, pairs, dtype=torch.long, device=device)
    start = torch.arange(pairs, device=device)  # (K,)
    room = (pairs - start).clamp(max=max_goal_gap)  # the largest gap that stays in the window
    return 1 + (torch.rand(batch, pairs, device=device) * room).long().clamp(max=room - 1)


def medoid_plan(videos: Tensor) -> Tensor:
    """videos (N, B, C, T, H, W): N sampled plans per row -> (B, C, T, H, W), each row's medoid (`medoid_index`)."""
    return videos[medoid_index(videos), torch.arange(videos.shape[1], device=videos.device)]


def medoid_index(videos: Tensor) -> Tensor:
    """videos (N, B, C, T, H, W): N sampled plans per row -> (B,) long, the index of each row's medoid.

    The medoid is the sample with the least summed distance (RMS over pixels, not squared, so that one outlier
    does not pull the choice towards itself) to the others: the plan most of the samples agree on. A wrong plan
    (another block, a hover) tends to differ from the rest, so this picks against it without any knowledge of
    the task (not in the paper)."""
    n, b = videos.shape[:2]
    flat = videos.reshape(n, b, -1).float()
    distances = (flat[:, None] - flat[None]).pow(2).mean(-1).sqrt()  # (N, N, B)
    return distances.sum(1).argmin(0)  # (B,)


class RoboDreamerPlanner(nn.Module):
    def __init__(self, world_model: VideoWorldModel, inverse_dynamics: InverseDynamicsModel, frame_stride: int,
                 state_inverse_dynamics: StateInverseDynamics | None = None, verifier: PlanVerifier | None = None):
        super().__init__()
        self.world_model = world_model
        self.inverse_dynamics = inverse_dynamics
        self.verifier = verifier  # chooses among sampled plans with select="verifier" (not in the paper)
        self.frame_stride = frame_stride
        self.state_inverse_dynamics = state_inverse_dynamics  # a state-planning world model's reader (None = none)

    def inverse_dynamics_loss(self, frames: Tensor, states: Tensor, actions: Tensor, action_is_pad: Tensor | None,
                              plan_noise: float = 0.0, max_goal_gap: int = 1, instructions: list[str] | None = None) -> Tensor:
        """frames (B, K+1, C, H, W) in [-1, 1], states (B, K+1, S), actions (B, K*stride, A) -> masked MSE.

        `plan_noise`: Gaussian noise of that std on the future frames 1..K (what a world model imagines at
        inference; frame 0 is the real observation), clamped to [-1, 1].
        `max_goal_gap` > 1 (not in the paper): the pair starting at frame k ends at frame k + g instead of k + 1,
        g uniform in [1, min(max_goal_gap, K - k)], and the target stays the `stride` actions after frame k. The
        IDM then also learns to head for a frame further ahead: a subgoal-reaching policy that tolerates a plan
        whose pace differs from the robot's (SuSIE-style). Each pair's g goes to the IDM, which reads it when it was
        built with ``max_gap`` (``idm_gap_input``). `instructions` (B strings): each row's, for an IDM that reads it."""
        if plan_noise > 0:
            future = (frames[:, 1:] + plan_noise * torch.randn_like(frames[:, 1:])).clamp(-1, 1)
            frames = torch.cat([frames[:, :1], future], dim=1)
        b, k1 = frames.shape[:2]
        pairs = k1 - 1
        frame_a = frames[:, :-1].reshape(b * pairs, *frames.shape[2:])
        gap = goal_gaps(b, pairs, max_goal_gap, frames.device)  # (B, K)
        start = torch.arange(pairs, device=frames.device)
        frame_b = frames[torch.arange(b, device=frames.device)[:, None], start + gap]  # (B, K, C, H, W)
        frame_b = frame_b.reshape(b * pairs, *frames.shape[2:])
        per_pair = None if instructions is None else [text for text in instructions for _ in range(pairs)]  # row-major
        pred = self.inverse_dynamics(frame_a, frame_b, states[:, :-1].reshape(b * pairs, -1),
                                     gap.reshape(b * pairs), per_pair)  # (B*K, stride, A)
        target = actions.reshape(b * pairs, self.frame_stride, -1)
        is_pad = None if action_is_pad is None else action_is_pad.reshape(b * pairs, self.frame_stride)
        return masked_action_mse(pred, target, is_pad)

    def plan_target_inverse_dynamics_loss(self, frames: Tensor, targets: Tensor, gaps: Tensor, states: Tensor,
                                          actions: Tensor, action_is_pad: Tensor | None,
                                          instructions: list[str] | None = None, weights: Tensor | None = None) -> Tensor:
        """The inverse dynamics on recorded plan targets (not in the paper): masked MSE over K pairs.

        frames (B, K, C, H, W) and targets (B, K, C, H, W) in [-1, 1]: the real frame every `frame_stride` steps and
        the plan frame the closed loop read there; gaps (B, K) long: how many plan frames ahead each target was;
        states (B, K, S); actions (B, K*stride, A): the labels of the steps after each frame (the expert's, at the
        loop's own states: `benchmarks/recipes/loop_dagger_demos.py`). Unlike `inverse_dynamics_loss` the second
        frame is not the episode's own future: what the loop did next need not be what the label says, so only the
        recorded plan frame is paired with the label. `weights` (B, K) in [0, 1], optional: each pair's weight (e.g.
        whether its plan was aligned with the instruction, so that a label is never learnt from a plan it
        contradicts); a pair of weight 0 counts as padding."""
        b, pairs = frames.shape[:2]
        if targets.shape[:2] != (b, pairs) or gaps.shape != (b, pairs) or actions.shape[1] < pairs * self.frame_stride:
            raise ValueError(f"plan targets (B, K, C, H, W), gaps (B, K) and actions (B, >= K*{self.frame_stride}, A) "
                             f"must match frames (B, K, ...) = {tuple(frames.shape)}. Got {tuple(targets.shape)}, "
                             f"{tuple(gaps.shape)}, {tuple(actions.shape)}.")
        per_pair = None if instructions is None else [text for text in instructions for _ in range(pairs)]  # row-major
        pred = self.inverse_dynamics(frames.reshape(b * pairs, *frames.shape[2:]),
                                     targets.reshape(b * pairs, *targets.shape[2:]),
                                     states[:, :pairs].reshape(b * pairs, -1), gaps.reshape(b * pairs), per_pair)
        n = pairs * self.frame_stride
        target = actions[:, :n].reshape(b * pairs, self.frame_stride, -1)
        is_pad = None if action_is_pad is None else action_is_pad[:, :n].reshape(b * pairs, self.frame_stride)
        if weights is not None:
            if weights.shape != (b, pairs):
                raise ValueError(f"weights must be (B, K) = {(b, pairs)}, one per pair. Got {tuple(weights.shape)}.")
            weights = weights.reshape(b * pairs, 1).expand(-1, self.frame_stride)  # each pair's weight on its steps
        return masked_action_mse(pred, target, is_pad, weights)

    def state_inverse_dynamics_loss(self, states: Tensor, actions: Tensor, action_is_pad: Tensor | None,
                                    max_goal_gap: int = 1) -> Tensor:
        """states (B, K+1, S), actions (B, K*stride, A) -> masked MSE of `StateInverseDynamics` (not in the paper):
        the pairs of `inverse_dynamics_loss` (state k, state k + g) with g uniform in [1, min(max_goal_gap, K - k)]."""
        if self.state_inverse_dynamics is None:
            raise ValueError("This planner has no state inverse dynamics (plan_states=false).")
        b, pairs = states.shape[0], states.shape[1] - 1
        gap = goal_gaps(b, pairs, max_goal_gap, states.device)  # (B, K)
        target = states[torch.arange(b, device=states.device)[:, None], torch.arange(pairs, device=states.device) + gap]
        pred = self.state_inverse_dynamics(states[:, :-1].reshape(b * pairs, -1), target.reshape(b * pairs, -1),
                                           gap.reshape(b * pairs))  # (B*K, stride, A)
        is_pad = None if action_is_pad is None else action_is_pad.reshape(b * pairs, self.frame_stride)
        return masked_action_mse(pred, actions.reshape(b * pairs, self.frame_stride, -1), is_pad)

    def imagined_inverse_dynamics_loss(self, frame: Tensor, state: Tensor, actions: Tensor, action_is_pad: Tensor | None,
                                       instructions: list[str], components: list[list[str]], plan_frame: int = 0,
                                       **sample_kwargs) -> Tensor:
        """The inverse dynamics on the world model's own plan (not in the paper): masked MSE of the first pair.

        frame (B, C, H, W) in [-1, 1]: the real current frame; state (B, S); actions (B, >= stride, A): the
        dataset's next actions. The world model imagines a plan from `frame` as at inference (no gradient, eval
        mode; `sample_kwargs` are `VideoWorldModel.sample`'s), and the IDM learns the dataset's actions from
        (frame, the plan's first frame): what it reads in the closed loop at ``replan_every <= frame_stride``.
        So it learns what the world model's imperfect drawings mean instead of extrapolating from exact frames.
        `plan_frame` j pairs the frame with plan frame j instead (the last one is what ``track_plan`` reads at the
        largest ``plan_lookahead``), a goal j + 1 frames ahead, as in the goal-gap pairs.
        """
        was_training = self.world_model.training
        self.world_model.eval()
        with torch.no_grad():
            video = self.world_model.sample(frame, instructions, components, **sample_kwargs)  # (B, C, T, H, W)
        self.world_model.train(was_training)
        gap = torch.full((frame.shape[0],), plan_frame + 1, dtype=torch.long, device=frame.device)
        pred = self.inverse_dynamics(frame, video[:, :, plan_frame], state, gap, instructions)  # (B, stride, A)
        stride = self.frame_stride
        is_pad = None if action_is_pad is None else action_is_pad[:, :stride]
        return masked_action_mse(pred, actions[:, :stride], is_pad)

    @torch.no_grad()
    def actions_from_plan(self, frame: Tensor, video: Tensor, state: Tensor, num_actions: int,
                          instructions: list[str] | None = None) -> Tensor:
        """frame (B, C, H, W), plan video (B, C, T, H, W) in [-1, 1], state (B, S) -> actions (B, num_actions, A)."""
        pairs = math.ceil(num_actions / self.frame_stride)
        if pairs == 0:  # a caller that reads the plan itself (track_plan)
            return video.new_zeros(video.shape[0], 0, self.inverse_dynamics.action_dim)
        frames = torch.cat([frame[:, :, None], video], dim=2)  # (B, C, T+1, H, W)
        actions = [self.inverse_dynamics(frames[:, :, k], frames[:, :, k + 1], state, instructions=instructions)
                   for k in range(pairs)]
        return torch.cat(actions, dim=1)[:, :num_actions]

    @torch.no_grad()
    def plan(self, frame: Tensor, state: Tensor, instructions: list[str], components: list[list[str]],
             num_actions: int, num_frames: int, num_inference_steps: int, guidance_scale: float,
             generator: torch.Generator | None = None, noise: Tensor | None = None, use_ema: bool = True,
             batched: bool = True, samples: int = 1, select: str = "medoid", **condition_kwargs) -> tuple[Tensor, Tensor, Tensor | None]:
        """frame (B, C, H, W) in [-1, 1], state (B, S) -> actions (B, num_actions, A), plan (B, C, T, H, W), and
        the planned states (B, T, S) of a world model that plans them (None otherwise).

        condition_kwargs: ``goals`` / ``use_language`` of `VideoWorldModel.sample` (multimodal components).
        samples > 1: imagine that many plans per row in one batch and keep one per row, by `select`: "medoid"
        (`medoid_index`, the plan the others agree with) or "grounding" (the plan that best moves what the
        world model's own grounding canvas points at, `grounding.map_agreement`) or "verifier" (the plan the
        learned `PlanVerifier` scores highest over the row's components).
        """
        plans_states = self.world_model.state_channels > 0
        if plans_states:
            condition_kwargs = {**condition_kwargs, "state": state, "return_states": True}
        planned_states = None
        if samples > 1:
            if noise is not None:
                raise ValueError("samples > 1 draws its own noise per sample; got a fixed `noise` as well.")
            b = frame.shape[0]

            def repeat(t: Tensor) -> Tensor:
                return t.repeat(samples, *[1] * (t.dim() - 1))  # sample-major rows: (s0 b0, s0 b1, ..., s1 b0, ...)

            goals = condition_kwargs.get("goals")
            if goals is not None:
                condition_kwargs = {**condition_kwargs, "goals": {m: repeat(g) for m, g in goals.items()}}
            if plans_states:
                condition_kwargs["state"] = repeat(state)
            videos = self.world_model.sample(repeat(frame), instructions * samples, components * samples, num_frames,
                                             num_inference_steps, guidance_scale, generator=generator,
                                             use_ema=use_ema, batched=batched, **condition_kwargs)
            if plans_states:
                videos, planned_states = videos
            videos_by_sample = videos.reshape(samples, b, *videos.shape[1:])
            if select == "grounding":
                canvas = self.world_model.grounding_canvas(frame, instructions, components, use_ema=use_ema)
                best = map_agreement(videos_by_sample, frame, canvas).argmax(0)  # (B,)
            elif select == "medoid":
                best = medoid_index(videos_by_sample)  # (B,)
            elif select == "verifier":
                if self.verifier is None:
                    raise ValueError("select='verifier' needs a planner built with a PlanVerifier "
                                     "(plan_select='verifier' in the config; robodreamer-train-verifier writes one).")
                best = self.verifier.score(frame, videos_by_sample, components).argmax(0)  # (B,)
            else:
                raise ValueError(f"select must be 'medoid', 'grounding' or 'verifier': got {select!r}.")
            rows = best * b + torch.arange(b, device=best.device)  # sample-major
            video = videos[rows]
            planned_states = None if planned_states is None else planned_states[rows]
        else:
            video = self.world_model.sample(frame, instructions, components, num_frames, num_inference_steps,
                                            guidance_scale, generator=generator, noise=noise, use_ema=use_ema,
                                            batched=batched, **condition_kwargs)
            if plans_states:
                video, planned_states = video
        return self.actions_from_plan(frame, video, state, num_actions, instructions), video, planned_states
