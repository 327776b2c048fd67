"""The per-pixel finiteness test every pass uses for its hard-case policy.

On this CPU build ``torch.where`` and bool outputs cost 4-50x a float multiply of the same size (no
vectorised kernel: 0.8 ms for a 3-channel 130k-pixel select at 2 threads, against 0.03 ms for a
multiply), so hot paths take the mask as 0/1 floats (:func:`finite_weight`) and sanitise with
``nan_to_num`` instead of selecting.
"""

from __future__ import annotations

import torch
from torch import Tensor


def finite_pixels(t: Tensor) -> Tensor:
    """``(B, 1, H, W)`` bool: every channel of ``t`` ``(B, C, H, W)`` is finite.

    ``v * 0`` is 0 for finite ``v`` and NaN for NaN or +-inf, so one channel sum and one comparison replace
    ``isfinite(t).all(1)``, which costs two comparisons and an abs per channel (a third of the eager blur).
    The sum is accumulated channel by channel (``acc + 0 * v``) into one channel-sized temporary: no
    frame-sized product.
    """
    acc = t[:, 0:1] * 0.0
    for c in range(1, t.shape[1]):
        acc.add_(t[:, c : c + 1], alpha=0.0)  # 0 * v: NaN for a non-finite v, as the product above
    return acc == 0


def finite_weight(t: Tensor) -> Tensor:
    """:func:`finite_pixels` as 0/1 floats in ``t``'s dtype, without a bool intermediate.

    ``sum(t * 0)`` is 0 or NaN, ``nan_to_num(nan=1)`` makes it 0 or 1, and ``1 - that`` is the mask; every
    step is a float kernel, and the in-place ones act on fresh temporaries (safe under ``torch.compile``).
    A mask carries no gradient: ``t`` is detached (``nan_to_num``'s backward multiplies by the finite
    mask, which would turn the NaN ``grad * t`` of a NaN pixel into a NaN gradient).
    """
    return torch.nan_to_num((t.detach() * 0.0).sum(dim=1, keepdim=True), nan=1.0).neg_().add_(1.0)


def known_finite(t: Tensor) -> bool:
    """True where ``t`` is known to be finite everywhere at the cost of one sum: a CPU tensor with data
    (not under ``torch.compile``, not a fake or functional tensor of a traced graph) and no graph
    recorded through it, whose sum is finite (a NaN or infinity anywhere makes it non-finite; a sum that
    overflows only answers False). False means unknown: the caller sanitises, with the same values."""
    if t.device.type != "cpu" or type(t) is not torch.Tensor or torch.compiler.is_compiling():
        return False
    if torch.is_grad_enabled() and t.requires_grad:
        return False
    # float16/bfloat16 sum in float32: a large finite frame then does not overflow to "unknown"
    return bool(torch.isfinite(t.sum(dtype=torch.float64 if t.dtype == torch.float64 else torch.float32)))
