"""``torch_ssgi::atrous_native``: the C++ a-trous kernel (``atrous.cpp``) as a ``torch.library`` custom op.

One call runs the whole filter of :func:`torch_ssgi.atrous_filter` on CPU tensors: pass 0's variance (the
given one, sanitised; or the temporal moments' where their history is long enough and the spatial estimate
elsewhere, chosen per pixel in the row preparation; or the spatial estimate), every pass with its depth
scale (``depth_step_power``) and pass 0's luminance guide (``prefilter_luminance``), the variance
propagation; float16/bfloat16 are accumulated in float32 as in the torch path, with
``torch.get_num_threads()`` threads (the kernel releases the GIL). What it supports:
:func:`torch_ssgi.atrous_strategy.native_unsupported` (float64 and the other cases run on the torch path).
Backward recomputes the filter through the torch path and differentiates that: the same function within
float32 rounding. A custom operator with a fake (meta) implementation, so it runs inside ``torch.compile``
graphs as one opaque call.
"""

from __future__ import annotations

import ctypes
import functools
import math

import torch
from torch import Tensor

from ..atrous_strategy import NATIVE_KERNEL
from .build import load_kernel

__all__ = ["atrous_native"]

_P, _I, _F, _C = ctypes.c_void_p, ctypes.c_int64, ctypes.c_float, ctypes.c_int


@functools.cache
def _entry():
    fn = load_kernel(NATIVE_KERNEL).ssgi_atrous_f32
    # x, depth, normal, variance, moments, history, their batch strides, min/max frames, exclude, out,
    # var_out, B, C, H, W, passes, r, rv, spatial, spatial_v, 1 / sigma_depth, sigma_normal, sigma_luminance,
    # eps, luma, the passes' depth scales, prefilter_luminance, threads
    fn.argtypes = [_P] * 6 + [_I, _I, _F, _F, _P, _P, _P, _I, _I, _I, _I, _C, _C, _C, _P, _P, _F, _F, _F, _F]
    fn.argtypes += [_P, _P, _C, _C]
    fn.restype = ctypes.c_int
    return fn


@torch.library.custom_op("torch_ssgi::atrous_native", mutates_args=(), device_types="cpu")
def atrous_native(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    variance: Tensor | None,
    moments: Tensor | None,
    history: Tensor | None,
    max_frames: float,
    passes: int,
    kernel_size: int,
    sigma_spatial: float,
    sigma_depth: float,
    sigma_normal: float,
    sigma_luminance: float | None,
    variance_kernel_size: int,
    return_variance: bool,
    exclude: Tensor | None,
    depth_step_power: float = 0.0,
    prefilter_luminance: bool = False,
) -> tuple[Tensor, Tensor]:
    """The filter of :func:`torch_ssgi.atrous_filter` (inputs checked and supported) in C++.

    Shapes: radiance ``(B, C, H, W)``, depth ``(B, 1, H, W)``, normal ``(B, 3, H, W)``, variance
    ``(B, 1, H, W)`` or None, moments ``(B, 2, H, W)`` with history ``(B, 1, H, W)`` (and ``max_frames``)
    or None, exclude ``(B, 1, H, W)`` bool or None, all on the CPU (variance and moments not both); the
    moments and history may be views of a larger batch (each image's planes contiguous: no copy).
    ``depth_step_power`` (finite, >= 0): pass ``i`` multiplies its depth differences by ``2^(-i p)`` (a
    float32 per pass; 0: none does). ``prefilter_luminance`` (needs ``sigma_luminance``): pass 0 compares the
    luminance guide (:func:`torch_ssgi.atrous.luminance_guide`) instead of the luminance. Both are checked
    here too (``ValueError`` naming the argument), since the kernel must never see them out of range.
    Returns ``(out, var)``: ``out`` ``(B, C, H, W)`` in radiance's dtype; ``var`` the propagated variance
    ``(B, 1, H, W)`` float32 when ``return_variance`` and the luminance term is on, else an empty tensor.
    """
    from ..atrous import LUMINANCE_EPS
    from ..bilateral import gaussian_weights
    from ..variance import LUMA_WEIGHTS, MIN_TEMPORAL_FRAMES

    scales = _depth_scales(depth_step_power, passes)
    if prefilter_luminance and sigma_luminance is None:
        raise ValueError("prefilter_luminance: needs the luminance term, got sigma_luminance=None")
    f32 = torch.float32
    x, d, n = (t.to(f32).contiguous() for t in (radiance, depth, normal))
    lum = sigma_luminance is not None
    v = variance.to(f32).contiguous() if variance is not None and lum else None
    m, m_bs = _images_contiguous(moments.to(f32)) if moments is not None and lum else (None, 0)
    h, h_bs = _images_contiguous(history.to(f32)) if m is not None else (None, 0)
    ex = exclude.contiguous().view(torch.uint8) if exclude is not None else None
    B, C, H, W = x.shape
    out = torch.empty(x.shape, dtype=f32)
    want_var = return_variance and sigma_luminance is not None
    var_out = torch.empty((B, 1, H, W), dtype=f32) if want_var else torch.empty(0, dtype=f32)
    spatial = torch.tensor(gaussian_weights(kernel_size, sigma_spatial), dtype=f32)
    spatial_v = torch.tensor(gaussian_weights(variance_kernel_size, sigma_spatial), dtype=f32)
    luma = torch.tensor(LUMA_WEIGHTS, dtype=f32)
    rc = _entry()(
        x.data_ptr(),
        d.data_ptr(),
        n.data_ptr(),
        v.data_ptr() if v is not None else None,
        m.data_ptr() if m is not None else None,
        h.data_ptr() if h is not None else None,
        m_bs,
        h_bs,
        float(MIN_TEMPORAL_FRAMES),
        max_frames,
        ex.data_ptr() if ex is not None else None,
        out.data_ptr(),
        var_out.data_ptr() if want_var else None,
        B,
        C,
        H,
        W,
        passes,
        kernel_size // 2,
        variance_kernel_size // 2,
        spatial.data_ptr(),
        spatial_v.data_ptr(),
        1.0 / sigma_depth,
        sigma_normal,
        sigma_luminance if sigma_luminance is not None else 0.0,
        LUMINANCE_EPS,
        luma.data_ptr(),
        scales.data_ptr() if scales is not None else None,
        int(bool(prefilter_luminance)),
        torch.get_num_threads(),
    )
    if rc != 0:
        raise RuntimeError(
            f"native a-trous kernel failed (code {rc}: "
            f"{'invalid sizes or options' if rc == 1 else 'out of memory or threads'}) "
            f"on radiance {tuple(x.shape)}"
        )
    return out.to(radiance.dtype), var_out


def _depth_scales(depth_step_power: float, passes: int) -> Tensor | None:
    """The passes' factors of their depth differences (:func:`torch_ssgi.atrous.depth_scales`) as float32
    ``(passes,)``, or None for ``depth_step_power == 0`` (every factor 1: the kernel skips the
    multiply). Raises ``ValueError`` for a negative or non-finite ``depth_step_power``."""
    p = float(depth_step_power)
    if not (math.isfinite(p) and p >= 0.0):
        raise ValueError(f"depth_step_power: expected a finite float >= 0, got {depth_step_power!r}")
    if p == 0.0:
        return None
    from ..atrous import depth_scales

    return torch.tensor(depth_scales(passes, p), dtype=torch.float32)


def _images_contiguous(t: Tensor) -> tuple[Tensor, int]:
    """``(t, its batch stride)`` where each image of ``t`` ``(B, K, H, W)`` is contiguous (a channel slice
    of a larger buffer, as the temporal history's moments are), else a contiguous copy and its stride."""
    if not t[0].is_contiguous():
        t = t.contiguous()
    return t, t.stride(0)


@atrous_native.register_fake
def _(
    radiance,
    depth,
    normal,
    variance,
    moments,
    history,
    max_frames,
    passes,
    kernel_size,
    sigma_spatial,
    sigma_depth,
    sigma_normal,
    sigma_luminance,
    variance_kernel_size,
    return_variance,
    *rest,
):
    B, _, H, W = radiance.shape
    var_shape = (B, 1, H, W) if return_variance and sigma_luminance is not None else (0,)
    return radiance.new_empty(radiance.shape), radiance.new_empty(var_shape, dtype=torch.float32)


#: The op's tensor inputs: its first arguments (radiance, depth, normal, variance, moments, history).
_TENSORS = 6


def _setup_context(ctx, inputs, output):
    ctx.save_for_backward(*(t for t in inputs[:_TENSORS] if t is not None))
    ctx.present = [t is not None for t in inputs[:_TENSORS]]
    ctx.params = inputs[_TENSORS:]


def _backward(ctx, grad_out, grad_var):
    from ..atrous import _core

    saved = iter(ctx.saved_tensors)
    leaves = [next(saved) if present else None for present in ctx.present]
    needs = ctx.needs_input_grad[:_TENSORS]
    leaves = [None if t is None else t.detach().requires_grad_(g) for t, g in zip(leaves, needs, strict=True)]
    wanted = [t for t in leaves if t is not None and t.requires_grad]
    n_args = _TENSORS + len(ctx.params)
    if not wanted:
        return (None,) * n_args
    with torch.enable_grad():
        out, var = _core(*leaves, *ctx.params)
        outputs, grads_in = [out], [grad_out]
        if var is not None and grad_var is not None and grad_var.numel():
            outputs.append(var)
            grads_in.append(grad_var)
        grads = iter(torch.autograd.grad(outputs, wanted, grads_in, allow_unused=True))
    leaf_grads = (next(grads) if t is not None and t.requires_grad else None for t in leaves)
    return (*leaf_grads, *(None,) * len(ctx.params))


atrous_native.register_autograd(_backward, setup_context=_setup_context)
