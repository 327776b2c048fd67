"""Firefly suppression before filtering: clamp a pixel's luminance to its neighbours' mean + k std.

For pixel ``p`` with luminance ``l(p)`` (:func:`torch_ssgi.variance.luminance`), over the *other* valid
pixels ``q`` of the ``k x k`` window (coordinates clamped to the image, as everywhere; the centre itself is
left out, so a spike cannot widen its own bound):

    mu(p), sd(p) = mean and (population) std of l(q)
    t(p)         = mu(p) + k_sigma * sd(p)
    out(p)       = x(p) * min(1, t(p) / l(p))        when l(p) > t(p), else x(p)

The colour is scaled as a whole, so the chromaticity of a clamped pixel is kept.

Policy (the WGSL twin ``shaders/firefly_clamp.wgsl`` implements the same rules):

* **Valid samples**: finite radiance in every channel and geometry (finite depth and normal, as in
  :mod:`torch_ssgi.bilateral`). Only valid neighbours enter ``mu`` and ``sd``; a pixel that is not valid
  itself is returned unchanged (NaN stays NaN for the blur to heal; sky is never clamped).
* **Too few neighbours**: with fewer than ``MIN_NEIGHBOURS`` valid neighbours the pixel is unchanged.
* **No bias on noise-free input**: the clamp only lowers a pixel that stands ``k_sigma`` standard deviations
  above *all* of its neighbours. On a smooth or piecewise-smooth image (flat regions, gradients, edges
  between regions) no pixel does: a pixel on the bright side of an edge has bright neighbours, which widen
  ``sd``. Only an isolated one-pixel peak is lowered; ``tests/test_firefly.py`` bounds what that costs on
  the noise-free built-in scenes.
* **Precision**: float16/bfloat16 are computed in float32 and returned in their dtype. Gradients are
  finite everywhere (``sqrt`` is guarded at 0).

Two paths (``strategy=``, :data:`FIREFLY_STRATEGIES`) give the same bits: the torch ops below, and the C++
kernel ``native/firefly.cpp`` (CPU; float16, bfloat16 or float32; windows up to 15), which ``"auto"`` runs
on the CPU when no gradient is needed (:mod:`torch_ssgi.strategy`).

``k_sigma`` (default 3.0): lower clamps more noise but also more signal. With 5x5 windows on 2-spp
multiplicative noise (std = 0.71 x mean), ``k_sigma = 3`` lowers ~1% of pixels, the tail that the seed
blur smears into blotches.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ._checks import check_choice, check_odd_size, check_positive
from .bilateral import accumulation_dtype, check_blur_inputs
from .strategy import AUTO, NATIVE, native_op, resolve
from .variance import luminance

__all__ = ["FIREFLY_STRATEGIES", "FireflyClamp", "MIN_NEIGHBOURS", "firefly_clamp", "firefly_torch"]

#: A pixel with fewer valid neighbours than this is never clamped (its statistics mean nothing).
MIN_NEIGHBOURS = 3
#: Variance floor under the square root (finite gradients on flat neighbourhoods).
_VAR_TINY = 1e-30
#: ``strategy=`` choices: ``"auto"`` (the default: the C++ kernel on the CPU without a gradient, else the
#: torch path), ``"torch"``, ``"native"`` (the C++ kernel; ``ValueError`` where it does not apply).
FIREFLY_STRATEGIES: tuple[str, ...] = (AUTO, "torch", NATIVE)
#: The C++ source behind ``strategy="native"``.
NATIVE_KERNEL = "firefly.cpp"
#: The largest window the C++ kernel takes.
NATIVE_MAX_KERNEL_SIZE = 15


def _check_params(k_sigma: float, kernel_size: int) -> tuple[float, int]:
    k_sigma = check_positive("k_sigma", k_sigma)
    kernel_size = check_odd_size("kernel_size", kernel_size)
    if kernel_size < 3:
        raise ValueError(
            f"kernel_size: expected an odd int >= 3 (the centre needs neighbours), got {kernel_size}"
        )
    return k_sigma, kernel_size


def native_unsupported(radiance: Tensor, kernel_size: int) -> str | None:
    """Why the C++ kernel cannot run this call (a sentence naming the argument), or None when it can."""
    if radiance.device.type != "cpu":
        return f"radiance: strategy='native' runs on CPU tensors, got device {radiance.device}"
    if radiance.dtype == torch.float64:
        return "radiance: strategy='native' computes in float32, got float64 (the torch path keeps float64)"
    if kernel_size > NATIVE_MAX_KERNEL_SIZE:
        return (
            f"kernel_size: strategy='native' takes windows up to {NATIVE_MAX_KERNEL_SIZE}, got {kernel_size}"
        )
    return None


def firefly_path(strategy: str, radiance: Tensor, kernel_size: int) -> str:
    """The path one call runs: ``strategy`` with ``"auto"`` resolved; ``ValueError`` for ``"native"`` with
    what the kernel does not support."""
    check_choice("strategy", strategy, FIREFLY_STRATEGIES)
    if strategy == "torch":
        return strategy
    why = native_unsupported(radiance, kernel_size)
    if why is not None:
        if strategy == NATIVE:
            raise ValueError(f"{why}; use strategy='torch' or 'auto'")
        return "torch"
    return resolve(strategy, "torch", NATIVE_KERNEL, radiance)


@torch.compiler.disable  # under torch.compile as eagerly: the traced full-frame graph compiled for ~40 s
def firefly_torch(
    radiance: Tensor, depth: Tensor, normal: Tensor, k_sigma: float, kernel_size: int
) -> Tensor:
    """The torch path of :func:`firefly_clamp`, inputs checked (what the C++ op differentiates through)."""
    acc = accumulation_dtype(radiance.dtype)
    x = radiance.to(acc)
    x_ok = torch.isfinite(x).all(dim=1, keepdim=True)
    geom = torch.isfinite(depth).all(dim=1, keepdim=True) & torch.isfinite(normal).all(dim=1, keepdim=True)
    valid = x_ok & geom
    v = valid.to(acc)
    lum = torch.where(valid, luminance(torch.where(x_ok, x, 0.0)), 0.0)
    r = kernel_size // 2
    H, W = x.shape[2], x.shape[3]
    padded = F.pad(torch.cat([v, lum, lum * lum], dim=1), (r, r, r, r), mode="replicate")
    sums = None
    for dy in range(kernel_size):
        for dx in range(kernel_size):
            if dy == r and dx == r:
                continue  # the centre is left out (summed, not subtracted: a spike would cancel badly)
            tap = padded[:, :, dy : dy + H, dx : dx + W]
            sums = tap if sums is None else sums + tap
    count = sums[:, 0:1]
    safe = count.clamp_min(1.0)
    mean = sums[:, 1:2] / safe
    var = (sums[:, 2:3] / safe - mean * mean).clamp_min(0.0)
    sd = torch.where(var > 0, var.clamp_min(_VAR_TINY).sqrt(), 0.0)
    bound = mean + k_sigma * sd
    clamp = valid & (count >= MIN_NEIGHBOURS) & (lum > bound) & (lum > 0)
    scale = torch.where(clamp, bound.clamp_min(0.0) / torch.where(clamp, lum, 1.0), 1.0)
    out = torch.where(clamp, x * scale, x)
    # Invalid pixels keep their own values exactly (including NaN / Inf).
    return torch.where(valid, out, x).to(radiance.dtype)


def firefly_clamp(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    *,
    k_sigma: float = 3.0,
    kernel_size: int = 5,
    strategy: str = AUTO,
) -> Tensor:
    """Lowers pixels whose luminance exceeds their neighbours' mean + ``k_sigma`` std (module docstring).

    Args:
        radiance: noisy SSGI ``(B, C, H, W)``, any float dtype.
        depth: ``(B, 1, H, W)``, same dtype and device (only its finiteness is used: geometry).
        normal: ``(B, 3, H, W)``, same dtype and device (only its finiteness is used).
        k_sigma: bound in standard deviations above the neighbours' mean, > 0.
        kernel_size: odd window size >= 3 (the neighbours are the other ``k * k - 1`` pixels).
        strategy: ``"auto"`` (default), ``"torch"`` or ``"native"`` (:data:`FIREFLY_STRATEGIES`); every
            path gives the same bits.

    Returns:
        ``(B, C, H, W)`` in the dtype of ``radiance``; unchanged wherever nothing stands out.

    Example:
        >>> import torch
        >>> x = torch.ones(1, 3, 9, 9); x[:, :, 4, 4] = 100.0            # one firefly on a flat image
        >>> d = torch.ones(1, 1, 9, 9); n = torch.zeros(1, 3, 9, 9); n[:, 2] = 1
        >>> out = firefly_clamp(x, d, n)
        >>> out[0, 0, 4, 4].item(), bool((out[:, :, :4] == 1).all())
        (1.0, True)
    """
    k_sigma, kernel_size = _check_params(k_sigma, kernel_size)
    return _clamp(radiance, depth, normal, k_sigma, kernel_size, strategy)[0]


def _clamp(
    radiance: Tensor, depth: Tensor, normal: Tensor, k_sigma: float, kernel_size: int, strategy: str
) -> tuple[Tensor, str]:
    """The clamp of checked parameters on the path ``strategy`` resolves to: ``(output, path)``."""
    check_blur_inputs(radiance, depth, normal)
    path = firefly_path(strategy, radiance, kernel_size)
    if path == NATIVE:
        return native_op("firefly_native")(radiance, depth, normal, k_sigma, kernel_size), path
    return firefly_torch(radiance, depth, normal, k_sigma, kernel_size), path


class FireflyClamp(nn.Module):
    """Module form of :func:`firefly_clamp`.

    Args:
        k_sigma: bound in standard deviations above the neighbours' mean (default 3.0).
        kernel_size: odd window size >= 3 (default 5).
        strategy: as :func:`firefly_clamp` (default ``"auto"``); the path the last call took is
            ``last_path``.

    Shape:
        - radiance ``(B, C, H, W)``, depth ``(B, 1, H, W)``, normal ``(B, 3, H, W)``
        - output ``(B, C, H, W)``, dtype of radiance

    Example:
        >>> import torch
        >>> x, d = torch.rand(1, 3, 8, 10), torch.ones(1, 1, 8, 10)
        >>> n = torch.zeros(1, 3, 8, 10); n[:, 2] = 1
        >>> FireflyClamp(k_sigma=2.5)(x, d, n).shape
        torch.Size([1, 3, 8, 10])
    """

    def __init__(self, k_sigma: float = 3.0, kernel_size: int = 5, *, strategy: str = AUTO) -> None:
        super().__init__()
        self.k_sigma, self.kernel_size = _check_params(k_sigma, kernel_size)
        self.strategy = check_choice("strategy", strategy, FIREFLY_STRATEGIES)
        self.last_path: str | None = None

    def forward(self, radiance: Tensor, depth: Tensor, normal: Tensor) -> Tensor:
        out, self.last_path = _clamp(radiance, depth, normal, self.k_sigma, self.kernel_size, self.strategy)
        return out

    def extra_repr(self) -> str:
        return f"k_sigma={self.k_sigma}, kernel_size={self.kernel_size}, strategy={self.strategy!r}"
