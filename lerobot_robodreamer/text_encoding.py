"""Text encoders: component strings -> condition tokens.

Every encoder maps a list of strings to ``tokens: (B, L, D)`` and ``mask: (B, L)`` (True = real token),
with ``D = cond_dim``. Two are provided:

- `HashedWordTextEncoder` (default): trains from scratch and needs nothing downloaded. Words are mapped
  to embedding rows by a stable hash (CRC-32), so the vocabulary never has to be built from a dataset
  and unknown words never fail; collisions are possible but rare at the default 4,096 buckets and the
  vocabularies of robot instructions (hundreds of words). With ``ngrams=2`` each word's embedding also
  gets the embedding of the bigram ending at it, hashed into the same table (fastText-style), so that
  ``near red`` and ``move red`` give the colour a different token before any attention has been learned.
- `FrozenPretrainedTextEncoder`: a frozen Hugging Face encoder (T5 encoder, CLIP text model, a sentence
  encoder) loaded from a local directory or a Hub id, followed by a trainable projection. Its outputs
  are cached per distinct string, so a large encoder costs one pass per distinct component string over a
  whole training run, not one per step (the paper uses frozen T5-XXL).
"""

from __future__ import annotations

import re
import zlib

import torch
from torch import Tensor, nn

_WORD = re.compile(r"[a-z0-9]+")


def hash_words(text: str, vocab_size: int, max_tokens: int) -> list[int]:
    """Lower-cased words -> bucket ids in [1, vocab_size); 0 is padding. Deterministic across runs."""
    words = _WORD.findall(text.lower())[:max_tokens]
    return [1 + zlib.crc32(w.encode()) % (vocab_size - 1) for w in words] or [1]


def hash_ngrams(text: str, vocab_size: int, max_tokens: int, n: int) -> list[int]:
    """Per word, the bucket id of the n words ending at it (0 where fewer than n precede: no n-gram).

    Hashed with a separator no word contains, so an n-gram never lands where a word of the same letters does.
    """
    words = _WORD.findall(text.lower())[:max_tokens]
    return [0 if i + 1 < n else 1 + zlib.crc32("\x1f".join(words[i + 1 - n : i + 1]).encode()) % (vocab_size - 1)
            for i in range(len(words))] or [0]


def padded_ids(texts: list[str], hash_fn, device: torch.device | str = "cpu") -> Tensor:
    """B texts -> (B, L) ids from ``hash_fn(text) -> list[int]``, 0-padded; each distinct text is hashed once."""
    distinct = {text: hash_fn(text) for text in dict.fromkeys(texts)}
    token_ids = torch.zeros(len(texts), max(len(i) for i in distinct.values()), dtype=torch.long)
    for row, text in enumerate(texts):
        token_ids[row, : len(distinct[text])] = torch.tensor(distinct[text])
    return token_ids.to(device)


class HashedWordTextEncoder(nn.Module):
    """Hashed word (+ n-gram) embeddings + positions + one Transformer layer. Trains with the rest of the model.

    ngrams: 1 = words only; k > 1 adds, at each word, the embeddings of the 2..k-grams ending at it (same
    table, so the parameters and checkpoints do not change with k).
    """

    def __init__(self, cond_dim: int, vocab_size: int = 4096, max_tokens: int = 16, num_heads: int = 4, ngrams: int = 1):
        super().__init__()
        if ngrams < 1:
            raise ValueError(f"ngrams must be >= 1 (1 = words only): got {ngrams}.")
        self.vocab_size = vocab_size
        self.max_tokens = max_tokens
        self.ngrams = ngrams
        self.embed = nn.Embedding(vocab_size, cond_dim, padding_idx=0)
        self.position = nn.Parameter(torch.zeros(max_tokens, cond_dim))
        self.layer = nn.TransformerEncoderLayer(
            cond_dim, num_heads, dim_feedforward=2 * cond_dim, dropout=0.0, batch_first=True, norm_first=True
        )

    def _ids(self, texts: list[str], hash_fn) -> Tensor:
        return padded_ids(texts, hash_fn, self.embed.weight.device)

    def forward(self, texts: list[str]) -> tuple[Tensor, Tensor]:
        token_ids = self._ids(texts, lambda t: hash_words(t, self.vocab_size, self.max_tokens))
        mask = token_ids != 0  # (B, L)
        tokens = self.embed(token_ids) + self.position[: token_ids.shape[1]]  # (B, L, D)
        for n in range(2, self.ngrams + 1):  # id 0 (no n-gram ends here, or padding) embeds to zeros
            tokens = tokens + self.embed(self._ids(texts, lambda t: hash_ngrams(t, self.vocab_size, self.max_tokens, n)))
        tokens = self.layer(tokens, src_key_padding_mask=~mask)
        return tokens, mask


class FrozenPretrainedTextEncoder(nn.Module):
    """A frozen Hugging Face text encoder with a per-string cache, then a trainable projection to cond_dim.

    Args:
        name_or_path: a local directory (``save_pretrained`` output) or a Hub id. Loading never downloads
            when ``HF_HUB_OFFLINE=1``; a missing local model then fails with a clear error.
        cond_dim: the width of the condition tokens the U-Net attends to.
    """

    def __init__(self, name_or_path: str, cond_dim: int, max_tokens: int = 32):
        super().__init__()
        from transformers import AutoConfig, AutoTokenizer

        try:
            hf_config = AutoConfig.from_pretrained(name_or_path)
            self.tokenizer = AutoTokenizer.from_pretrained(name_or_path)
            model = _load_encoder_only(name_or_path, hf_config)
        except OSError as err:
            raise OSError(
                f"Could not load the text encoder {name_or_path!r}: expected a local directory written by "
                "`save_pretrained` (config, tokenizer, weights) or a Hub id reachable from this machine."
            ) from err
        # A full CLIP model (or another dual encoder) keeps only its text tower.
        if hasattr(model, "text_model"):
            model = model.text_model
        self.encoder = model.eval().requires_grad_(False)
        self.max_tokens = max_tokens
        hidden = getattr(self.encoder.config, "d_model", None) or self.encoder.config.hidden_size
        self.project = nn.Linear(hidden, cond_dim)
        self._cache: dict[str, Tensor] = {}
        self.num_encoded = 0  # distinct strings actually run through the frozen encoder
        # Note: the frozen weights are saved with the policy checkpoint like every other tensor; loading
        # a checkpoint therefore needs `name_or_path` only for the tokenizer and the architecture.

    @torch.no_grad()
    def _encode_uncached(self, texts: list[str]) -> None:
        batch = self.tokenizer(texts, padding=True, truncation=True, max_length=self.max_tokens, return_tensors="pt")
        device = next(self.encoder.parameters()).device
        hidden = self.encoder(input_ids=batch["input_ids"].to(device), attention_mask=batch["attention_mask"].to(device))
        hidden = hidden.last_hidden_state
        for row, text in enumerate(texts):
            length = int(batch["attention_mask"][row].sum())
            self._cache[text] = hidden[row, :length].detach().cpu()
        self.num_encoded += len(texts)

    def forward(self, texts: list[str]) -> tuple[Tensor, Tensor]:
        missing = list(dict.fromkeys(t for t in texts if t not in self._cache))
        if missing:
            self._encode_uncached(missing)
        rows = [self._cache[t] for t in texts]
        length = max(r.shape[0] for r in rows)
        device = self.project.weight.device
        hidden = torch.zeros(len(rows), length, rows[0].shape[-1], device=device)
        mask = torch.zeros(len(rows), length, dtype=torch.bool, device=device)
        for i, r in enumerate(rows):
            hidden[i, : r.shape[0]] = r.to(device)
            mask[i, : r.shape[0]] = True
        return self.project(hidden), mask


def _load_encoder_only(name_or_path: str, hf_config) -> nn.Module:
    """The text encoder alone: `AutoModelForTextEncoding` (T5 / mT5 / UMT5 -> their encoder-only class,
    CLIP text -> `CLIPTextModel`, BERT-like -> the base model); otherwise `AutoModel`, keeping the encoder
    of an encoder-decoder model. A T5 checkpoint never builds its decoder (for T5-XXL: 4.7 B instead of
    11 B parameters in memory), whether it was saved as `T5EncoderModel` or as a full `T5Model`.
    """
    from transformers import AutoModel, AutoModelForTextEncoding

    try:
        return AutoModelForTextEncoding.from_pretrained(name_or_path)
    except ValueError:  # a family without a text-encoding class (full CLIP, sentence encoders, BART)
        model = AutoModel.from_pretrained(name_or_path)
        return model.get_encoder() if getattr(hf_config, "is_encoder_decoder", False) else model


TEXT_ENCODERS = ("hashed", "pretrained")


def check_text_encoder_fields(text_encoder: str, text_encoder_path: str | None, text_ngrams: int) -> None:
    """The text fields of a policy config, checked when the config is built and again by `make_text_encoder`."""
    if text_encoder not in TEXT_ENCODERS:
        raise ValueError(f"Unknown text encoder {text_encoder!r}: text_encoder must be 'hashed' or 'pretrained'.")
    if text_encoder == "pretrained" and not text_encoder_path:
        raise ValueError("text_encoder='pretrained' needs text_encoder_path (a local directory or Hub id).")
    if text_ngrams < 1:
        raise ValueError(f"text_ngrams must be >= 1 (1 = words only). Got {text_ngrams=}.")
    if text_encoder == "pretrained" and text_ngrams != 1:
        raise ValueError(f"text_ngrams={text_ngrams} applies to the hashed encoder only; a pretrained encoder has its own tokenizer.")


def make_text_encoder(kind: str, cond_dim: int, pretrained_path: str | None, vocab_size: int, max_tokens: int,
                      ngrams: int = 1) -> nn.Module:
    check_text_encoder_fields(kind, pretrained_path, ngrams)
    if kind == "hashed":
        return HashedWordTextEncoder(cond_dim, vocab_size=vocab_size, max_tokens=max_tokens, ngrams=ngrams)
    return FrozenPretrainedTextEncoder(pretrained_path, cond_dim, max_tokens=max_tokens)
