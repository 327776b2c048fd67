"""The C++ temporal kernels as ``torch.library`` custom ops: the seed blend and the moving mode.

Each comes twice: ``torch_ssgi::temporal_*_native_`` writes the new history into a buffer the caller passes
(the module's ping-pong write buffer: no fresh full-frame slot per frame) and has no autograd (torch
registers none for mutating ops); ``torch_ssgi::temporal_*_native`` returns ``(output, new_history)`` in
fresh tensors, with autograd. Both run ``temporal.cpp`` on CPU tensors (float16/bfloat16 input is carried
in float32, as the torch paths keep their history) with ``torch.get_num_threads()`` threads over the
batch's rows. Backward recomputes the frame through the torch paths (:mod:`torch_ssgi.temporal_seed`,
:mod:`torch_ssgi.temporal_moving`) and differentiates that with respect to ``current`` (the history
carries no gradient). Being custom operators with fake implementations, they run inside ``torch.compile``
graphs as opaque calls.
"""

from __future__ import annotations

import ctypes
import functools

import torch
from torch import Tensor

from ..temporal_slots import history_dtype as _history_dtype
from .build import load_kernel

__all__ = [
    "temporal_seed_native",
    "temporal_seed_native_",
    "temporal_seed_into",
    "temporal_moving_native",
    "temporal_moving_native_",
    "temporal_moving_into",
]

_P, _I = ctypes.c_void_p, ctypes.c_int64
_NAMES = {torch.float32: ("f32", ctypes.c_float), torch.float64: ("f64", ctypes.c_double)}
_REALS = {torch.float32: ctypes.c_float, torch.float64: ctypes.c_double}


@functools.cache
def _entry(kind: str, dtype: torch.dtype):
    lib = load_kernel("temporal.cpp")
    name, real = _NAMES[dtype]
    fn = getattr(lib, f"ssgi_temporal_{kind}_{name}")
    if kind == "seed":
        fn.argtypes = [_P, _P, _P, _P, _I, _I, _I, _I, real, ctypes.c_int]
    else:
        fn.argtypes = [_P, _P, _P, _P, _P, _P, _P, _I, _I, _I, _I, _P, ctypes.c_int, ctypes.c_int]
    fn.restype = ctypes.c_int
    return fn


def _run(kind: str, dtype: torch.dtype, shape, *args) -> None:
    """Calls kernel ``kind`` with ``args`` (tensors as their data pointers, None as a null pointer) and
    ``torch.get_num_threads()`` threads; raises on its error codes."""
    ptrs = [a.data_ptr() if isinstance(a, Tensor) else a for a in args]
    rc = _entry(kind, dtype)(*ptrs, torch.get_num_threads())
    if rc != 0:
        reason = "invalid sizes" if rc == 1 else "out of memory or threads"
        raise RuntimeError(
            f"native temporal {kind} kernel failed (code {rc}: {reason}) on current {tuple(shape)}"
        )


def _check_buffer(name: str, t: Tensor, shape, dtype, channels_last: bool) -> None:
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    if tuple(t.shape) != tuple(shape) or t.dtype != dtype or not t.is_contiguous(memory_format=fmt):
        raise ValueError(
            f"{name}: expected a {'channels_last' if channels_last else 'contiguous'} {dtype} buffer of "
            "shape "
            f"{tuple(shape)}, got {t.dtype} {tuple(t.shape)} with strides {t.stride()}"
        )


# ---- the seed blend -------------------------------------------------------------------------------------


def _seed_kernel(
    history: Tensor | None, current: Tensor, next_history: Tensor, blend_factor: float
) -> Tensor:
    acc = _history_dtype(current.dtype)
    cur = current.to(acc).contiguous()
    hist = None if history is None else history.to(acc).contiguous()
    _check_buffer("next_history", next_history, cur.shape, acc, False)
    out = torch.empty_like(cur)
    B, C, H, W = cur.shape
    _run("seed", acc, cur.shape, hist, cur, out, next_history, B, C, H, W, blend_factor)
    return out


@torch.library.custom_op(
    "torch_ssgi::temporal_seed_native_", mutates_args=("next_history",), device_types="cpu"
)
def temporal_seed_native_(
    history: Tensor | None, current: Tensor, next_history: Tensor, blend_factor: float
) -> Tensor:
    """One frame of the seed blend (policy of :mod:`torch_ssgi.temporal`), inputs already checked; no
    autograd (see :func:`temporal_seed_native`).

    Shapes: ``history`` ``(B, C, H, W)`` in the history dtype (NaN = empty) or None on the first frame;
    ``current`` ``(B, C, H, W)``; ``next_history`` a contiguous ``(B, C, H, W)`` buffer of the history
    dtype (not ``history`` itself), overwritten with the new history. Returns the output ``(B, C, H, W)``
    in the history dtype.
    """
    return _seed_kernel(history, current, next_history, blend_factor)


@temporal_seed_native_.register_fake
def _(history, current, next_history, blend_factor):
    return current.new_empty(current.shape, dtype=_history_dtype(current.dtype))


def temporal_seed_into(
    history: Tensor | None, current: Tensor, next_history: Tensor, blend_factor: float
) -> Tensor:
    """:func:`temporal_seed_native_` as a plain call, without the operator's dispatch (tens of microseconds
    per frame), for eager callers (``TemporalAccumulation.forward``, which ``torch.compile`` never traces):
    the same kernel, the same checks; ``next_history``'s version counter is bumped as the operator does."""
    out = _seed_kernel(history, current, next_history, blend_factor)
    torch.autograd.graph.increment_version(next_history)
    return out


@torch.library.custom_op("torch_ssgi::temporal_seed_native", mutates_args=(), device_types="cpu")
def temporal_seed_native(
    history: Tensor | None, current: Tensor, blend_factor: float
) -> tuple[Tensor, Tensor]:
    """:func:`temporal_seed_native_` into a fresh history buffer, with autograd: ``(output, new_history)``."""
    acc = _history_dtype(current.dtype)
    next_history = torch.empty(current.shape, dtype=acc)
    return _seed_kernel(history, current, next_history, blend_factor), next_history


@temporal_seed_native.register_fake
def _(history, current, blend_factor):
    acc = _history_dtype(current.dtype)
    return current.new_empty(current.shape, dtype=acc), current.new_empty(current.shape, dtype=acc)


def _seed_setup(ctx, inputs, output):
    history, current, blend = inputs
    ctx.save_for_backward(history, current)
    ctx.blend = blend


def _seed_backward(ctx, grad, _grad_history):
    from ..temporal_seed import _accumulate

    history, current = ctx.saved_tensors
    leaf = current.detach().requires_grad_()
    with torch.enable_grad():
        out, _ = _accumulate(history, leaf, ctx.blend)
        (g,) = torch.autograd.grad(out, leaf, grad.to(out.dtype))
    return None, g, None


temporal_seed_native.register_autograd(_seed_backward, setup_context=_seed_setup)


# ---- the moving mode ------------------------------------------------------------------------------------


_MOVING_PARAMS = (
    "float blend_factor, bool history_length, int max_history, bool clamp, float clamp_gamma, "
    "str clamp_space, float depth_threshold, float normal_threshold, bool moments"
)


def slot_channels(channels: int, moments: bool) -> int:
    """Channels of a moving-mode slot: the radiance, the luminance moments (2, with ``moments``), the
    history length, the depth and the unit normal."""
    return channels + (2 if moments else 0) + 5


def _moving_kernel(prev_slot, current, motion, depth, normal, next_slot, *params) -> Tensor:
    blend, history_length, max_history, clamp, gamma, space, depth_thr, normal_thr, moments = params
    acc = _history_dtype(current.dtype)
    cur, mot, dep, nor = (t.to(acc).contiguous() for t in (current, motion, depth, normal))
    B, C, H, W = cur.shape
    prev = None if prev_slot is None else prev_slot.to(acc).contiguous()
    _check_buffer("next_slot", next_slot, (B, slot_channels(C, moments), H, W), acc, False)
    out = torch.empty_like(cur)
    values = (_REALS[acc] * 5)(blend, depth_thr, normal_thr, gamma, float(max_history))
    flags = int(history_length) | 2 * int(clamp) | 4 * int(space == "ycocg") | 8 * int(moments)
    args = (prev, cur, mot, dep, nor, out, next_slot, B, C, H, W, ctypes.addressof(values), flags)
    _run("moving", acc, cur.shape, *args)
    return out


def _new_slot(current: Tensor, moments: bool = False) -> Tensor:
    B, C, H, W = current.shape
    acc = _history_dtype(current.dtype)
    return current.new_empty((B, slot_channels(C, moments), H, W), dtype=acc)


@torch.library.custom_op(
    "torch_ssgi::temporal_moving_native_",
    mutates_args=("next_slot",),
    device_types="cpu",
    schema="(Tensor? prev_slot, Tensor current, Tensor motion, Tensor depth, Tensor normal, "
    f"Tensor(a!) next_slot, {_MOVING_PARAMS}) -> Tensor",
)
def temporal_moving_native_(prev_slot, current, motion, depth, normal, next_slot, *params):
    """One frame of the moving mode (policy of :mod:`torch_ssgi.reprojection` and
    :class:`torch_ssgi.TemporalAccumulation`), inputs already checked; no autograd (see
    :func:`temporal_moving_native`).

    Shapes: ``prev_slot`` the previous slot ``(B, K, H, W)`` (history dtype; ``K`` =
    :func:`slot_channels`) or None on the first frame; ``current`` ``(B, C, H, W)``; ``motion``
    ``(B, 2, H, W)``; ``depth`` ``(B, 1, H, W)``; ``normal`` ``(B, 3, H, W)``; ``next_slot`` a contiguous
    ``(B, K, H, W)`` buffer of the history dtype (not ``prev_slot``), overwritten with the new slot.
    ``params``: blend factor, history length (bool), max history, clamp (bool), clamp gamma, clamp space,
    depth and normal thresholds, moments (bool: the slot carries the luminance moments of ``current``
    too). Returns the output ``(B, C, H, W)`` in the history dtype.
    """
    return _moving_kernel(prev_slot, current, motion, depth, normal, next_slot, *params)


@temporal_moving_native_.register_fake
def _(prev_slot, current, motion, depth, normal, next_slot, *params):
    return current.new_empty(current.shape, dtype=_history_dtype(current.dtype))


def temporal_moving_into(prev_slot, current, motion, depth, normal, next_slot, *params) -> Tensor:
    """:func:`temporal_moving_native_` as a plain call, without the operator's dispatch (see
    :func:`temporal_seed_into`)."""
    out = _moving_kernel(prev_slot, current, motion, depth, normal, next_slot, *params)
    torch.autograd.graph.increment_version(next_slot)
    return out


@torch.library.custom_op(
    "torch_ssgi::temporal_moving_native",
    mutates_args=(),
    device_types="cpu",
    schema="(Tensor? prev_slot, Tensor current, Tensor motion, Tensor depth, Tensor normal, "
    f"{_MOVING_PARAMS}) -> (Tensor, Tensor)",
)
def temporal_moving_native(prev_slot, current, motion, depth, normal, *params):
    """:func:`temporal_moving_native_` into a fresh slot, with autograd: ``(output, new_slot)``."""
    slot = _new_slot(current, params[-1])
    return _moving_kernel(prev_slot, current, motion, depth, normal, slot, *params), slot


@temporal_moving_native.register_fake
def _(prev_slot, current, motion, depth, normal, *params):
    out = current.new_empty(current.shape, dtype=_history_dtype(current.dtype))
    return out, _new_slot(current, params[-1])


def _moving_setup(ctx, inputs, output):
    prev_slot, current, motion, depth, normal, *params = inputs
    ctx.save_for_backward(prev_slot, current, motion, depth, normal)
    ctx.params = params


def _moving_backward(ctx, grad, _grad_slot):
    from ..temporal_moving import _accumulate_moving

    prev_slot, current, motion, depth, normal = ctx.saved_tensors
    blend, history_length, max_history, clamp, gamma, space, depth_thr, normal_thr, moments = ctx.params
    cfg = {
        "moments": moments,
        "history_length": history_length,
        "max_history": max_history,
        "clamp": clamp,
        "clamp_gamma": gamma,
        "clamp_space": space,
        "depth_threshold": depth_thr,
        "normal_threshold": normal_thr,
        "compiled": False,
    }
    leaf = current.detach().requires_grad_()
    with torch.enable_grad():
        out, _ = _accumulate_moving(prev_slot, leaf, motion, depth, normal, blend, cfg)
        (g,) = torch.autograd.grad(out, leaf, grad.to(out.dtype))
    return (None, g, *([None] * 12))


temporal_moving_native.register_autograd(_moving_backward, setup_context=_moving_setup)
