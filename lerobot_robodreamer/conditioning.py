"""Conditions of the world model: which ones a sample uses (training and sampling), and their tokens.

A condition is one of
- ``None``: the learned null condition (one token), for the unconditional score;
- a ``str``: a language component l_i (or, for the baseline / the hybrid objective, the whole sentence);
- a `GoalRef`: a multimodal component m_j (section 4.3), the goal image or goal sketch of one sample.

`encode_condition_table` turns lists of conditions into the padded token tensors the U-Net attends to,
encoding every distinct string and every goal image once per call, and passing text and image tokens
alike through the Perceiver resampler when there is one (the null token is a learned condition token
already and bypasses it).

`average_by_group` implements the prediction average of eq. 7: with language and goal components both
present, each group's mean gets weight 1/2 (the 1/(2M) of the paper for groups of equal size M); with one
group only, the plain mean of eq. 4.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass(frozen=True)
class GoalRef:
    """The goal modality ``modality`` ("goal_image" / "goal_sketch") of sample ``row`` of the batch."""

    modality: str
    row: int


Condition = str | GoalRef | None


@dataclass
class ConditionSampling:
    """The random choice of conditions for one training sample (hybrid objective, eq. 4 and eq. 7)."""

    composition: str = "compositional"
    whole_instruction_prob: float = 0.2  # train on the whole sentence this often (language group)
    condition_dropout_prob: float = 0.1  # the learned null condition
    goal_condition_prob: float = 0.5  # each available goal modality joins the subset with this probability
    goal_only_prob: float = 0.2  # when a goal modality joined, drop the language group this often
    # Not in the paper: the largest subset of language components one sample draws (0 = all of them, eq. 4). At 1
    # every component is trained alone, as composable diffusion trains its conditions, and a sample costs one
    # U-Net pass instead of about 1.35 with two components: more clips per CPU-second.
    max_components: int = 0

    def __post_init__(self) -> None:
        if self.max_components < 0:
            raise ValueError(f"max_components is the largest language subset a training sample draws (0 = all, the "
                             f"paper's hybrid objective): expected >= 0, got {self.max_components}.")

    def language(self, instruction: str, components: list[str], rng: random.Random) -> list[str]:
        if self.composition == "monolithic" or not components or rng.random() < self.whole_instruction_prob:
            return [instruction]
        most = min(len(components), self.max_components or len(components))
        size = rng.randint(1, most)
        return rng.sample(components, size)

    def sample(self, instruction: str, components: list[str], rng: random.Random,
               goal_modalities: tuple[str, ...] = (), row: int = 0) -> list[Condition]:
        """A random non-empty subset S' of the sample's language and goal components, or ``[None]``.

        Without goal modalities this draws exactly what it drew before they existed (same rng calls).
        """
        if rng.random() < self.condition_dropout_prob:
            return [None]
        goals: list[Condition] = [GoalRef(m, row) for m in goal_modalities if rng.random() < self.goal_condition_prob]
        if goals and rng.random() < self.goal_only_prob:
            return goals
        return [*self.language(instruction, components, rng), *goals]


def average_by_group(pred: Tensor, owner: Tensor, is_goal: Tensor, batch: int) -> Tensor:
    """Average per-condition predictions per sample, as eq. 7 (with both groups) or eq. 4 (one group).

    pred: ``(M, *S)`` one prediction per chosen condition; owner: ``(M,)`` its sample; is_goal: ``(M,)`` bool,
    True for a goal-image / sketch condition. Returns ``(batch, *S)``.
    """
    shape = (batch, *([1] * (pred.dim() - 1)))
    lang = ~is_goal
    lang_sum = torch.zeros(batch, *pred.shape[1:], dtype=pred.dtype, device=pred.device).index_add_(0, owner[lang], pred[lang])
    lang_n = torch.bincount(owner[lang], minlength=batch).to(pred.dtype).view(shape)
    if not bool(is_goal.any()):  # language only: exactly the mean of eq. 4
        return lang_sum / lang_n
    goal_sum = torch.zeros_like(lang_sum).index_add_(0, owner[is_goal], pred[is_goal])
    goal_n = torch.bincount(owner[is_goal], minlength=batch).to(pred.dtype).view(shape)
    both = (lang_n > 0) & (goal_n > 0)
    per_group = 0.5 * lang_sum / lang_n.clamp(min=1) + 0.5 * goal_sum / goal_n.clamp(min=1)
    single = (lang_sum + goal_sum) / (lang_n + goal_n)
    return torch.where(both, per_group, single)


TokensFn = Callable[..., tuple[Tensor, Tensor]]


def _pad_to(tokens: Tensor, mask: Tensor, length: int) -> tuple[Tensor, Tensor]:
    extra = length - tokens.shape[1]
    if extra == 0:
        return tokens, mask
    return (torch.cat([tokens, tokens.new_zeros(tokens.shape[0], extra, tokens.shape[2])], dim=1),
            torch.cat([mask, mask.new_zeros(mask.shape[0], extra)], dim=1))


def encode_condition_table(condition_lists: list[list[Condition]], null: Tensor, text_fn: TokensFn,
                           goal_fn: TokensFn | None = None, goals: dict[str, Tensor] | None = None,
                           perceiver_fn: TokensFn | None = None) -> tuple[Tensor, Tensor]:
    """Conditions -> tokens ``(B, S, L, D)`` and mask ``(B, S, L)``; rows are padded with null slots.

    Args:
        null: ``(1, D)`` the learned null token.
        text_fn: strings -> ``(U, L_t, D)``, ``(U, L_t)``.
        goal_fn: ``(G, 3, H, W)`` images, modality -> ``(G, L_g, D)``, ``(G, L_g)``.
        goals: {modality: ``(B, 3, H, W)``}, the goal inputs that `GoalRef` rows index.
        perceiver_fn: tokens, mask -> ``(R, Q, D)``, ``(R, Q)``; applied to every non-null condition.
    """
    strings = list(dict.fromkeys(s for row in condition_lists for s in row if isinstance(s, str)))
    refs = list(dict.fromkeys(s for row in condition_lists for s in row if isinstance(s, GoalRef)))
    pieces: list[tuple[Tensor, Tensor]] = []
    if strings:
        pieces.append(text_fn(strings))  # (U, L_t, D)
    order: list[Condition] = list(strings)
    for modality in dict.fromkeys(r.modality for r in refs):
        if goal_fn is None or goals is None or modality not in goals:
            raise ValueError(f"A {modality!r} condition was requested but no {modality} input was given.")
        rows = [r for r in refs if r.modality == modality]
        index = torch.tensor([r.row for r in rows], device=goals[modality].device)
        pieces.append(goal_fn(goals[modality][index], modality))  # (G, L_g, D)
        order += rows
    dim = null.shape[-1]
    if pieces:
        length = max(t.shape[1] for t, _ in pieces)
        padded = [_pad_to(t, m, length) for t, m in pieces]
        tokens = torch.cat([t for t, _ in padded], dim=0)
        mask = torch.cat([m for _, m in padded], dim=0)
        if perceiver_fn is not None:
            tokens, mask = perceiver_fn(tokens, mask)  # (R, Q, D)
    else:
        tokens = null.new_zeros(0, 1, dim)
        mask = torch.zeros(0, 1, dtype=torch.bool, device=null.device)
    length = max(tokens.shape[1], 1)
    null_tokens = null.new_zeros(1, length, dim)
    null_tokens[:, 0] = null
    null_mask = torch.zeros(1, length, dtype=torch.bool, device=null.device)
    null_mask[:, 0] = True
    table = torch.cat([null_tokens, tokens.to(null.dtype)], dim=0)  # row 0 = null
    table_mask = torch.cat([null_mask, mask], dim=0)
    index_of = {c: i + 1 for i, c in enumerate(order)}
    slots = max(len(row) for row in condition_lists)
    ids = torch.zeros(len(condition_lists), slots, dtype=torch.long, device=null.device)
    for b, row in enumerate(condition_lists):
        for j, c in enumerate(row):
            ids[b, j] = 0 if c is None else index_of[c]
    return table[ids], table_mask[ids]
