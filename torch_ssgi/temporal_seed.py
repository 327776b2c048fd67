"""The seed mode's cores: the pure blend :func:`temporal_blend` and one frame of its policy
(:mod:`torch_ssgi.temporal` states the policy table)."""

from __future__ import annotations

import torch
from torch import Tensor

from ._checks import check_image, check_same_layout, check_unit_interval
from ._finite import finite_pixels
from .temporal_slots import history_dtype

__all__ = ["temporal_blend"]


def temporal_blend(history: Tensor, current: Tensor, blend_factor: float) -> Tensor:
    """The seed's pure blend ``mix(history, current, blend_factor)``, elementwise, no state, no policy.

    Args:
        history: last frame's result ``(B, C, H, W)``.
        current: this frame ``(B, C, H, W)``, same dtype and device.
        blend_factor: weight of ``current`` in [0, 1]; 0 returns ``history``, 1 returns ``current``.

    Returns:
        ``history + blend_factor * (current - history)``, ``(B, C, H, W)``. With 0 and 1 the result is
        exactly ``history`` and ``current``.

    Example:
        >>> import torch
        >>> temporal_blend(torch.zeros(1, 1, 1, 1), torch.ones(1, 1, 1, 1), 0.1).item()
        0.10000000149011612
    """
    check_image("history", history)
    check_image("current", current)
    check_same_layout("current", current, "history", history)
    blend_factor = check_unit_interval("blend_factor", blend_factor)
    if blend_factor == 0.0:
        return history.clone()
    if blend_factor == 1.0:
        return current.clone()
    return torch.lerp(history, current, blend_factor)


def _accumulate(history: Tensor | None, current: Tensor, blend_factor: float) -> tuple[Tensor, Tensor]:
    """One frame of the policy table above. Returns ``(output, new_history)``; ``history`` may be None."""
    acc = history_dtype(current.dtype)
    cur = current.to(acc)
    valid = finite_pixels(cur)
    cur = torch.where(valid, cur, 0.0)
    if history is None:
        new_history = torch.where(valid, cur, torch.nan)
    else:
        filled = ~torch.isnan(history[:, :1])
        blended = torch.lerp(torch.where(filled, history, cur), cur, blend_factor)
        new_history = torch.where(valid, blended, history)
    output = torch.nan_to_num(new_history, nan=0.0)
    return output.to(current.dtype), new_history.detach()
