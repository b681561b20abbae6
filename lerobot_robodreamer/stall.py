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


def stall_windows(states: np.ndarray, closed: np.ndarray, steps: int) -> np.ndarray:
    """One episode's states ``(N, S)`` and commanded-gripper-closed flags ``(N,)`` (of the action taken at each
    state) -> the distances ``|s[t] - s[t - steps]|`` for every t whose `steps` previous actions all closed the
    gripper: ``(M,)``, empty when there is no such window."""
    states, closed = np.asarray(states, dtype=np.float64), np.asarray(closed, dtype=bool)
    if states.ndim != 2 or closed.shape != states.shape[:1]:
        raise ValueError(f"states must be (N, S) and closed (N,): got {states.shape} and {closed.shape}.")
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


class StallDetector:
    """Watches a batched closed loop, one `observe` (the state before acting) and one `acted` (the action taken)
    per control step, for a row whose last `steps` actions all closed the gripper (gripper action, the last dimension,
    above `closed_above`) while its state moved less than `distance` (Euclidean, the policy's normalised units).

    After it fires it forgets the history, so that the new plan gets `steps` steps before it can fire again.
    """

    def __init__(self, steps: int, distance: float, closed_above: float):
        if steps < 1 or distance <= 0:
            raise ValueError(f"A stall needs steps >= 1 and distance > 0: got steps={steps}, distance={distance}.")
        self.steps, self.distance, self.closed_above = steps, distance, closed_above
        self.reset()

    def reset(self) -> None:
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
        stalled = bool((held & (moved < self.distance)).any())
        if stalled:
            self.reset()
            self._states.append(state.detach().to(torch.float64))
        return stalled

    def acted(self, action: Tensor) -> None:
        """action (B, A): the normalised action just taken."""
        self._closed.append(action[:, -1].detach() > self.closed_above)
