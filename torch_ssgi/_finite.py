"""The per-pixel finiteness test every pass uses for its hard-case policy."""

from __future__ import annotations

from torch import Tensor


def finite_pixels(t: Tensor) -> Tensor:
    """``(B, 1, H, W)`` bool: every channel of ``t`` ``(B, C, H, W)`` is finite.

    ``v * 0`` is 0 for finite ``v`` and NaN for NaN or +-inf, so one channel sum and one comparison replace
    ``isfinite(t).all(1)``, which costs two comparisons and an abs per channel (a third of the eager blur).
    """
    return (t * 0.0).sum(dim=1, keepdim=True) == 0
