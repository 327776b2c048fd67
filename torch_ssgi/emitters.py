"""Directly visible emitters found in the noisy frame itself, to keep them out of the spatial filter.

A path tracer returns an emitter's radiance for every camera ray that hits it, so a light seen by the
camera is a connected region far brighter than the lit surfaces around it (in a Cornell box at 2 spp:
~300x the frame's median luminance, its edge pixels at ``L/2``). Filtered with the room, its light is
smeared onto the ceiling around it: the largest error left on real renders. With no emission buffer
(``SSGIDenoiser(..., emission=)``), :func:`find_emitters` marks those pixels, and
:func:`torch_ssgi.atrous.atrous_filter` ``(exclude=)`` keeps them out of the filter.

For every image of the batch, with luminance ``l`` (:func:`torch_ssgi.variance.luminance`) and the *valid*
pixels (finite radiance and geometry, as in :mod:`torch_ssgi.bilateral`):

    level      = median of l over the valid pixels (every ``s``-th row and column, ``s`` chosen so that at
                 most ``LEVEL_SAMPLES`` pixels are read; the median of the positive ones if it is 0)
    bright(p)  = valid(p) and l(p) > ratio * level
    like(p, q) = bright(q) and |l(q) - l(p)| <= tolerance * l(p)
    emitter(p) = bright(p) and like(p, q) for at least ``min_neighbours`` of its 8 neighbours q

The neighbours tell a light from a bright surface: a camera ray that hits a light returns its radiance
``L`` exactly, so a light's inside is flat (``L`` plus a little reflected light) and its edge pixels, hit
by ``k`` of ``n`` samples, hold ``k L / n`` like the edge pixels beside them, while a noisy lit surface
(the floor under a lamp, ``ratio`` times the median) has no two neighbours within 0.1% of each other,
and a firefly (a rare path that found a light) is an isolated bright pixel: both are left to the
filter. With ``ratio`` 64, the renders' lights (150-1500x the median) are found and nothing else is.
A frame with no valid pixel, or with no positive luminance, has no emitter. The mask is not differentiable
(a bool). The neighbour test runs only at the bright pixels (a light is ~1% of a frame): the frame-sized
work is the luminance, one comparison and one ``nonzero``. What the quality preset does with the mask:
:mod:`torch_ssgi.emitter_rim`.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from ._checks import check_choice, check_positive, check_tensor
from .bilateral import accumulation_dtype, check_blur_inputs
from .strategy import AUTO, NATIVE, native_op, resolve
from .variance import luminance

__all__ = [
    "bright_at",
    "EMITTER_RATIO",
    "EMITTER_STRATEGIES",
    "EMITTER_TOLERANCE",
    "FindEmitters",
    "LEVEL_SAMPLES",
    "MIN_EMITTER_NEIGHBOURS",
    "find_emitters",
]

#: Default ``ratio``: a pixel brighter than this many times the frame's median luminance may be a light.
EMITTER_RATIO = 64.0
#: Default ``tolerance``: relative luminance difference within which two bright neighbours are alike. A
#: light seen directly is flat to this (its emission, no reflection); surfaces lit by a small lamp through
#: next-event estimation are smooth to a few percent (5%: 5079 pixels of the hard-cases render taken; 0.1%:
#: its lamp's 94). A light whose surface also reflects needs more, or the ``emission`` input.
EMITTER_TOLERANCE = 1e-3
#: Default ``min_neighbours``: bright neighbours (of 8) that make a bright pixel part of a light.
MIN_EMITTER_NEIGHBOURS = 2
#: Most pixels the median of a frame reads (a strided subsample beyond it).
LEVEL_SAMPLES = 1 << 16
#: ``strategy=`` choices: ``"auto"`` (default, :mod:`torch_ssgi.strategy`: native where it can), ``"torch"``
#: (the torch path below), ``"native"`` (the C++ kernel ``native/emitters.cpp``: CPU, 3 channels, float16,
#: bfloat16 or float32; the same mask bit for bit).
EMITTER_STRATEGIES: tuple[str, ...] = (AUTO, "torch", NATIVE)
#: The C++ source behind ``strategy="native"``.
NATIVE_KERNEL = "emitters.cpp"


def native_unsupported(radiance: Tensor) -> str | None:
    """Why the C++ kernel cannot run this call (a sentence naming the argument), or None when it can."""
    if radiance.device.type != "cpu":
        return f"radiance: strategy='native' runs on CPU tensors, got device {radiance.device}"
    if radiance.dtype == torch.float64:
        return "radiance: strategy='native' computes in float32, got float64 (the torch path keeps float64)"
    if radiance.shape[1] != 3:
        return f"radiance: strategy='native' reads 3 channels (Rec.709 luminance), got {radiance.shape[1]}"
    return None


def emitters_path(strategy: str, radiance: Tensor) -> str:
    """The path one call runs: ``strategy`` with ``"auto"`` resolved; ``ValueError`` for ``"native"`` with
    what the kernel does not support."""
    check_choice("strategy", strategy, EMITTER_STRATEGIES)
    if strategy == "torch":
        return strategy
    why = native_unsupported(radiance)
    if why is not None:
        if strategy == NATIVE:
            raise ValueError(f"{why}; use strategy='torch' or 'auto'")
        return "torch"
    return resolve(strategy, "torch", NATIVE_KERNEL, radiance.detach())


def _stride(H: int, W: int) -> int:
    """The level's subsample step: at most ``LEVEL_SAMPLES`` pixels read."""
    return max(1, math.ceil(math.sqrt(H * W / LEVEL_SAMPLES)))


def check_mask(name: str, mask: object, ref: Tensor) -> Tensor:
    """Checks a bool ``(B, 1, H, W)`` mask matching ``ref`` ``(B, C, H, W)`` in batch, size and device."""
    mask = check_tensor(name, mask)
    if mask.dtype != torch.bool:
        raise TypeError(f"{name}: expected a bool tensor, got {mask.dtype}")
    want = (ref.shape[0], 1, ref.shape[2], ref.shape[3])
    if tuple(mask.shape) != want:
        raise ValueError(
            f"{name}: expected shape {want} to match radiance {tuple(ref.shape)}, got {tuple(mask.shape)}"
        )
    if mask.device != ref.device:
        raise ValueError(f"{name}: expected device {ref.device} to match radiance, got {mask.device}")
    return mask


def _check_params(ratio: float, min_neighbours: int, tolerance: float) -> tuple[float, int, float]:
    ratio = check_positive("ratio", ratio)
    tolerance = check_positive("tolerance", tolerance)
    n = min_neighbours
    if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= 8:
        raise ValueError(f"min_neighbours: expected an int in [0, 8], got {min_neighbours!r}")
    return ratio, min_neighbours, tolerance


def _finite_at(t: Tensor, b: Tensor, pix: Tensor) -> Tensor:
    """``(K,)`` bool: every channel of ``t`` ``(B, C, H, W)`` finite at the pixels ``(b, pix)`` (flat)."""
    B, C, H, W = t.shape
    return torch.isfinite(t.reshape(B, C, H * W)[b, :, pix]).all(dim=1)


def _valid_at(radiance: Tensor, depth: Tensor, normal: Tensor, b: Tensor, pix: Tensor) -> Tensor:
    """``(K,)`` bool: the pixels ``(b, pix)`` are valid (finite radiance, depth and normal)."""
    ok = _finite_at(radiance, b, pix)
    return ok & _finite_at(depth, b, pix) & _finite_at(normal, b, pix)


def _levels(lum: Tensor, radiance: Tensor, depth: Tensor, normal: Tensor, sub_given=None) -> Tensor:
    """The per-image level ``(B, 1, 1, 1)`` of the module docstring (0: nothing valid and positive).
    ``sub_given``: the tensors are the strided subsample already."""
    B = lum.shape[0]
    s = _stride(lum.shape[2], lum.shape[3]) if sub_given is None else 1
    sub = lum[:, :, ::s, ::s]
    ok = torch.isfinite(radiance[:, :, ::s, ::s]).all(dim=1, keepdim=True)
    ok &= torch.isfinite(depth[:, :, ::s, ::s]).all(dim=1, keepdim=True)
    ok &= torch.isfinite(normal[:, :, ::s, ::s]).all(dim=1, keepdim=True)
    sub, ok = sub.reshape(B, -1), ok.reshape(B, -1)
    levels = []
    for b in range(B):
        values = sub[b][ok[b]]
        level = values.median() if values.numel() else values.new_zeros(())
        if level <= 0 and values.numel():
            positive = values[values > 0]
            level = positive.median() if positive.numel() else level
        levels.append(level)
    return torch.stack(levels).view(B, 1, 1, 1)


def bright_at(radiance: Tensor, depth: Tensor, normal: Tensor, where: Tensor, ratio: float = EMITTER_RATIO):
    """The pixels of ``where`` that are *bright* in the module docstring's sense (valid, luminance above
    ``ratio`` times the frame's level), evaluated there only: ``(B, 1, H, W)`` bool.

    Args:
        radiance, depth, normal: as :func:`find_emitters`.
        where: ``(B, 1, H, W)`` bool, the pixels to test (a few: the test gathers them).
        ratio: as :func:`find_emitters`, > 0.

    Example:
        >>> import torch
        >>> x = torch.full((1, 3, 6, 6), 0.1); x[:, :, 2, 2] = 50.0
        >>> d = torch.ones(1, 1, 6, 6); n = torch.zeros(1, 3, 6, 6); n[:, 2] = 1
        >>> w = torch.zeros(1, 1, 6, 6, dtype=torch.bool); w[..., 2, 1:4] = True
        >>> bright_at(x, d, n, w)[0, 0, 2, 1:4].tolist()
        [False, True, False]
    """
    check_blur_inputs(radiance, depth, normal)
    where = check_mask("where", where, radiance)
    ratio = check_positive("ratio", ratio)
    x = radiance.detach().to(accumulation_dtype(radiance.dtype))
    B, _, H, W = x.shape
    s = _stride(H, W)
    sub = (slice(None), slice(None), slice(None, None, s), slice(None, None, s))
    level = _levels(luminance(x[sub]), x[sub], depth[sub], normal[sub], sub_given=True)
    b, _, y, xx = where.nonzero(as_tuple=True)
    pix = y * W + xx
    values = x.reshape(B, x.shape[1], H * W)[b, :, pix]  # (K, C)
    lum = luminance(values.T.unsqueeze(0).unsqueeze(-1)).view(-1)
    threshold = torch.where(level > 0, ratio * level, math.inf).view(B)[b]
    hit = (lum > threshold) & _valid_at(x, depth, normal, b, pix)
    out = torch.zeros_like(where)
    out[b[hit], 0, y[hit], xx[hit]] = True
    return out


def _core(radiance, depth, normal, ratio: float, min_neighbours: int, tolerance: float) -> Tensor:
    """The rule of the module docstring, its neighbour test read only at the bright pixels (a light is
    ~1% of a frame): the frame-sized work is the luminance, one comparison and one ``nonzero``."""
    return bright_and_emitters(radiance, depth, normal, ratio, min_neighbours, tolerance)[1]


def bright_and_emitters(radiance, depth, normal, ratio: float, min_neighbours: int, tolerance: float):
    """``(bright, emitters)``, ``(B, 1, H, W)`` bool each: the *bright* pixels of the module docstring (what
    :func:`bright_at` finds, evaluated everywhere with the level computed once) and :func:`find_emitters`'s
    mask, by the torch path (inputs checked by the caller)."""
    x = radiance.detach().to(accumulation_dtype(radiance.dtype))
    B, _, H, W = x.shape
    # At a valid pixel this is the luminance of the module docstring; invalid pixels are dropped below
    # (their luminance may be anything, NaN included, which no comparison takes).
    lum = luminance(x).contiguous()
    level = _levels(lum, x, depth, normal)
    threshold = torch.where(level > 0, ratio * level, math.inf)
    flat = (lum > threshold).view(-1).nonzero().squeeze(1)  # candidates: bright if valid
    b, pix = flat // (H * W), flat % (H * W)
    keep = _valid_at(x, depth, normal, b, pix)
    flat, b, pix = flat[keep], b[keep], pix[keep]
    bright = torch.zeros(B * H * W, dtype=torch.bool, device=x.device)
    bright[flat] = True
    if min_neighbours == 0 or flat.numel() == 0:
        return bright.view(B, 1, H, W), bright.view(B, 1, H, W)
    lum_flat = lum.reshape(-1)
    lp = lum_flat[flat]
    tol = lp * tolerance
    y, xx = pix // W, pix % W
    count = torch.zeros_like(flat)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == 0 and dx == 0:
                continue
            qy, qx = y + dy, xx + dx
            inside = (qy >= 0) & (qy < H) & (qx >= 0) & (qx < W)  # outside the image nothing is bright
            q = (flat + (dy * W + dx)).clamp_(0, B * H * W - 1)
            like = inside & bright[q] & ((lum_flat[q] - lp).abs() <= tol)
            count += like
    out = torch.zeros(B * H * W, dtype=torch.bool, device=x.device)
    out[flat[count >= min_neighbours]] = True
    return bright.view(B, 1, H, W), out.view(B, 1, H, W)


def find_emitters(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    *,
    ratio: float = EMITTER_RATIO,
    min_neighbours: int = MIN_EMITTER_NEIGHBOURS,
    tolerance: float = EMITTER_TOLERANCE,
    strategy: str = AUTO,
) -> Tensor:
    """Marks the directly visible emitters of a noisy frame (see the module docstring for the rule).

    Args:
        radiance: noisy frame ``(B, C, H, W)``, any float dtype.
        depth: ``(B, 1, H, W)``, same dtype and device (only its finiteness is used: geometry).
        normal: ``(B, 3, H, W)``, same dtype and device (only its finiteness is used).
        ratio: a pixel brighter than ``ratio`` times the frame's median luminance may be an emitter, > 0.
        min_neighbours: alike bright neighbours (of 8) a bright pixel needs to count, in [0, 8]; 0 takes
            every bright pixel (fireflies and bright surfaces too).
        tolerance: relative luminance difference of alike neighbours, > 0.
        strategy: ``"auto"`` (default), ``"torch"`` or ``"native"`` (:data:`EMITTER_STRATEGIES`); every
            path gives the same mask.

    Returns:
        ``(B, 1, H, W)`` bool, True on emitter pixels.

    Example:
        >>> import torch
        >>> x = torch.full((1, 3, 8, 8), 0.1)
        >>> x[:, :, 1:3, 1:4] = 20.0                          # a 2x3 light
        >>> x[:, :, 6, 6] = 30.0                              # a firefly
        >>> d = torch.ones(1, 1, 8, 8); n = torch.zeros(1, 3, 8, 8); n[:, 2] = 1
        >>> m = find_emitters(x, d, n)
        >>> int(m.sum()), bool(m[0, 0, 6, 6])
        (6, False)
    """
    check_blur_inputs(radiance, depth, normal)
    ratio, min_neighbours, tolerance = _check_params(ratio, min_neighbours, tolerance)
    if emitters_path(strategy, radiance) == NATIVE:
        H, W = radiance.shape[2], radiance.shape[3]
        return native_op("emitters_native")(
            radiance, depth, normal, _stride(H, W), float(ratio), min_neighbours, float(tolerance)
        )
    return _core(radiance, depth, normal, ratio, min_neighbours, tolerance)


class FindEmitters(nn.Module):
    """Module form of :func:`find_emitters`.

    Args:
        ratio: times the frame's median luminance (default :data:`EMITTER_RATIO`).
        min_neighbours: alike bright neighbours of 8 (default :data:`MIN_EMITTER_NEIGHBOURS`).
        tolerance: relative difference of alike neighbours (default :data:`EMITTER_TOLERANCE`).
        strategy: ``"auto"`` (default), ``"torch"`` or ``"native"`` (see :func:`find_emitters`).

    Shape:
        - radiance ``(B, C, H, W)``, depth ``(B, 1, H, W)``, normal ``(B, 3, H, W)``
        - output ``(B, 1, H, W)`` bool

    Example:
        >>> import torch
        >>> x, d = torch.rand(1, 3, 8, 10), torch.ones(1, 1, 8, 10)
        >>> n = torch.zeros(1, 3, 8, 10); n[:, 2] = 1
        >>> FindEmitters(ratio=8.0)(x, d, n).shape
        torch.Size([1, 1, 8, 10])
    """

    def __init__(
        self,
        ratio: float = EMITTER_RATIO,
        min_neighbours: int = MIN_EMITTER_NEIGHBOURS,
        tolerance: float = EMITTER_TOLERANCE,
        *,
        strategy: str = AUTO,
    ) -> None:
        super().__init__()
        self.ratio, self.min_neighbours, self.tolerance = _check_params(ratio, min_neighbours, tolerance)
        self.strategy = check_choice("strategy", strategy, EMITTER_STRATEGIES)

    def forward(self, radiance: Tensor, depth: Tensor, normal: Tensor) -> Tensor:
        return find_emitters(
            radiance,
            depth,
            normal,
            ratio=self.ratio,
            min_neighbours=self.min_neighbours,
            tolerance=self.tolerance,
            strategy=self.strategy,
        )

    def extra_repr(self) -> str:
        return (
            f"ratio={self.ratio}, min_neighbours={self.min_neighbours}, tolerance={self.tolerance}, "
            f"strategy={self.strategy!r}"
        )
