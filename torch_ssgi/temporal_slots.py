"""The history formats of :class:`torch_ssgi.TemporalAccumulation`: dtypes, slot channels, write buffers.

The seed mode's history is the signal itself ``(B, G, H, W)``; the moving mode's *slot* appends the history
length, the depth and the unit normal, ``(B, G + 5, H, W)``, where ``G = C`` (+ 2 luminance moments with
``moments=True``). Every path (eager, compiled, native) reads and writes these formats.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .variance import moments_of


def history_dtype(dtype: torch.dtype) -> torch.dtype:
    """float64 stays float64; every other float dtype keeps its history in float32."""
    return torch.float64 if dtype == torch.float64 else torch.float32


def slot_channels(channels: int, mode: str, moments: bool) -> int:
    """Channels of the history buffer for ``channels`` input channels: the radiance, the luminance
    moments (2, with ``moments``), and in the moving mode the history length, depth and unit normal."""
    values = channels + (2 if moments else 0)
    return values + 5 if mode == "moving" else values


def with_moments(current: Tensor, moments: bool) -> Tensor:
    """``current`` in the history dtype, with its luminance moments (:func:`torch_ssgi.variance.moments_of`)
    after its channels when ``moments``: the signal the fused mode accumulates, ``(B, C [+ 2], H, W)``."""
    cur = current.to(history_dtype(current.dtype))
    return torch.cat([cur, moments_of(cur)], dim=1) if moments else cur


def write_buffer(
    candidate: Tensor | None, read: Tensor | None, shape, dtype, device, memory_format
) -> Tensor:
    """The ping-pong's write buffer ``candidate`` when it fits (shape, dtype, device, layout; not the buffer
    being read), else a fresh one: reusing it saves faulting in a fresh full frame (at 1920x1080 a fresh
    66 MB slot per frame cost ~16k page faults)."""
    if (
        candidate is not None
        and candidate is not read
        and tuple(candidate.shape) == tuple(shape)
        and candidate.dtype == dtype
        and candidate.device == device
        and candidate.is_contiguous(memory_format=memory_format)
    ):
        return candidate
    return torch.empty(shape, device=device, dtype=dtype).contiguous(memory_format=memory_format)
