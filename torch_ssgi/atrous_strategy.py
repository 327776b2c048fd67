"""Which path an :func:`torch_ssgi.atrous_filter` call runs: its ``strategy=`` choices, what the native
kernel supports, and the native call (the torch path is :mod:`torch_ssgi.atrous` itself).

``"auto"`` is resolved by :mod:`torch_ssgi.strategy` (native for CPU calls that need no gradient, when the
kernel builds), after :func:`native_unsupported` has sent the calls the kernel does not take to the torch
path; an explicit ``"native"`` raises for those instead.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ._checks import check_choice
from .strategy import AUTO, NATIVE, native_op, resolve

__all__ = ["ATROUS_STRATEGIES", "NATIVE_KERNEL", "atrous_path", "core_native", "native_unsupported"]

#: ``strategy=`` choices: ``"auto"`` (default: :mod:`torch_ssgi.strategy` decides per call), ``"fused"``
#: (the torch path of :mod:`torch_ssgi.atrous`), ``"native"`` (the C++ kernel ``native/atrous.cpp``, CPU).
ATROUS_STRATEGIES: tuple[str, ...] = (AUTO, "fused", NATIVE)
#: The C++ source behind ``strategy="native"``; what ``"auto"`` runs where native does not.
NATIVE_KERNEL, AUTO_TORCH_PATH = "atrous.cpp", "fused"
#: The kernel's limits (its registers hold every channel's sums; a pass's rings grow with its step).
NATIVE_MAX_CHANNELS, NATIVE_MAX_PASSES = 4, 12


def native_unsupported(radiance: Tensor, passes: int, sigma_normal: float) -> str | None:
    """Why the C++ kernel cannot run this call (a sentence naming the argument), or None when it can. It
    runs every ``depth_step_power`` and ``prefilter_luminance``."""
    if radiance.device.type != "cpu":
        return f"radiance: strategy='native' runs on CPU tensors, got device {radiance.device}"
    if radiance.dtype == torch.float64:
        return "radiance: strategy='native' computes in float32, got float64 (the torch path keeps float64)"
    if radiance.shape[1] > NATIVE_MAX_CHANNELS:
        return (
            f"radiance: strategy='native' filters up to {NATIVE_MAX_CHANNELS} channels, "
            f"got {radiance.shape[1]}"
        )
    if passes > NATIVE_MAX_PASSES:
        return f"passes: strategy='native' runs up to {NATIVE_MAX_PASSES} passes, got {passes}"
    powers = {0.0, *(float(2**i) for i in range(11))}
    if sigma_normal not in powers:
        return f"sigma_normal: strategy='native' needs 0 or a power of two up to 1024, got {sigma_normal}"
    return None


def core_native(radiance, depth, normal, variance, *params):
    """``torch_ssgi.atrous._core`` through the C++ kernel (one custom op: one opaque call when compiled),
    with ``_core``'s arguments (``depth_step_power`` and ``prefilter_luminance`` last)."""
    out, var = native_op("atrous_native")(radiance, depth, normal, variance, *params)
    return out, (var if var.numel() else None)


def atrous_path(strategy, radiance, depth, normal, variance, passes, sigma_normal) -> str:
    """The path one call runs: ``strategy``, with ``"auto"`` resolved (:mod:`torch_ssgi.strategy`; the
    torch path where the kernel does not support the call). ``variance``: the call's variance inputs, a
    tensor, None or a tuple of them (``(variance, moments, history_length)``). Raises ``ValueError`` for
    ``"native"`` with what the kernel does not support (``depth_step_power`` and ``prefilter_luminance``
    never change the path: the kernel runs every value of both)."""
    check_choice("strategy", strategy, ATROUS_STRATEGIES)
    if strategy == AUTO or strategy == NATIVE:
        why = native_unsupported(radiance, passes, float(sigma_normal))
        if why is not None:
            if strategy == NATIVE:
                raise ValueError(f"{why}; use strategy='fused' or 'auto'")
            return AUTO_TORCH_PATH
    others = variance if isinstance(variance, tuple) else (variance,)
    return resolve(strategy, AUTO_TORCH_PATH, NATIVE_KERNEL, radiance, depth, normal, *others)
