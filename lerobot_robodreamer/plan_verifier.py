"""A learned plan verifier: does a plan end where one instruction component says? Not in the paper.

The world model's samples often hold a plan that does what the instruction asks when one sample does not (one of
six is aligned about as often as the oracle's own look-ahead on seen instructions). The verifier chooses among
them. It reads the current frame and a plan's last frame, FiLM-conditioned on one component ("move red block",
"near green block"), and gives a logit: is the component done? A plan's score is the sum of its components'
log-probabilities, a product of experts over the components as the world model composes its scores, so unseen
combinations of seen components are scored as the world model plans them.

It is trained on demonstrations alone (`lerobot_robodreamer.plan_verifier_training`): a demonstration's last frame
does each of its components; the same frame under another component, and the episode's own first and early
frames, do not. The planner uses it with ``plan_select="verifier"``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lerobot_robodreamer.text_encoding import hash_words, padded_ids


class PlanVerifier(nn.Module):
    """Logit that a component is done, from (current frame, plan's last frame), both ``(B, 3, S, S)`` in [-1, 1].

    Four 3x3 convolutions (S, S/2, S/4, S/4), each FiLM-modulated by the component's embedding (mean of hashed word
    embeddings with positions), then an MLP over the flattened map and the embedding.
    """

    def __init__(self, image_size: int = 32, width: int = 32, dim: int = 64, vocab_size: int = 4096, max_tokens: int = 8):
        super().__init__()
        if image_size % 4:
            raise ValueError(f"PlanVerifier: image_size must be a multiple of 4, got {image_size}.")
        self.vocab_size, self.max_tokens = vocab_size, max_tokens
        self.embedding = nn.Embedding(vocab_size, dim, padding_idx=0)
        self.positions = nn.Parameter(torch.zeros(max_tokens, dim))
        self.text = nn.Sequential(nn.Linear(dim, dim), nn.SiLU(), nn.Linear(dim, dim))
        chans = [9, width, 2 * width, 2 * width, 2 * width]  # input: first, last, last - first
        strides = [1, 2, 2, 1]
        self.convs = nn.ModuleList(nn.Conv2d(chans[i], chans[i + 1], 3, stride=strides[i], padding=1) for i in range(4))
        self.norms = nn.ModuleList(nn.GroupNorm(8, chans[i + 1]) for i in range(4))
        self.films = nn.ModuleList(nn.Linear(dim, 2 * chans[i + 1]) for i in range(4))
        cells = (image_size // 4) ** 2
        self.head = nn.Sequential(nn.Linear(2 * width * cells + dim, 128), nn.SiLU(), nn.Linear(128, 1))

    def token_ids(self, components: list[str], device: torch.device | str = "cpu") -> Tensor:
        """B component texts -> ``(B, L)`` hashed word ids, 0-padded."""
        return padded_ids(components, lambda t: hash_words(t, self.vocab_size, self.max_tokens), device)

    def forward(self, first: Tensor, last: Tensor, token_ids: Tensor) -> Tensor:
        """first, last ``(B, 3, S, S)``; token_ids ``(B, L)`` -> logits ``(B,)``."""
        mask = (token_ids > 0).float()[..., None]
        words = self.embedding(token_ids) + self.positions[: token_ids.shape[1]]
        e = self.text((words * mask).sum(1) / mask.sum(1).clamp(min=1))
        h = torch.cat([first, last, last - first], 1)
        for conv, norm, film in zip(self.convs, self.norms, self.films):
            scale, shift = film(e).chunk(2, -1)
            h = F.silu(norm(conv(h)) * (1 + scale[..., None, None]) + shift[..., None, None])
        return self.head(torch.cat([h.flatten(1), e], 1))[:, 0]

    @torch.no_grad()
    def score(self, first: Tensor, videos: Tensor, components: list[list[str]]) -> Tensor:
        """How surely each plan does every component of its row: ``(N, B)``, a sum of log-probabilities (<= 0).

        first ``(B, 3, S, S)``; videos ``(N, B, 3, T, S, S)``, N plans per row; components: B lists of texts.
        """
        n, b = videos.shape[:2]
        rows = [(i, k, c) for i in range(n) for k in range(b) for c in components[k]]
        if not rows:
            return torch.zeros(n, b, device=videos.device)
        i, k = (torch.tensor([r[j] for r in rows], device=videos.device) for j in (0, 1))
        logits = self(first[k], videos[i, k, :, -1], self.token_ids([r[2] for r in rows], videos.device))
        return torch.zeros(n * b, device=videos.device).index_add_(0, i * b + k, F.logsigmoid(logits)).view(n, b)
