"""Bridge-Prompt training augmentation on clip tensors (torchvision.transforms.v2 functional).

In the reference's order: one multi-scale crop for the whole clip (scales 1/.875/.75/.66 of the
shorter side, a size within 3 px of the input size taken as the input size, width and height
chosen at most one scale apart, placed on a fixed 13-point grid) resized to the input size; a
horizontal flip of the whole clip with p=0.5; colour jitter (brightness .4, contrast .4,
saturation .2, hue .1, random order) with p=0.8; grayscale with p=0.2 per clip.

Colour jitter, as the code's ``GroupRandomColorJitter`` does it: switched on once per clip
(``jitter_per="clip"``, one draw against p), then a new ``ColorJitter`` draw -- order and
factors -- for every frame (``jitter_factors="frame"``). ``jitter_per="frame"`` switches it
per frame instead; ``jitter_factors="clip"`` shares one draw among the clip's frames.

The crop works on what ``TuningData.read_clip`` decodes: by default (``crop_area="square"``)
the centre square, shorter side resized to ``read_size``; the scales and grid are the same,
relative to that square. ``crop_area="frame"`` reads the whole frame at its own resolution
and crops that, as the code cropped the whole 640x480 frame (slower: full frames decoded).

The flip is on by default because the paper's code flips, but note that it swaps the left and
right hands while the gesture text (e.g. "pulling suture with left hand") still names the
original hand; ``hflip=False`` keeps text and image consistent.

Every random draw comes from the ``torch.Generator`` passed in, so a sample's augmentation
depends only on its seed, never on the order or process it was made in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import torch
from torchvision.transforms import InterpolationMode
from torchvision.transforms.v2 import functional as TF

#: The 13 crop positions, in quarters of the free space (x, y).
CROP_GRID = ((0, 0), (4, 0), (0, 4), (4, 4), (2, 2), (0, 2), (4, 2), (2, 4), (2, 0),
             (1, 1), (3, 1), (1, 3), (3, 3))


@dataclass(frozen=True)
class AugmentConfig:
    size: int
    scales: tuple[float, ...] = (1.0, 0.875, 0.75, 0.66)
    max_distort: int = 1
    hflip: bool = True
    hflip_p: float = 0.5
    jitter: tuple[float, float, float, float] = (0.4, 0.4, 0.2, 0.1)
    jitter_p: float = 0.8
    jitter_per: Literal["clip", "frame"] = "clip"  #: when jitter is switched on
    jitter_factors: Literal["frame", "clip"] = "frame"  #: who draws new factors
    grayscale_p: float = 0.2

#: The code's snap: a crop side this close to the input size is taken as the input size.
SNAP_PX = 3


def _uniform(gen: torch.Generator, low: float, high: float) -> float:
    return low + (high - low) * float(torch.rand((), generator=gen))


def _chance(gen: torch.Generator, p: float) -> bool:
    return p > 0 and float(torch.rand((), generator=gen)) < p


def _crop_box(h: int, w: int, cfg: AugmentConfig, gen: torch.Generator
              ) -> tuple[int, int, int, int]:
    base = min(h, w)
    sizes = [max(1, int(base * s)) for s in cfg.scales]
    sizes = [cfg.size if abs(x - cfg.size) < SNAP_PX else x for x in sizes]
    pairs = [(cw, ch) for i, ch in enumerate(sizes) for j, cw in enumerate(sizes)
             if abs(i - j) <= cfg.max_distort]
    cw, ch = pairs[int(torch.randint(len(pairs), (), generator=gen))]
    gx, gy = CROP_GRID[int(torch.randint(len(CROP_GRID), (), generator=gen))]
    left = gx * ((w - cw) // 4)
    top = gy * ((h - ch) // 4)
    return top, left, ch, cw


def _jitter_params(cfg: AugmentConfig, gen: torch.Generator, n: int
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """Per image: the order of the four adjustments (n, 4) and their factors (n, 4)."""
    b, c, s, h = cfg.jitter
    order = torch.stack([torch.randperm(4, generator=gen) for _ in range(n)])
    low = torch.tensor([max(0.0, 1 - b), max(0.0, 1 - c), max(0.0, 1 - s), -h])
    high = torch.tensor([1 + b, 1 + c, 1 + s, h])
    factors = low + (high - low) * torch.rand(n, 4, generator=gen)
    return order, factors


def _blend(x: torch.Tensor, other: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
    return (x * f + other * (1 - f)).clamp_(0, 1)


def _brightness(x: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
    return (x * f).clamp_(0, 1)


def _contrast(x: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
    mean = TF.rgb_to_grayscale(x).mean(dim=(-3, -2, -1), keepdim=True)
    return _blend(x, mean, f)


def _saturation(x: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
    return _blend(x, TF.rgb_to_grayscale(x), f)


def _hue(x: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
    """Rotate each image's hue by ``f`` (a fraction of a turn) in HSV space.

    RGB -> hue sector from the largest channel; back with the closed form
    ``c_n = v - v*s*clamp(min(k, 4 - k), 0, 1)``, ``k = (n + 6h) mod 6`` for n = 5, 3, 1.
    Matches ``adjust_hue`` image by image (tested) at a fraction of the operations.
    """
    v, arg = x.max(dim=-3)
    delta = v - x.amin(dim=-3)  # = v * s
    diff = (x.roll(-1, dims=-3) - x.roll(-2, dims=-3)).gather(-3, arg.unsqueeze(-3)).squeeze(-3)
    h6 = (diff / delta.clamp(min=1e-12) + 2 * arg + 6 * f.view(-1, 1, 1)).remainder(6)
    n = torch.tensor([5.0, 3.0, 1.0], device=x.device, dtype=x.dtype).view(3, 1, 1)
    k = (n + h6.unsqueeze(-3)).remainder(6)
    weight = torch.minimum(k, 4 - k).clamp_(0, 1)
    return (v.unsqueeze(-3) - delta.unsqueeze(-3) * weight).clamp_(0, 1)


_ADJUST = (_brightness, _contrast, _saturation, _hue)


def color_jitter(x: torch.Tensor, order: torch.Tensor, factors: torch.Tensor) -> torch.Tensor:
    """ColorJitter on a batch (N, 3, H, W) with each image's own order and factors
    (in place: ``x`` is overwritten and returned)."""
    for position in range(4):
        for op in range(4):
            rows = (order[:, position] == op).nonzero().squeeze(1)
            if rows.numel() == 0:
                continue
            f = factors[rows, op].to(x.device, x.dtype)
            view = f if op == 3 else f.view(-1, 1, 1, 1)
            x[rows.to(x.device)] = _ADJUST[op](x[rows.to(x.device)], view)
    return x


def jitter_schedule(n: int, cfg: AugmentConfig, gen: torch.Generator) -> torch.Tensor:
    """(n,) bool: which of a clip's ``n`` frames are colour-jittered. ``jitter_per="clip"``:
    all or none, one draw against ``jitter_p`` (the code); ``"frame"``: one draw per frame."""
    if cfg.jitter_per == "clip":
        return torch.full((n,), _chance(gen, cfg.jitter_p))
    return torch.rand(n, generator=gen) < cfg.jitter_p


def augment_clip(frames: torch.Tensor, cfg: AugmentConfig, gen: torch.Generator) -> torch.Tensor:
    """``frames``: (T, H, W, 3) uint8 on any device -> (T, 3, size, size) float in [0, 1].

    Random draws use ``gen`` (a CPU generator); the pixels stay on ``frames.device``.
    """
    x = frames.permute(0, 3, 1, 2).float().div_(255)
    top, left, ch, cw = _crop_box(x.shape[-2], x.shape[-1], cfg, gen)
    x = TF.resized_crop(x, top, left, ch, cw, [cfg.size, cfg.size],
                        interpolation=InterpolationMode.BILINEAR, antialias=True).clamp_(0, 1)
    if cfg.hflip and _chance(gen, cfg.hflip_p):
        x = TF.horizontal_flip(x)
    if cfg.jitter_p > 0:
        n = x.shape[0]
        active = jitter_schedule(n, cfg, gen)
        if cfg.jitter_factors == "clip":
            order, factors = _jitter_params(cfg, gen, 1)
            order, factors = order.expand(n, 4), factors.expand(n, 4)
        else:
            order, factors = _jitter_params(cfg, gen, n)
        rows = active.nonzero().squeeze(1)
        if rows.numel():
            x[rows.to(x.device)] = color_jitter(x[rows.to(x.device)], order[rows], factors[rows])
    if _chance(gen, cfg.grayscale_p):
        x = TF.rgb_to_grayscale(x, num_output_channels=3)
    return x


def normalize(x: torch.Tensor, mean: Sequence[float], std: Sequence[float]) -> torch.Tensor:
    """Channel normalisation of (..., 3, H, W) floats in [0, 1]."""
    return TF.normalize(x, list(mean), list(std))
