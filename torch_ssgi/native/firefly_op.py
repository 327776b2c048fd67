"""``torch_ssgi::firefly_native``: the C++ firefly clamp (``firefly.cpp``) as a ``torch.library`` op.

One call runs :func:`torch_ssgi.firefly.firefly_clamp`'s rule on CPU tensors (float16 and bfloat16 are
computed in float32 and returned in their dtype, as the torch path does) with ``torch.get_num_threads()``
threads over the batch's rows: the torch path's bits (the same operations in the same order; the luminance
rounds as this torch build's ``add(alpha=)`` does, :func:`torch_ssgi.native.emitters_op.torch_add_fuses`).
Window sizes 3 to :data:`MAX_KERNEL_SIZE`. Backward recomputes the clamp through the torch path and
differentiates that; a custom operator with a fake implementation, so it runs inside ``torch.compile``
graphs as an opaque call.
"""

from __future__ import annotations

import ctypes
import functools

import torch
from torch import Tensor

from .build import load_kernel
from .emitters_op import torch_add_fuses

__all__ = ["MAX_KERNEL_SIZE", "firefly_native"]

#: The C++ source behind the op (the name :mod:`torch_ssgi.firefly` resolves "auto" with).
KERNEL = "firefly.cpp"
#: The largest window the kernel takes (larger ones run the torch path).
MAX_KERNEL_SIZE = 15

_P, _I, _F, _C = ctypes.c_void_p, ctypes.c_int64, ctypes.c_float, ctypes.c_int


@functools.cache
def _entry():
    fn = load_kernel(KERNEL).ssgi_firefly_f32
    fn.argtypes = [_P, _P, _P, _P, _I, _I, _I, _I, _C, _F, _P, _C, _C]
    fn.restype = ctypes.c_int
    return fn


def _run(radiance: Tensor, depth: Tensor, normal: Tensor, k_sigma: float, kernel_size: int) -> Tensor:
    from ..variance import LUMA_WEIGHTS

    f32 = torch.float32
    x, d, n = (t.detach().to(f32).contiguous() for t in (radiance, depth, normal))
    B, C, H, W = x.shape
    out = torch.empty_like(x)
    luma = torch.tensor(LUMA_WEIGHTS, dtype=f32)
    rc = _entry()(
        x.data_ptr(), d.data_ptr(), n.data_ptr(), out.data_ptr(), B, C, H, W, kernel_size, k_sigma,
        luma.data_ptr(), int(torch_add_fuses()), torch.get_num_threads(),
    )  # fmt: skip
    if rc != 0:
        raise RuntimeError(
            f"native firefly kernel failed (code {rc}: "
            f"{'invalid sizes or options' if rc == 1 else 'out of memory or threads'}) "
            f"on radiance {tuple(x.shape)} with kernel_size {kernel_size}"
        )
    return out.to(radiance.dtype)


@torch.library.custom_op("torch_ssgi::firefly_native", mutates_args=(), device_types="cpu")
def firefly_native(
    radiance: Tensor, depth: Tensor, normal: Tensor, k_sigma: float, kernel_size: int
) -> Tensor:
    """:func:`torch_ssgi.firefly.firefly_clamp` (inputs checked, ``kernel_size`` <= 15) in C++.

    Shapes: radiance ``(B, C, H, W)``, depth ``(B, 1, H, W)``, normal ``(B, 3, H, W)`` on the CPU. Returns
    ``(B, C, H, W)`` in the dtype of radiance.
    """
    return _run(radiance, depth, normal, k_sigma, kernel_size)


@firefly_native.register_fake
def _(radiance, depth, normal, k_sigma, kernel_size):
    return torch.empty_like(radiance, memory_format=torch.contiguous_format)


def _setup(ctx, inputs, output):
    radiance, depth, normal, k_sigma, kernel_size = inputs
    ctx.save_for_backward(radiance, depth, normal)
    ctx.params = (k_sigma, kernel_size)


def _backward(ctx, grad):
    from ..firefly import firefly_torch

    radiance, depth, normal = ctx.saved_tensors
    with torch.enable_grad():
        leaf = radiance.detach().requires_grad_()
        (g,) = torch.autograd.grad(firefly_torch(leaf, depth, normal, *ctx.params), leaf, grad)
    return g, None, None, None, None


firefly_native.register_autograd(_backward, setup_context=_setup)
