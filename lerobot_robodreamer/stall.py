"""Re-plan at once when the closed loop stalls with the gripper closed (not in the paper).

The tabletop's carries fail mostly by hovering: the block is held over its goal and the world model, asked again from
that state, draws it held there (docs/results.md, session 28), so the loop follows a still plan until the next
scheduled re-plan, 32 steps later. No demonstration does this: over 8 steps with the gripper commanded closed, every
demonstration's state moves (`demonstration_stall_distance`). `StallDetector` watches the loop for exactly that, and
the policy then imagines a new plan from a fresh noise sample instead of waiting.

Which distance counts as a stall comes from the demonstrations alone, in the policy's normalised state units
(`benchmarks/recipes/stall_replan.py` writes it into a checkpoint's config).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable

import numpy as np
import torch
from torch import Tensor


def episode_arrays(states: np.ndarray, closed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One episode's states and gripper-closed flags as float64 ``(N, S)`` and bool ``(N,)``; a ValueError otherwise."""
    states, closed = np.asarray(states, dtype=np.float64), np.asarray(closed, dtype=bool)
    if states.ndim != 2 or closed.shape != states.shape[:1]:
        raise ValueError(f"states must be (N, S) and closed (N,): got {states.shape} and {closed.shape}.")
    return states, closed


def stall_windows(states: np.ndarray, closed: np.ndarray, steps: int) -> np.ndarray:
    """One episode's states ``(N, S)`` and commanded-gripper-closed flags ``(N,)`` (of the action taken at each
    state) -> the distances ``|s[t] - s[t - steps]|`` for every t whose `steps` previous actions all closed the
    gripper: ``(M,)``, empty when there is no such window."""
    states, closed = episode_arrays(states, closed)
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}.")
    if len(states) <= steps:
        return np.zeros(0)
    held = np.convolve(closed.astype(int), np.ones(steps, dtype=int), "valid")[:-1] == steps  # actions t-steps..t-1
    distances = np.linalg.norm(states[steps:] - states[:-steps], axis=1)
    return distances[held]


def demonstration_stall_distance(episodes: Iterable[tuple[np.ndarray, np.ndarray]], steps: int) -> float:
    """The least distance any demonstration's state moves over `steps` steps with the gripper commanded closed
    throughout (`stall_windows` over `episodes` of (states, closed)): a loop that moves less has stalled where no
    demonstration does. Raises when no episode has such a window."""
    windows = [w for states, closed in episodes if len(w := stall_windows(states, closed, steps))]
    if not windows:
        raise ValueError(f"No demonstration holds the gripper closed for {steps} steps: no stall distance to read.")
    return float(np.concatenate(windows).min())


def carry_distances(states: np.ndarray, closed: np.ndarray, position_dims: int = 3) -> np.ndarray:
    """One episode's states ``(N, S)`` and commanded-gripper-closed flags ``(N,)`` -> for every closed run that ends
    in a release, how far the first `position_dims` state dimensions (the tool centre) moved from where the gripper
    closed to where it opened: ``(M,)``."""
    states, closed = episode_arrays(states, closed)
    edges = np.diff(closed.astype(int))
    starts, ends = np.flatnonzero(edges == 1) + 1, np.flatnonzero(edges == -1) + 1  # first closed, first open again
    if closed[0]:
        starts = np.concatenate([[0], starts])
    ends = ends[ends > starts[0]] if len(starts) else ends[:0]
    pairs = list(zip(starts, ends))  # a run still closed at the end has no release
    return np.array([np.linalg.norm(states[e, :position_dims] - states[s, :position_dims]) for s, e in pairs])


def demonstration_release_distance(episodes: Iterable[tuple[np.ndarray, np.ndarray]], quantile: float = 0.05) -> float:
    """The `quantile` of how far the demonstrations' carries move the tool centre before they release
    (`carry_distances`): a stall that far from where the gripper closed is a carry's hover, not a grasp."""
    distances = [d for states, closed in episodes if len(d := carry_distances(states, closed))]
    if not distances:
        raise ValueError("No demonstration closes and then opens the gripper: no carry to read a release distance off.")
    return float(np.quantile(np.concatenate(distances), quantile))


class StallDetector:
    """Watches a batched closed loop, one `observe` (the state before acting) and one `acted` (the action taken)
    per control step, for a row whose last `steps` actions all closed the gripper (gripper action, the last dimension,
    above `closed_above`) while its state moved less than `distance` (Euclidean, the policy's normalised units).

    After it fires it forgets the window, so that the new plan gets `steps` steps before it can fire again. It also
    keeps, per row, where the first `position_dims` state dimensions (the tool centre) were when the gripper last
    closed, so that `carried` can tell a stall after a carry (the hover) from one while the gripper closes on a block.
    """

    def __init__(self, steps: int, distance: float, closed_above: float, position_dims: int = 3):
        if steps < 1 or distance <= 0:
            raise ValueError(f"A stall needs steps >= 1 and distance > 0: got steps={steps}, distance={distance}.")
        self.steps, self.distance, self.closed_above = steps, distance, closed_above
        self.position_dims = position_dims
        self.reset()

    def reset(self) -> None:
        """A new episode: forget the window and where the gripper closed."""
        self._restart_window()
        self.stalled_rows: Tensor | None = None  # (B,) bool: the rows that stalled at the last `observe`
        self._closed_at: Tensor | None = None  # (B, position_dims): where each row's gripper closed; NaN while open

    def _restart_window(self) -> None:
        self._states: deque[Tensor] = deque(maxlen=self.steps + 1)  # (B, S) each
        self._closed: deque[Tensor] = deque(maxlen=self.steps)  # (B,) bool each

    def observe(self, state: Tensor) -> bool:
        """state (B, S): the current one. True when some row has stalled (then the history starts again)."""
        if self._states and self._states[-1].shape != state.shape:  # a new batch shape: a new episode
            self.reset()
        self._states.append(state.detach().to(torch.float64))
        if len(self._states) <= self.steps or len(self._closed) < self.steps:
            return False
        held = torch.stack(list(self._closed)).all(0)  # (B,)
        moved = (self._states[-1] - self._states[0]).norm(dim=-1)  # (B,)
        self.stalled_rows = held & (moved < self.distance)  # (B,) bool: which rows fired
        stalled = bool(self.stalled_rows.any())
        if stalled:
            self._restart_window()
            self._states.append(state.detach().to(torch.float64))
        return stalled

    def carried(self, min_distance: float) -> Tensor:
        """(B,) bool: the rows whose gripper has stayed closed since it closed at least `min_distance` (normalised
        tool-centre units) from where the tool centre is now: a carry, not a grasp still closing."""
        here = self._states[-1][:, : self.position_dims]  # after an `observe`
        if self._closed_at is None:  # nothing acted yet
            return torch.zeros(here.shape[0], dtype=torch.bool, device=here.device)
        return (here - self._closed_at).norm(dim=-1) >= min_distance  # NaN (open) compares False

    def acted(self, action: Tensor) -> None:
        """action (B, A): the normalised action just taken."""
        closed = action[:, -1].detach() > self.closed_above
        self._closed.append(closed)
        if not self._states:
            return
        here = self._states[-1][:, : self.position_dims]
        still_open = torch.full_like(here, float("nan"))
        if self._closed_at is None:  # `observe` resets on a new batch shape, so the shape is the batch's
            self._closed_at = still_open
        just_closed = closed & self._closed_at[:, 0].isnan()  # NaN: the previous action left it open
        self._closed_at = torch.where(closed[:, None], torch.where(just_closed[:, None], here, self._closed_at), still_open)
