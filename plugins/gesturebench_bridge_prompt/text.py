"""Prompt strings -> CLIP text embeddings, each distinct string once, at its own length.

Two savings over the reference, neither of which changes a number:

- a step's prompts are deduplicated (the ordinal prompts are the same for every clip, empty-slot
  and count prompts repeat) and gathered back by index;
- CLIP's text transformer is causal and pools at the end-of-text token, so the padding after
  it never influences the result: each group of prompts runs at its longest length instead of
  the 77-token context (groups are lengths rounded up to ``bucket`` tokens).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


def dedupe(strings: Sequence[str]) -> tuple[list[str], list[int]]:
    """Distinct strings in first-seen order, and each input's position among them."""
    where: dict[str, int] = {}
    inverse = [where.setdefault(s, len(where)) for s in strings]
    return list(where), inverse


class PromptTokens:
    """Tokenizes with a per-string cache (the same prompts recur every step)."""

    def __init__(self, tokenizer, context_length: int = 77) -> None:
        self.tokenizer = tokenizer
        self.context_length = context_length
        self._cache: dict[str, torch.Tensor] = {}

    def __call__(self, strings: Sequence[str]) -> torch.Tensor:
        missing = [s for s in dict.fromkeys(strings) if s not in self._cache]
        if missing:
            for s, row in zip(missing, self.tokenizer(missing, context_length=self.context_length),
                              strict=True):
                self._cache[s] = row
        return torch.stack([self._cache[s] for s in strings])


def can_trim(clip: nn.Module) -> bool:
    """True when the text tower is causal with end-of-text pooling (open_clip's CLIP)."""
    return (getattr(clip, "text_pool_type", None) == "argmax"
            and getattr(clip, "attn_mask", None) is not None
            and hasattr(clip, "token_embedding") and hasattr(clip, "transformer"))


def _encode_trimmed(clip: nn.Module, tokens: torch.Tensor) -> torch.Tensor:
    """open_clip's text forward on tokens cut after the longest end-of-text token."""
    length = int(tokens.argmax(dim=-1).max()) + 1
    tokens = tokens[:, :length]
    cast = clip.transformer.get_cast_dtype()
    x = clip.token_embedding(tokens).to(cast) + clip.positional_embedding[:length].to(cast)
    x = clip.transformer(x, attn_mask=clip.attn_mask[:length, :length])
    x = clip.ln_final(x)
    x = x[torch.arange(x.shape[0], device=x.device), tokens.argmax(dim=-1)]
    proj = clip.text_projection
    if proj is None:
        return x
    return proj(x) if isinstance(proj, nn.Linear) else x @ proj


def encode_text(clip: nn.Module, tokens: torch.Tensor, *, trim: bool = True,
                bucket: int = 16) -> torch.Tensor:
    """(N, 77) token ids -> (N, D) text embeddings, in input order."""
    if not (trim and can_trim(clip)):
        return clip.encode_text(tokens)
    ends = tokens.argmax(dim=-1) + 1
    groups = torch.div(ends + bucket - 1, bucket, rounding_mode="floor")
    out: torch.Tensor | None = None
    for g in torch.unique(groups).tolist():
        rows = (groups == g).nonzero().squeeze(1)
        emb = _encode_trimmed(clip, tokens[rows])
        if out is None:
            out = emb.new_empty((tokens.shape[0], emb.shape[1]))
        out = out.index_copy(0, rows, emb)
    assert out is not None
    return out
