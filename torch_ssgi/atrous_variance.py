"""Pass 0's variance inputs of :func:`torch_ssgi.atrous_filter`: their checks and the value a caller gives.

A caller gives either a ``variance`` ``(B, 1, H, W)`` or temporal luminance ``moments`` ``(B, 2, H, W)`` with
their ``history_length`` ``(B, 1, H, W)`` and ``max_frames`` (the policy: :mod:`torch_ssgi.atrous`); the
torch path (:func:`torch_ssgi.atrous._core`) and the wgpu twin (:mod:`torch_ssgi.wgpu.atrous`) compute the
given value with :func:`given_variance`, the native kernel the same in its row preparation.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ._checks import check_image, check_same_layout

__all__ = ["check_variance_inputs", "given_variance"]


def check_variance_inputs(radiance, variance, moments, history_length, max_frames) -> None:
    """Raises ``ValueError``/``TypeError`` naming the argument for a bad or contradictory combination."""
    if variance is not None:
        check_image("variance", variance, channels=1)
        check_same_layout("variance", variance, "radiance", radiance, channels=1, same_dtype=False)
    if moments is not None:
        if variance is not None:
            raise ValueError("moments: give either variance or moments (with history_length), not both")
        check_image("moments", moments, channels=2)
        check_same_layout("moments", moments, "radiance", radiance, channels=2, same_dtype=False)
        if history_length is None:
            raise ValueError("moments: needs history_length, the frames each pixel's moments hold")
    if history_length is not None:
        if moments is None:
            raise ValueError("history_length: only used with moments, got no moments")
        check_image("history_length", history_length, channels=1)
        check_same_layout(
            "history_length", history_length, "radiance", radiance, channels=1, same_dtype=False
        )
    if isinstance(max_frames, bool) or not isinstance(max_frames, (int, float)) or not max_frames >= 1:
        raise ValueError(f"max_frames: expected a number >= 1 (inf allowed), got {max_frames!r}")


def given_variance(variance, moments, history, max_frames, acc) -> Tensor | None:
    """The variance the caller gives, sanitised (non-finite or negative: 0), in ``acc``: ``variance``, or
    ``max(m2 - m1^2, 0) / min(max(history, 1), max_frames)`` of temporal ``moments``; None for neither."""
    if moments is not None:
        m1, m2 = moments[:, 0:1].to(acc), moments[:, 1:2].to(acc)
        # A NaN history takes the spatial estimate; as 1 here its pixels' gradient is 0, not NaN.
        var = (m2 - m1 * m1) / history.to(acc).nan_to_num(1.0, math.inf).clamp(1.0, max_frames)
    elif variance is not None:
        var = variance.to(acc)
    else:
        return None
    return torch.nan_to_num(var, nan=0.0, posinf=0.0, neginf=0.0).clamp_min_(0.0)
