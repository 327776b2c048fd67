"""Albedo demodulation for the quality pipeline: the radiance divided by the surface albedo before filtering
and the filtered signal multiplied back after, so the filters smooth the lighting, not the texture.

The factor is ``albedo`` where it is above :data:`ALBEDO_EPS`, 1 elsewhere (emitters, sky, black surfaces,
NaN), so ``x / 1`` and ``out * 1`` are ``x`` and ``out`` exactly (:func:`albedo_factor`). Two paths give the
same bits: the torch ops, and on the CPU the C++ kernels of :mod:`torch_ssgi.native.albedo_op` (float32,
no gradient needed: the factor computed on the fly, no factor frame), chosen as :mod:`torch_ssgi.strategy`
resolves ``"auto"``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from .strategy import AUTO, NATIVE, native_op, resolve

__all__ = [
    "ALBEDO_EPS",
    "albedo_factor",
    "demodulate",
    "demodulate_torch",
    "demodulate_with_factor",
    "remodulate",
]

#: Albedo at or below this is not divided out (emitters, sky, black surfaces).
ALBEDO_EPS = 1e-3
#: The C++ source of the native path.
KERNEL = "albedo.cpp"


def albedo_factor(albedo: Tensor, eps: float = ALBEDO_EPS) -> Tensor:
    """What the quality pipeline divides the radiance by: ``albedo`` where it is above ``eps``, 1
    elsewhere (NaN included), so ``x / 1`` and ``out * 1`` are ``x`` and ``out`` exactly.

    Args:
        albedo: ``(B, C, H, W)``.
        eps: the threshold (:data:`ALBEDO_EPS`).

    Returns:
        ``(B, C, H, W)``, a new tensor, dtype of ``albedo``.

    Example:
        >>> albedo_factor(torch.tensor([0.5, 0.0, float("nan"), 2.0])).tolist()
        [0.5, 1.0, 1.0, 2.0]
    """
    # The reduced float types round the threshold unlike the comparison does: the select for them.
    reduced = albedo.dtype not in (torch.float32, torch.float64)
    if reduced or (torch.is_grad_enabled() and albedo.requires_grad):
        return torch.where(albedo > eps, albedo, 1.0)
    # The same values in one vectorised pass and an in-place fix of NaN (threshold keeps it), where the
    # comparison and the select took 8x longer (17 ms at 1920x1080 on one core).
    return F.threshold(albedo, eps, 1.0).nan_to_num_(nan=1.0, posinf=math.inf, neginf=-math.inf)


def demodulate_torch(x: Tensor, albedo: Tensor, eps: float = ALBEDO_EPS) -> Tensor:
    """``x / f`` through the torch ops (differentiable in both), ``f`` the factor of threshold ``eps``."""
    return x / albedo_factor(albedo, eps)


def _native(strategy: str, x: Tensor, albedo: Tensor) -> bool:
    """Whether the C++ path runs: ``"auto"`` or ``"native"`` resolved to native for these inputs (CPU, no
    gradient needed, the kernel loads), both float32 of one shape, and not inside a compiled graph."""
    if strategy not in (AUTO, NATIVE) or torch.compiler.is_compiling():
        return False
    if x.dtype != torch.float32 or albedo.dtype != torch.float32 or x.shape != albedo.shape:
        return False
    return resolve(AUTO, "torch", KERNEL, x, albedo) == NATIVE


def demodulate(x: Tensor, albedo: Tensor, strategy: str = AUTO) -> Tensor:
    """The radiance divided by the albedo factor.

    Args:
        x: radiance ``(B, C, H, W)``.
        albedo: ``(B, C, H, W)``, same device.
        strategy: ``"auto"`` (the C++ kernel where :mod:`torch_ssgi.strategy` picks native and both are
            float32), ``"native"`` (the same), or any other name: the torch ops.

    Returns:
        ``x / albedo_factor(albedo)`` ``(B, C, H, W)``, a new tensor (the same bits on either path).

    Example:
        >>> x, a = torch.full((1, 3, 2, 2), 0.5), torch.full((1, 3, 2, 2), 0.25)
        >>> demodulate(x, a)[0, 0, 0, 0].item()
        2.0
    """
    return demodulate_with_factor(x, albedo, strategy)[0]


def demodulate_with_factor(x: Tensor, albedo: Tensor, strategy: str = AUTO) -> tuple[Tensor, Tensor | None]:
    """:func:`demodulate`, and the factor the torch path made (None on the C++ path, which makes none), for
    :func:`remodulate` to multiply by again instead of recomputing it."""
    if _native(strategy, x, albedo):
        return native_op("albedo_divide_native")(x, albedo, ALBEDO_EPS), None
    factor = albedo_factor(albedo)
    return x / factor, factor


def remodulate(
    out: Tensor, albedo: Tensor, strategy: str = AUTO, inplace: bool = False, factor: Tensor | None = None
) -> Tensor:
    """A filtered signal multiplied back by the albedo factor.

    Args:
        out: the filtered signal ``(B, C, H, W)``.
        albedo: ``(B, C, H, W)``, same device.
        strategy: as :func:`demodulate`.
        inplace: write into ``out`` (a fresh filter output of the caller's; never when a graph records it).
        factor: ``albedo_factor(albedo)`` where the caller has it (:func:`demodulate_with_factor`): the
            torch ops multiply by it.

    Returns:
        ``out * albedo_factor(albedo)`` ``(B, C, H, W)``: ``out`` itself when written in place.

    Example:
        >>> out, a = torch.full((1, 3, 2, 2), 2.0), torch.full((1, 3, 2, 2), 0.25)
        >>> remodulate(out, a)[0, 0, 0, 0].item()
        0.5
    """
    inplace = inplace and not (torch.is_grad_enabled() and out.requires_grad)
    if factor is None and inplace and out.is_contiguous() and _native(strategy, out, albedo):
        native_op("albedo_restore_native_")(out, albedo, ALBEDO_EPS)
        return out
    if factor is None:
        factor = albedo_factor(albedo)
    return out.mul_(factor) if inplace else out * factor
