"""The ``sky`` effect: pixels whose ray hits no geometry.

Their depth is ``+inf`` (``depth = "inf"``) or ``0`` (``"zero"``), their normal and albedo are zero, and their
radiance is a horizon-to-zenith gradient by the ray's height. Sky radiance is not noisy: SSGI estimates the
light bouncing off surfaces, and there is none here. Without the effect, a miss is an error (the scene is
not closed) rather than silently black pixels.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from .description import SkyEffect

__all__ = ["sky_depth_value", "sky_radiance"]


def sky_depth_value(config: SkyEffect) -> float:
    """The depth written to sky pixels: ``inf`` or ``0.0``."""
    return math.inf if config.depth == "inf" else 0.0


def sky_radiance(directions: Tensor, config: SkyEffect) -> Tensor:
    """Sky radiance ``(N, 3)`` for world ray directions ``(N, 3)`` (any length).

    Example:
        >>> up = torch.tensor([[0.0, 1.0, 0.0]])
        >>> sky_radiance(up, SkyEffect(zenith=(0, 0, 1), horizon=(1, 1, 1))).tolist()
        [[0.0, 0.0, 1.0]]
    """
    height = (directions[:, 1] / directions.norm(dim=-1).clamp_min(1e-12)).clamp(0.0, 1.0)[:, None]
    zenith = torch.tensor(config.zenith, dtype=directions.dtype, device=directions.device)
    horizon = torch.tensor(config.horizon, dtype=directions.dtype, device=directions.device)
    return horizon + height.sqrt() * (zenith - horizon)
