"""Noise-variance estimates of the luminance for the variance-guided a-trous filter (:mod:`.atrous`).

Luminance ``l`` of a ``(B, C, H, W)`` signal: Rec.709 ``0.2126 R + 0.7152 G + 0.0722 B`` for ``C == 3``, the
channel mean for any other ``C`` (:func:`luminance`).

Two estimates of ``var(l)`` per pixel, as SVGF uses them:

* **spatial** (one frame, :func:`spatial_variance`): the edge-aware local moments ``m1 = E[l]``,
  ``m2 = E[l^2]`` over a ``k x k`` window weighted by the seed's bilateral weight (spatial Gaussian, depth,
  normal; it *is* :func:`torch_ssgi.bilateral_blur` run on the two channels ``(l, l^2)``), and
  ``var = max(m2 - m1^2, 0)``. It sees signal structure as well as noise (a shadow edge inside the window
  raises it), which is why SVGF switches to the temporal estimate once history exists.
* **temporal** (:func:`luminance_moments` / :func:`moments_variance`): feed ``(l, l^2)`` to a
  :class:`torch_ssgi.TemporalAccumulation` (its own instance, in the same mode as the radiance's: with
  motion it is reprojected with the same disocclusion tests) and read ``var = max(m2 - m1^2, 0)`` off
  its output. :class:`torch_ssgi.SSGIDenoiser` with ``preset="quality"`` does exactly that and uses the
  temporal estimate where a pixel's history holds at least ``MIN_TEMPORAL_FRAMES`` frames.

Hard cases follow :mod:`torch_ssgi.bilateral`: a pixel with non-finite radiance gives no weight (its
estimate comes from its neighbours); a pixel without geometry (non-finite depth or normal, or a zero normal
isolated from everything) falls back to its own moments, i.e. variance 0. The result is finite and >= 0
everywhere. Estimates are returned in float32 (float64 for float64 input): ``l^2`` of float16 HDR values
would overflow float16.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from ._checks import check_image, check_odd_size
from .bilateral import accumulation_dtype, bilateral_blur, check_blur_inputs, check_blur_params

__all__ = [
    "LUMA_WEIGHTS",
    "MIN_TEMPORAL_FRAMES",
    "SpatialVariance",
    "luminance",
    "luminance_moments",
    "moments_of",
    "moments_variance",
    "spatial_variance",
]

#: Rec.709 luma weights, used for 3-channel signals.
LUMA_WEIGHTS = (0.2126, 0.7152, 0.0722)
#: SVGF's threshold: a pixel's temporal moments are trusted once its history holds this many frames.
MIN_TEMPORAL_FRAMES = 4


def luminance(x: Tensor) -> Tensor:
    """Luminance ``(B, 1, H, W)`` of ``x`` ``(B, C, H, W)``: Rec.709 for ``C == 3``, else the channel mean.

    Non-finite channels give a non-finite luminance (callers gate on it). Computed in ``x``'s dtype.

    Example:
        >>> import torch
        >>> round(luminance(torch.ones(1, 3, 2, 2))[0, 0, 0, 0].item(), 6)
        1.0
        >>> luminance(torch.tensor([[[[2.0]], [[4.0]]]])).item()
        3.0
    """
    if x.shape[1] == 3:
        r, g, b = LUMA_WEIGHTS
        # 3 kernels instead of 5 (add_ on the fresh product is autograd-safe)
        return torch.mul(x[:, 0:1], r).add_(x[:, 1:2], alpha=g).add_(x[:, 2:3], alpha=b)
    return x.mean(dim=1, keepdim=True)


def luminance_moments(x: Tensor) -> Tensor:
    """``(l, l^2)`` ``(B, 2, H, W)`` of ``x`` ``(B, C, H, W)``, in float32 (float64 for float64 input).

    Feed these to a :class:`torch_ssgi.TemporalAccumulation` to accumulate temporal moments.

    Example:
        >>> import torch
        >>> luminance_moments(torch.full((1, 1, 1, 1), 3.0)).flatten().tolist()
        [3.0, 9.0]
    """
    check_image("x", x)
    return moments_of(x.to(accumulation_dtype(x.dtype)))


def moments_of(x: Tensor) -> Tensor:
    """The core of :func:`luminance_moments`: ``(l, l^2)`` ``(B, 2, H, W)`` in ``x``'s own dtype, unchecked
    (what :class:`torch_ssgi.TemporalAccumulation` with ``moments=True`` accumulates)."""
    lum = luminance(x)
    return torch.cat([lum, lum * lum], dim=1)


def moments_variance(moments: Tensor) -> Tensor:
    """``max(m2 - m1^2, 0)`` ``(B, 1, H, W)`` from moments ``(B, 2, H, W)``; non-finite moments give 0.

    Example:
        >>> import torch
        >>> moments_variance(torch.tensor([[[[1.0]], [[1.5]]]])).item()
        0.5
    """
    check_image("moments", moments, channels=2)
    m1, m2 = moments[:, 0:1], moments[:, 1:2]
    var = (m2 - m1 * m1).clamp_min(0.0)
    return torch.nan_to_num(var, nan=0.0, posinf=0.0, neginf=0.0)


def spatial_variance(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    *,
    kernel_size: int = 3,
    sigma_spatial: float = 2.0,
    sigma_depth: float = 0.1,
    sigma_normal: float = 16.0,
) -> Tensor:
    """Edge-aware spatial estimate of the luminance variance of one frame (see the module docstring).

    Args:
        radiance: ``(B, C, H, W)``, any float dtype.
        depth: ``(B, 1, H, W)``, same dtype and device.
        normal: ``(B, 3, H, W)``, same dtype and device.
        kernel_size: odd window size of the moments, >= 1 (1 gives 0 everywhere).
        sigma_spatial, sigma_depth, sigma_normal: the bilateral weight, as :func:`torch_ssgi.bilateral_blur`.

    Returns:
        ``var(l)`` ``(B, 1, H, W)``, finite and >= 0, float32 (float64 for float64 input).

    Example:
        >>> import torch
        >>> x = torch.rand(1, 3, 16, 24)
        >>> d = torch.ones(1, 1, 16, 24)
        >>> n = torch.zeros(1, 3, 16, 24); n[:, 2] = 1
        >>> var = spatial_variance(x, d, n)
        >>> var.shape, bool((var >= 0).all())
        (torch.Size([1, 1, 16, 24]), True)
    """
    check_blur_inputs(radiance, depth, normal)
    check_blur_params(kernel_size, sigma_spatial, sigma_depth, sigma_normal)
    return _spatial_variance(radiance, depth, normal, kernel_size, sigma_spatial, sigma_depth, sigma_normal)


# Under torch.compile this runs as it does eagerly, with the same bits: inductor fuses m2 - m1 * m1 into one
# multiply-add, which moves E[l^2] - E[l]^2 (it cancels) by up to 5e-5 relative; the blur inside is an
# opaque call anyway. The boundary sits on this inner function: torch.compile(spatial_variance) compiles a
# top-level function through a disable decorator of its own.
@torch.compiler.disable
def _spatial_variance(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    kernel_size: int,
    sigma_spatial: float,
    sigma_depth: float,
    sigma_normal: float,
) -> Tensor:
    acc = accumulation_dtype(radiance.dtype)
    moments = bilateral_blur(
        luminance_moments(radiance),
        depth.to(acc),
        normal.to(acc),
        kernel_size=kernel_size,
        sigma_spatial=sigma_spatial,
        sigma_depth=sigma_depth,
        sigma_normal=sigma_normal,
    )
    return moments_variance(moments)


class SpatialVariance(nn.Module):
    """Module form of :func:`spatial_variance`.

    Args:
        kernel_size: odd window size (default 3).
        sigma_spatial, sigma_depth, sigma_normal: the bilateral weight (the seed's defaults).

    Shape:
        - radiance ``(B, C, H, W)``, depth ``(B, 1, H, W)``, normal ``(B, 3, H, W)``
        - output ``(B, 1, H, W)``, float32 (float64 for float64 input)

    Example:
        >>> import torch
        >>> x, d = torch.rand(2, 3, 9, 11), torch.ones(2, 1, 9, 11)
        >>> n = torch.zeros(2, 3, 9, 11); n[:, 2] = 1
        >>> SpatialVariance()(x, d, n).shape
        torch.Size([2, 1, 9, 11])
    """

    def __init__(
        self,
        kernel_size: int = 3,
        sigma_spatial: float = 2.0,
        sigma_depth: float = 0.1,
        sigma_normal: float = 16.0,
    ) -> None:
        super().__init__()
        check_odd_size("kernel_size", kernel_size)
        check_blur_params(kernel_size, sigma_spatial, sigma_depth, sigma_normal)
        self.kernel_size = kernel_size
        self.sigma_spatial = float(sigma_spatial)
        self.sigma_depth = float(sigma_depth)
        self.sigma_normal = float(sigma_normal)

    def forward(self, radiance: Tensor, depth: Tensor, normal: Tensor) -> Tensor:
        return spatial_variance(
            radiance,
            depth,
            normal,
            kernel_size=self.kernel_size,
            sigma_spatial=self.sigma_spatial,
            sigma_depth=self.sigma_depth,
            sigma_normal=self.sigma_normal,
        )

    def extra_repr(self) -> str:
        return (
            f"kernel_size={self.kernel_size}, sigma_spatial={self.sigma_spatial}, "
            f"sigma_depth={self.sigma_depth}, sigma_normal={self.sigma_normal}"
        )
