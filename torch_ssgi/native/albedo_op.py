"""``torch_ssgi::albedo_divide_native`` and ``torch_ssgi::albedo_restore_native_``: the C++ albedo
demodulation (``albedo.cpp``) as ``torch.library`` ops.

The divide op returns ``x / f`` in a fresh tensor, ``f`` the albedo factor of
:func:`torch_ssgi.albedo.albedo_factor` computed on the fly (no factor tensor); the restore op multiplies a
filtered signal by ``f`` in place. Both run on contiguous float32 CPU tensors of one shape with
``torch.get_num_threads()`` threads and give the torch path's bits (one IEEE division or product per value).
The divide op differentiates through the torch path (:func:`torch_ssgi.albedo.demodulate_torch`); the
in-place op has no autograd (torch registers none for mutating ops). Custom operators with fake
implementations, so they run inside ``torch.compile`` graphs as opaque calls.
"""

from __future__ import annotations

import ctypes
import functools

import torch
from torch import Tensor

from .build import load_kernel

__all__ = ["albedo_divide_native", "albedo_restore_native_"]

#: The C++ source behind the ops (the name :mod:`torch_ssgi.albedo` resolves "auto" with).
KERNEL = "albedo.cpp"

_P, _I, _F, _C = ctypes.c_void_p, ctypes.c_int64, ctypes.c_float, ctypes.c_int


@functools.cache
def _entries():
    lib = load_kernel(KERNEL)
    divide, restore = lib.ssgi_albedo_divide_f32, lib.ssgi_albedo_restore_f32
    divide.argtypes = [_P, _P, _P, _I, _F, _C]
    restore.argtypes = [_P, _P, _I, _F, _C]
    divide.restype = restore.restype = ctypes.c_int
    return divide, restore


def _check(rc: int, what: str, shape) -> None:
    if rc != 0:
        reason = "invalid sizes" if rc == 1 else "out of threads"
        raise RuntimeError(f"native albedo {what} kernel failed (code {rc}: {reason}) on {tuple(shape)}")


def _divide(x: Tensor, albedo: Tensor, eps: float) -> Tensor:
    out = torch.empty_like(x)
    threads = torch.get_num_threads()
    rc = _entries()[0](x.data_ptr(), albedo.data_ptr(), out.data_ptr(), x.numel(), eps, threads)
    _check(rc, "divide", x.shape)
    return out


def _restore_(out: Tensor, albedo: Tensor, eps: float) -> Tensor:
    rc = _entries()[1](out.data_ptr(), albedo.data_ptr(), out.numel(), eps, torch.get_num_threads())
    _check(rc, "restore", out.shape)
    return out


@torch.library.custom_op("torch_ssgi::albedo_divide_native", mutates_args=(), device_types="cpu")
def albedo_divide_native(x: Tensor, albedo: Tensor, eps: float) -> Tensor:
    """``x / f(albedo)`` (:func:`torch_ssgi.albedo.albedo_factor` with threshold ``eps``) in C++.

    Shapes: ``x`` and ``albedo`` ``(B, C, H, W)``, float32, on the CPU (made contiguous here). Returns a
    fresh ``(B, C, H, W)`` float32 tensor.
    """
    return _divide(x.contiguous(), albedo.contiguous(), eps)


@albedo_divide_native.register_fake
def _(x, albedo, eps):
    return torch.empty_like(x, memory_format=torch.contiguous_format)


def _setup(ctx, inputs, output):
    x, albedo, eps = inputs
    ctx.save_for_backward(x, albedo)
    ctx.eps = eps


def _backward(ctx, grad):
    from ..albedo import demodulate_torch

    x, albedo = ctx.saved_tensors
    with torch.enable_grad():
        need = ctx.needs_input_grad
        leaves = [x.detach().requires_grad_(need[0]), albedo.detach().requires_grad_(need[1])]
        out = demodulate_torch(leaves[0], leaves[1], ctx.eps)
        wanted = [t for t in leaves if t.requires_grad]
        grads = iter(torch.autograd.grad(out, wanted, grad) if wanted else ())
    return tuple(next(grads) if t.requires_grad else None for t in leaves) + (None,)


albedo_divide_native.register_autograd(_backward, setup_context=_setup)


@torch.library.custom_op("torch_ssgi::albedo_restore_native_", mutates_args=("out",), device_types="cpu")
def albedo_restore_native_(out: Tensor, albedo: Tensor, eps: float) -> None:
    """``out *= f(albedo)`` in place in C++. Shapes: ``out`` and ``albedo`` ``(B, C, H, W)``, float32,
    contiguous, on the CPU."""
    if not out.is_contiguous():
        raise ValueError(f"out: expected a contiguous tensor (written in place), got strides {out.stride()}")
    _restore_(out, albedo.contiguous(), eps)


@albedo_restore_native_.register_fake
def _(out, albedo, eps):
    return None
