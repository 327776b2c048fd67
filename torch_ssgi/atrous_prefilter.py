"""Per-pixel fields the a-trous filter's passes read (:mod:`torch_ssgi.atrous`): the 3x3 prefilter of the
variance, the luminance guide of pass 0 (``prefilter_luminance``) and the passes' depth scales
(``depth_step_power``). The native kernel and the WGSL twin compute the same; these are the torch forms.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from ._finite import finite_weight
from .bilateral import _prepare_guides, accumulation_dtype, check_blur_inputs
from .emitters import check_mask
from .variance import luminance

__all__ = ["depth_scales", "luminance_guide", "prefilter_variance"]


def prefilter_variance(var: Tensor) -> Tensor:
    """The 3x3 ``[1, 2, 1]^2 / 16`` blur of ``var`` ``(B, 1, H, W)`` with clamped coordinates.

    Example:
        >>> import torch
        >>> prefilter_variance(torch.ones(1, 1, 3, 4)).unique().tolist()
        [1.0]
    """
    # / 16 at the end: 5 passes instead of the 17 of nine weighted taps (the WGSL twin sums the nine taps;
    # the two agree to float32 rounding).
    return _sum121(var).mul_(1.0 / 16.0)


def _sum121(v: Tensor, pad: int = 0) -> Tensor:
    """The 3x3 ``[1, 2, 1]^2`` sum of ``v`` ``(B, 1, H, W)`` (clamped coordinates): separable, along rows
    then columns. ``pad >= 1``: ``v`` stores the frame replicate-padded by ``pad`` pixels per side
    (``(B, 1, H + 2 pad, W + 2 pad)``), whose inner 1-pixel border is the padding the sum reads."""
    if pad:
        p = v[:, :, pad - 1 : v.shape[2] - pad + 1, pad - 1 : v.shape[3] - pad + 1]
    else:
        p = F.pad(v, (1, 1, 1, 1), mode="replicate")
    H, W = p.shape[2] - 2, p.shape[3] - 2
    rows = (p[..., :W] + p[..., 2:]).add_(p[..., 1 : W + 1], alpha=2.0)
    return (rows[:, :, :H] + rows[:, :, 2:]).add_(rows[:, :, 1 : H + 1], alpha=2.0)


def depth_scales(passes: int, depth_step_power: float) -> list[float]:
    """Per pass ``i``, the factor ``2^(-i p)`` of its depth differences: the tolerance
    ``sigma_depth * step^p``. Exactly 1 for pass 0 and for ``p = 0`` (the float32 paths round it).

    Example:
        >>> depth_scales(4, 2.0)
        [1.0, 0.25, 0.0625, 0.015625]
    """
    return [2.0 ** (-i * depth_step_power) for i in range(passes)]


def _guide_of(radiance: Tensor, geom: Tensor, finite: bool = False, lum: Tensor | None = None) -> Tensor:
    """The luminance guide of ``radiance`` ``(B, C, H, W)`` (accumulation dtype) with the filter's geometry
    mask ``geom`` ``(B, 1, H, W)`` (bool, exclusions applied): see :func:`luminance_guide`. ``finite``:
    ``radiance`` is known to be finite (the same values, without the sanitising); ``lum``: its luminance,
    if the caller has it (read, not written)."""
    lum = luminance(radiance) if lum is None else lum
    if finite:
        gate = geom
    else:
        ok = finite_weight(radiance)
        # The luminance of the sanitised radiance (a pixel with a non-finite channel counts as 0) without
        # sanitising its channels: a finite pixel's luminance is the same sum, a non-finite pixel's is
        # non-finite and times 0 NaN, which becomes 0. The infinities kept are those of finite channels
        # whose sum overflows, as the sanitised channels give them.
        lum = torch.nan_to_num(lum * ok, nan=0.0, posinf=math.inf, neginf=-math.inf)
        gate = ok * geom
    # The weights / 16 before the sums (exact: a power of two), so the sum of 9 values that are each
    # below the float maximum never overflows, as the native kernel sums them.
    k = (gate * (1.0 / 16.0)).to(lum.dtype)  # the sample gate, / 16
    den = _sum121(k)
    blurred = _sum121(lum * k) / den.clamp_min(torch.finfo(den.dtype).tiny)
    return torch.where(den > 0, blurred, lum)


def luminance_guide(radiance: Tensor, depth: Tensor, normal: Tensor, exclude: Tensor | None = None) -> Tensor:
    """The luminance that pass 0 of :func:`atrous_filter` compares with ``prefilter_luminance=True``.

    ``lg(p) = sum_o k(o) g(p + o) l(p + o) / sum_o k(o) g(p + o)`` over the 3x3 offsets ``o`` with
    ``k = [1, 2, 1]^2 / 16`` (coordinates clamped to the image), ``l`` the luminance
    (:func:`torch_ssgi.variance.luminance`) of the sanitised radiance (a pixel with a non-finite channel
    counts as 0) and ``g`` the filter's sample gate: finite radiance, depth and normal, not ``exclude``d.
    Where the gate is 0 on the whole window, ``lg(p) = l(p)``. One noisy sample, the centre's above all,
    then no longer decides the luminance term of the first pass, whose taps are the closest.

    Args:
        radiance: ``(B, C, H, W)``, float16/bfloat16/float32/float64.
        depth: ``(B, 1, H, W)``, same dtype and device.
        normal: ``(B, 3, H, W)``, same dtype and device.
        exclude: optional bool ``(B, 1, H, W)``, same device: pixels that give no weight.

    Returns:
        ``(B, 1, H, W)`` float32 (float64 for float64 radiance).

    Example:
        >>> import torch
        >>> x = torch.ones(1, 3, 4, 5); x[0, :, 1, 1] = 17.0          # one bright sample
        >>> d = torch.ones(1, 1, 4, 5); n = torch.zeros(1, 3, 4, 5); n[:, 2] = 1
        >>> round(luminance_guide(x, d, n)[0, 0, 1, 1].item(), 6)     # (17 * 4 + 12) / 16
        5.0
    """
    check_blur_inputs(radiance, depth, normal)
    if exclude is not None:
        check_mask("exclude", exclude, radiance)
    acc = accumulation_dtype(radiance.dtype)
    _, _, geom = _prepare_guides(depth.to(acc), normal.to(acc), 1.0)
    if exclude is not None:
        geom = geom & ~exclude
    return _guide_of(radiance.to(acc), geom)
