"""The native dispatch of :class:`torch_ssgi.TemporalAccumulation`: which path a call runs, and the calls
into the C++ kernels (``torch_ssgi/native/temporal.cpp``, through :mod:`torch_ssgi.strategy`)."""

from __future__ import annotations

import torch
from torch import Tensor

from .strategy import native_op, resolve
from .temporal_slots import history_dtype, slot_channels, write_buffer

#: The C++ source behind ``strategy="native"``.
NATIVE_KERNEL = "temporal.cpp"


def temporal_path(strategy: str, *tensors: Tensor | None) -> str:
    """The strategy one temporal call runs: ``strategy``, ``"auto"`` resolved (:mod:`torch_ssgi.strategy`)."""
    return resolve(strategy, "eager", NATIVE_KERNEL, *tensors)


#: The moving mode's settings, in the order of the native kernel's parameters (after the blend factor).
MOVING_PARAMS = (
    "history_length",
    "max_history",
    "clamp",
    "clamp_gamma",
    "clamp_space",
    "depth_threshold",
    "normal_threshold",
    "moments",
)


def _check_native_device(current: Tensor) -> None:
    if current.device.type != "cpu":
        raise ValueError(
            f"current: strategy='native' runs on CPU tensors, got device {current.device}; "
            "use strategy='eager' or 'compiled' there"
        )


def _accumulate_native(history, current, blend_factor, write) -> tuple[Tensor, Tensor]:
    """The seed blend through the C++ kernel: ``(output, new_history)``, the new history in ``write`` when
    it fits (a fresh buffer, through the differentiable op, where a gradient is needed). The caller runs
    eagerly (``TemporalAccumulation.forward`` is excluded from ``torch.compile``), so the no-gradient call
    skips the custom operator's dispatch."""
    _check_native_device(current)
    acc = history_dtype(current.dtype)
    if torch.is_grad_enabled() and current.requires_grad:
        out, buf = native_op("temporal_seed_native")(history, current, blend_factor)
        return out.to(current.dtype), buf.detach()
    buf = write_buffer(write, history, current.shape, acc, current.device, torch.contiguous_format)
    out = native_op("temporal_seed_into")(history, current, buf, blend_factor)
    return out.to(current.dtype), buf  # the module's buffer or a fresh one: never part of a graph


def _accumulate_moving_native(slot, current, motion, depth, normal, blend_factor, cfg, write):
    """The moving mode through the C++ kernel: ``(output, new slot)``, as :func:`_accumulate_moving`."""
    _check_native_device(current)
    acc = history_dtype(current.dtype)
    B, C, H, W = current.shape
    params = (blend_factor, *(cfg[k] for k in MOVING_PARAMS))
    if torch.is_grad_enabled() and current.requires_grad:
        out, buf = native_op("temporal_moving_native")(slot, current, motion, depth, normal, *params)
        return out.to(current.dtype), buf.detach()
    shape = (B, slot_channels(C, "moving", cfg["moments"]), H, W)
    buf = write_buffer(write, slot, shape, acc, current.device, torch.contiguous_format)
    out = native_op("temporal_moving_into")(slot, current, motion, depth, normal, buf, *params)
    return out.to(current.dtype), buf
