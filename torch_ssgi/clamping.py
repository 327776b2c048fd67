"""Neighbourhood clamping (variance clipping) of the temporal history against ghosting and lag.

The history is clipped, channel by channel, into the box ``mean +- gamma * std`` of the current frame's
3x3 neighbourhood (valid samples only, coordinates clamped to the image), widened to contain the current
sample itself, so a history that agrees with the current pixel is never pulled away from it (at the edge
of a flat region ``mean + std`` can fall short of the pixel's own value). For 3-channel input the box is
taken in YCoCg, which separates luma from chroma and is exactly invertible (a shift-free linear map), so
the box hugs the colour distribution tighter than an RGB box; other channel counts use their own
channels. kornia has no YCoCg conversion, hence the two small functions below; the 3x3 means are one
pass of shifted sums over replicate-padded ``[v, x v, x^2 v]`` (6x faster here than three
``kornia.filters.box_blur`` calls).
"""

from __future__ import annotations

import torch
from torch import Tensor

from .bilateral import _pad_columns

__all__ = ["clip_box", "clip_history", "rgb_to_ycocg", "ycocg_to_rgb"]

#: Variance floor so that ``sqrt`` keeps a finite gradient on flat neighbourhoods (std >= 1e-6).
VARIANCE_EPS = 1e-12


def rgb_to_ycocg(rgb: Tensor) -> Tensor:
    """``(B, 3, H, W)`` RGB to YCoCg: ``Y = R/4 + G/2 + B/4, Co = (R - B)/2, Cg = -R/4 + G/2 - B/4``."""
    r, g, b = rgb[:, 0:1], rgb[:, 1:2], rgb[:, 2:3]
    return torch.cat([0.25 * r + 0.5 * g + 0.25 * b, 0.5 * (r - b), -0.25 * r + 0.5 * g - 0.25 * b], dim=1)


def ycocg_to_rgb(ycocg: Tensor) -> Tensor:
    """Inverse of :func:`rgb_to_ycocg`: ``R = Y + Co - Cg, G = Y + Cg, B = Y - Co - Cg``."""
    y, co, cg = ycocg[:, 0:1], ycocg[:, 1:2], ycocg[:, 2:3]
    return torch.cat([y + co - cg, y + cg, y - co - cg], dim=1)


def _to_space(x: Tensor, space: str) -> Tensor:
    return rgb_to_ycocg(x) if space == "ycocg" and x.shape[1] == 3 else x


def _from_space(x: Tensor, space: str) -> Tensor:
    return ycocg_to_rgb(x) if space == "ycocg" and x.shape[1] == 3 else x


def _replicate_pad(t: Tensor, top: int, bottom: int) -> Tensor:
    """``t`` with one replicated column on each side and ``top`` / ``bottom`` replicated rows.

    The same values as ``F.pad(mode="replicate")``, written as concatenations so that under
    ``torch.compile`` they become vector loads instead of clamped scalar ones.
    """
    t = _pad_columns(t, 1)
    return torch.cat([t[:, :, :1]] * top + [t] + [t[:, :, -1:]] * bottom, dim=2)


def clip_box(
    current: Tensor,
    valid: Tensor,
    gamma: float,
    space: str = "ycocg",
    rows: tuple[int, int] | None = None,
) -> tuple[Tensor, Tensor]:
    """The clip box of each pixel in the clipping space: ``(low, high)``, each ``(B, C, h, W)``.

    Args:
        current: this frame ``(B, C, H, W)``, non-finite samples already replaced (any finite value).
        valid: ``(B, 1, H, W)`` bool, the samples that count.
        gamma: half-width of the box in standard deviations, > 0.
        space: ``"ycocg"`` (3 channels only; others fall back to ``"rgb"``) or ``"rgb"``.
        rows: only the rows ``[y0, y1)`` (a row tile, ``h = y1 - y0``); default all.

    Returns:
        ``mean -+ gamma * std`` of the valid 3x3 neighbourhood, widened to contain the pixel's own sample.
    """
    H = current.shape[2]
    y0, y1 = rows if rows is not None else (0, H)
    a, b = max(0, y0 - 1), min(H, y1 + 1)  # the tile and its one-row halo, clamped to the image
    x = _to_space(current[:, :, a:b], space)
    C = x.shape[1]
    v = valid[:, :, a:b].to(x.dtype)
    xv = x * v
    # One 3x3 mean over [v, x v, x^2 v] with replicate borders (clamped coordinates, as in the shaders):
    # nine shifted slices summed in row-major order, then / 9, the WGSL twin's order exactly (E[x^2] -
    # mean^2 cancels catastrophically on flat neighbourhoods, so the order must match for parity). 2x
    # faster here than avg_pool2d.
    p = _replicate_pad(torch.cat([v, xv, x * xv], dim=1), 1 - (y0 - a), 1 - (b - y1))
    h, W = y1 - y0, x.shape[3]
    total = p[..., 0:h, 0:W]
    for dy in range(3):
        for dx in range(3):
            if dy or dx:
                total = total + p[..., dy : dy + h, dx : dx + W]
    sums = total / 9.0
    safe = sums[:, :1].clamp_min(1e-6)
    mean = sums[:, 1 : 1 + C] / safe
    second = sums[:, 1 + C :] / safe
    std = torch.sqrt((second - mean * mean).clamp_min(0.0) + VARIANCE_EPS)
    low, high = mean - gamma * std, mean + gamma * std
    inner = slice(y0 - a, y0 - a + h)
    own = torch.where(valid[:, :, y0:y1], x[:, :, inner], mean)
    return torch.minimum(low, own), torch.maximum(high, own)


def clip_history(history: Tensor, low: Tensor, high: Tensor, space: str = "ycocg") -> Tensor:
    """``history`` ``(B, C, H, W)`` clamped into ``[low, high]`` (:func:`clip_box`), back in its space."""
    return _from_space(torch.minimum(torch.maximum(_to_space(history, space), low), high), space)
