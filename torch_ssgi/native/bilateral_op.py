"""``torch_ssgi::bilateral_blur_native``: the C++ bilateral blur kernel as a ``torch.library`` custom op.

Forward runs ``bilateral_blur.cpp`` on CPU tensors (float16/bfloat16 are accumulated in float32, as in every
strategy) with ``torch.get_num_threads()`` threads; the kernel releases the GIL. Backward recomputes the
blur through the eager ``"fused"`` strategy and differentiates that: the same function within float32
rounding, so gradients are those of the other strategies (one extra eager forward per backward). Being a
custom operator with a fake (meta) implementation, it works inside ``torch.compile`` graphs as one opaque
call. :func:`bilateral_blur_native`, what callers use, calls the kernel directly where the operator's
dispatch adds nothing (eager, plain CPU tensors, no gradient wanted: the dispatch cost about as much as the
kernel on a small image), else the operator.
"""

from __future__ import annotations

import ctypes
import functools

import torch
from torch import Tensor

from .build import load_kernel

__all__ = ["bilateral_blur_native", "bilateral_blur_op"]

_P, _I = ctypes.c_void_p, ctypes.c_int64


@functools.cache
def _entry(dtype: torch.dtype):
    lib = load_kernel("bilateral_blur.cpp")
    name, real = {torch.float32: ("f32", ctypes.c_float), torch.float64: ("f64", ctypes.c_double)}[dtype]
    fn = getattr(lib, f"ssgi_bilateral_blur_{name}")
    fn.argtypes = [_P, _P, _P, _P, _I, _I, _I, _I, ctypes.c_int, _P, real, real, ctypes.c_int]
    fn.restype = ctypes.c_int
    return fn


@functools.lru_cache(maxsize=32)
def _spatial_weights(kernel_size: int, sigma_spatial: float, dtype: torch.dtype) -> Tensor:
    """The window's spatial weights as the kernel reads them (cached: 11 us a call, a tenth of a small
    image's); the kernel only reads them."""
    from ..bilateral import gaussian_weights

    return torch.tensor(gaussian_weights(kernel_size, sigma_spatial), dtype=dtype)


def _blur_kernel_call(
    radiance, depth, normal, kernel_size, sigma_spatial, sigma_depth, sigma_normal
) -> Tensor:
    from ..bilateral import accumulation_dtype

    acc = accumulation_dtype(radiance.dtype)
    x, d, n = (t.to(acc).contiguous() for t in (radiance, depth, normal))
    out = torch.empty(x.shape, dtype=acc)
    spatial = _spatial_weights(kernel_size, sigma_spatial, acc)
    B, C, H, W = x.shape
    rc = _entry(acc)(
        x.data_ptr(),
        d.data_ptr(),
        n.data_ptr(),
        out.data_ptr(),
        B,
        C,
        H,
        W,
        kernel_size // 2,
        spatial.data_ptr(),
        1.0 / sigma_depth,
        sigma_normal,
        torch.get_num_threads(),
    )
    if rc != 0:
        raise RuntimeError(
            f"native bilateral blur kernel failed (code {rc}: "
            f"{'invalid sizes' if rc == 1 else 'out of memory or threads'}) on radiance {tuple(x.shape)}"
        )
    return out.to(radiance.dtype)


@torch.library.custom_op("torch_ssgi::bilateral_blur_native", mutates_args=(), device_types="cpu")
def bilateral_blur_op(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    kernel_size: int,
    sigma_spatial: float,
    sigma_depth: float,
    sigma_normal: float,
) -> Tensor:
    """The blur of :func:`torch_ssgi.bilateral_blur` (inputs already checked) through the C++ kernel.

    Shapes: radiance ``(B, C, H, W)``, depth ``(B, 1, H, W)``, normal ``(B, 3, H, W)``, all on the CPU;
    returns ``(B, C, H, W)`` contiguous, in radiance's dtype.
    """
    return _blur_kernel_call(radiance, depth, normal, kernel_size, sigma_spatial, sigma_depth, sigma_normal)


@bilateral_blur_op.register_fake
def _(radiance, depth, normal, kernel_size, sigma_spatial, sigma_depth, sigma_normal):
    return radiance.new_empty(radiance.shape)


def _setup_context(ctx, inputs, output):
    radiance, depth, normal, *params = inputs
    ctx.save_for_backward(radiance, depth, normal)
    ctx.params = params


def _backward(ctx, grad):
    from ..bilateral import _core_fused

    leaves = [
        t.detach().requires_grad_(need)
        for t, need in zip(ctx.saved_tensors, ctx.needs_input_grad[:3], strict=True)
    ]
    wanted = [t for t in leaves if t.requires_grad]
    with torch.enable_grad():
        out = _core_fused(*leaves, *ctx.params)
        grads = iter(torch.autograd.grad(out, wanted, grad, allow_unused=True))  # normals, sigma_normal = 0
    return (*(next(grads) if t.requires_grad else None for t in leaves), None, None, None, None)


bilateral_blur_op.register_autograd(_backward, setup_context=_setup_context)


def bilateral_blur_native(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    kernel_size: int,
    sigma_spatial: float,
    sigma_depth: float,
    sigma_normal: float,
) -> Tensor:
    """:func:`bilateral_blur_op`, the kernel called directly (the same bits, the operator's dispatch skipped)
    in eager mode on plain tensors when no gradient is wanted; else the operator.

    Shapes: radiance ``(B, C, H, W)``, depth ``(B, 1, H, W)``, normal ``(B, 3, H, W)``, all on the CPU;
    returns ``(B, C, H, W)`` contiguous, in radiance's dtype.

    Example:
        >>> x, d = torch.rand(1, 3, 8, 8), torch.ones(1, 1, 8, 8)
        >>> n = torch.zeros(1, 3, 8, 8)
        >>> n[:, 2] = 1
        >>> bilateral_blur_native(x, d, n, 5, 2.0, 0.1, 16.0).shape
        torch.Size([1, 3, 8, 8])
    """
    args = (radiance, depth, normal, kernel_size, sigma_spatial, sigma_depth, sigma_normal)
    tensors = (radiance, depth, normal)
    if (
        torch.compiler.is_compiling()
        or any(type(t) is not Tensor for t in tensors)
        or (torch.is_grad_enabled() and any(t.requires_grad for t in tensors))
    ):
        return bilateral_blur_op(*args)
    return _blur_kernel_call(*args)
