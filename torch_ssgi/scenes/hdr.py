"""The ``hdr`` effect: emitters scaled so the brightest emission channel is ``peak`` (beyond float16's 65504).

What the camera sees of an emitter is its (scaled) emission; the scene is still lit by the point light, so
only the emitter pixels (and fireflies riding on them) leave float16 range. Without the effect, emission is
used as written (the scene checks it stays within float16).
"""

from __future__ import annotations

from torch import Tensor

from .description import HdrEffect

__all__ = ["emission_scale", "scale_emission"]


def emission_scale(config: HdrEffect, max_emission: float) -> float:
    """The factor that takes the scene's brightest emission channel ``max_emission`` (> 0) to ``peak``.

    Example:
        >>> emission_scale(HdrEffect(peak=1e5), 4.0)
        25000.0
    """
    return config.peak / max_emission


def scale_emission(emission: Tensor, config: HdrEffect, max_emission: float) -> Tensor:
    """Emitted radiance ``(B, 3, H, W)`` scaled by :func:`emission_scale`."""
    return emission * emission_scale(config, max_emission)
