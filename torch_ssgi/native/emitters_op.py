"""``torch_ssgi::emitters_native`` and ``torch_ssgi::emitter_segment_native``: the C++ emitter search
(``emitters.cpp``) as ``torch.library`` ops.

One call runs :func:`torch_ssgi.emitters.find_emitters`'s rule on CPU tensors with 3 channels (float16 and
bfloat16 are read in float32, as the torch path does) with ``torch.get_num_threads()`` threads: the same
bool mask, bit for bit, as the torch path; the segment op adds, in the same call, the segment of
:func:`torch_ssgi.emitter_rim.find_segment` (the mask's ring and its coverage evidence) and its box. What
it supports: :func:`torch_ssgi.emitters.native_unsupported`. The masks are not differentiable; custom
operators with fake (meta) implementations, so they run inside ``torch.compile`` graphs as opaque calls.
"""

from __future__ import annotations

import ctypes
import functools

import torch
from torch import Tensor

from .build import load_kernel

__all__ = ["emitter_segment_native", "emitters_native"]

#: The C++ source behind the op (the name :mod:`torch_ssgi.emitters` resolves "auto" with).
KERNEL = "emitters.cpp"

_P, _I, _F, _C = ctypes.c_void_p, ctypes.c_int64, ctypes.c_float, ctypes.c_int


@functools.cache
def _entry():
    fn = load_kernel(KERNEL).ssgi_emitters_f32
    fn.argtypes = [_P, _P, _P, _P, _I, _I, _I, _I, _F, _C, _F, _P, _C, _C, _P, _P, _I, _I]
    fn.restype = ctypes.c_int
    return fn


@functools.cache
def torch_add_fuses() -> bool:
    """Whether this torch build's ``add(alpha=)`` on float32 CPU tensors rounds once (an fma, as ATen's vector
    kernels do) or twice: the kernel computes the luminance the same way, so the masks agree bit for bit."""
    import numpy as np

    from ..variance import LUMA_WEIGHTS, luminance

    g = torch.Generator().manual_seed(0)
    x = torch.rand(1, 3, 64, 64, generator=g) * 100.0
    got = luminance(x).numpy().ravel()
    a = x.numpy().reshape(3, -1)
    r, gw, b = (np.float32(v) for v in LUMA_WEIGHTS)
    f64 = np.float64
    # Once: the exact a + b * c (its product is exact in float64) rounded to float32.
    once = ((a[0] * r).astype(f64) + a[1].astype(f64) * f64(gw)).astype(np.float32)
    once = (once.astype(f64) + a[2].astype(f64) * f64(b)).astype(np.float32)
    twice = ((a[0] * r) + (a[1] * gw)) + (a[2] * b)  # float32 numpy: every operation rounds
    return (got == once).sum() >= (got == twice).sum()


def _run(radiance, depth, normal, stride, ratio, min_neighbours, tolerance, segment=None, rim=0, reach=0):
    """The kernel's mask ``(B, 1, H, W)`` bool; with ``segment``, ``(mask, segment, box)`` (box: int64
    ``(4,)``)."""
    from ..variance import LUMA_WEIGHTS

    f32 = torch.float32
    x, d, n = (t.detach().to(f32).contiguous() for t in (radiance, depth, normal))
    B, _, H, W = x.shape
    out = torch.empty((B, 1, H, W), dtype=torch.bool)
    seg = torch.empty((B, 1, H, W), dtype=torch.bool) if segment else None
    box = torch.zeros(4, dtype=torch.int64) if segment else None
    luma = torch.tensor(LUMA_WEIGHTS, dtype=f32)
    rc = _entry()(
        x.data_ptr(),
        d.data_ptr(),
        n.data_ptr(),
        out.data_ptr(),
        B,
        H,
        W,
        stride,
        ratio,
        min_neighbours,
        tolerance,
        luma.data_ptr(),
        int(torch_add_fuses()),
        torch.get_num_threads(),
        None if seg is None else seg.data_ptr(),
        None if box is None else box.data_ptr(),
        rim,
        reach,
    )
    if rc != 0:
        raise RuntimeError(
            f"native emitter kernel failed (code {rc}: "
            f"{'invalid sizes or options' if rc == 1 else 'out of memory or threads'}) "
            f"on radiance {tuple(x.shape)}"
        )
    return out if seg is None else (out, seg, box)


@torch.library.custom_op("torch_ssgi::emitters_native", mutates_args=(), device_types="cpu")
def emitters_native(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    stride: int,
    ratio: float,
    min_neighbours: int,
    tolerance: float,
) -> Tensor:
    """The mask of :func:`torch_ssgi.emitters.find_emitters` (inputs checked and supported) in C++.

    Shapes: radiance ``(B, 3, H, W)``, depth ``(B, 1, H, W)``, normal ``(B, 3, H, W)`` on the CPU;
    ``stride``: the level's subsample step. Returns ``(B, 1, H, W)`` bool.
    """
    return _run(radiance, depth, normal, stride, ratio, min_neighbours, tolerance)


@emitters_native.register_fake
def _(radiance, depth, normal, stride, ratio, min_neighbours, tolerance):
    B, _, H, W = radiance.shape
    return radiance.new_empty((B, 1, H, W), dtype=torch.bool)


@torch.library.custom_op("torch_ssgi::emitter_segment_native", mutates_args=(), device_types="cpu")
def emitter_segment_native(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    stride: int,
    ratio: float,
    min_neighbours: int,
    tolerance: float,
    rim: int,
    reach: int,
) -> tuple[Tensor, Tensor, Tensor]:
    """:func:`emitters_native`'s mask and, from the same pass, the segment of
    :func:`torch_ssgi.emitter_rim.find_segment` (``rim``, ``reach`` >= 0).

    Returns ``(mask, segment, box)``: ``(B, 1, H, W)`` bool each, and int64 ``(4,)``, the segment's
    ``(y0, y1, x0, x1)`` over the batch (end exclusive; all 0 when the segment is empty).
    """
    return _run(radiance, depth, normal, stride, ratio, min_neighbours, tolerance, True, rim, reach)


@emitter_segment_native.register_fake
def _(radiance, depth, normal, stride, ratio, min_neighbours, tolerance, rim, reach):
    B, _, H, W = radiance.shape
    mask = radiance.new_empty((B, 1, H, W), dtype=torch.bool)
    return mask, torch.empty_like(mask), radiance.new_empty((4,), dtype=torch.int64)
