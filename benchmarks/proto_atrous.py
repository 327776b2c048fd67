"""Research prototype of the a-trous filter with formula variants (used by ``sweep_quality.py``).

A plain, slow, per-tap torch re-implementation of :func:`torch_ssgi.atrous.atrous_filter` (same weights:
spatial Gaussian in taps, depth, normal, variance-guided luminance; SVGF's variance propagation and 3x3
prefilter; excluded pixels and pixels without geometry keep their value and give no weight; clamped
coordinates), so that formula changes can be measured on the real renders before anyone writes them into
the filter and its twins. With every option at its default it matches the filter to float32 rounding on
finite inputs (checked by ``python benchmarks/proto_atrous.py``).

Options beyond the filter's:

* ``depth_mode="gradient"``: SVGF's depth weight, ``exp(-|z(q) - z(p)| / (sigma_depth * fw(p) * step *
  |o| + eps))`` with ``fw = |dz/dx| + |dz/dy|`` (each the smaller of the forward and backward difference,
  so an edge does not widen it): the tolerance follows the surface's slope and the tap distance, where the
  filter's ``exp(-|z(q) - z(p)| / sigma_depth)`` stops a slanted wall's far taps as if they were an edge.
* ``depth_step_power=p``: pass ``i`` divides the depth difference by ``step^p`` (the tap distance part of
  the above, without the per-pixel slope).
* ``guide_passes``: the passes whose luminance term compares the gated 3x3 ``[1, 2, 1]^2 / 16`` blur of
  the luminance instead of the raw one (one noisy sample, the centre's above all, no longer decides).
  ``guide_mode="bilateral"``: the seed's 3x3 bilateral blur (depth and normal weights) instead.
* ``sl_schedule``: per-pass factors of ``sigma_luminance``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from torch_ssgi.atrous import LUMINANCE_EPS, atrous_filter, prefilter_variance
from torch_ssgi.bilateral import bilateral_blur, gaussian_weights
from torch_ssgi.variance import MIN_TEMPORAL_FRAMES, luminance, moments_variance, spatial_variance

DEPTH_EPS = 1e-6


def _shift(t, oy, ox, R):
    """``t`` read at ``p + (oy, ox)`` with clamped coordinates (``t`` replicate-padded by ``R``)."""
    H, W = t.shape[2] - 2 * R, t.shape[3] - 2 * R
    return t[:, :, R + oy : R + oy + H, R + ox : R + ox + W]


def _gated_blur(v, gate):
    den = prefilter_variance(gate)
    return torch.where(den > 0, prefilter_variance(v * gate) / den.clamp_min(1e-12), v)


def depth_slope(z, gate):
    """``|dz/dx| + |dz/dy|``, each axis the smaller of the forward and backward difference."""
    p = F.pad(z, (1, 1, 1, 1), mode="replicate")
    g = F.pad(gate, (1, 1, 1, 1), mode="replicate")
    H, W = z.shape[2:]
    big = torch.finfo(z.dtype).max

    def diff(oy, ox):
        d = (p[:, :, 1 + oy : 1 + oy + H, 1 + ox : 1 + ox + W] - z).abs()
        return torch.where(g[:, :, 1 + oy : 1 + oy + H, 1 + ox : 1 + ox + W] > 0, d, big)

    dx = torch.minimum(diff(0, 1), diff(0, -1))
    dy = torch.minimum(diff(1, 0), diff(-1, 0))
    dx = torch.where(dx == big, 0.0, dx)
    dy = torch.where(dy == big, 0.0, dy)
    return dx + dy


def proto_atrous(
    x,
    depth,
    normal,
    variance=None,
    *,
    exclude=None,
    passes=4,
    kernel_size=3,
    sigma_spatial=2.0,
    sigma_depth=0.1,
    sigma_normal=16.0,
    sigma_luminance=6.0,
    variance_kernel_size=3,
    moments=None,
    history_length=None,
    max_frames=math.inf,
    depth_mode="absolute",
    depth_step_power=0.0,
    guide_passes=(),
    guide_mode="box",
    sl_schedule=None,
):
    """See the module docstring. Float32, finite ``x``; returns the filtered ``(B, C, H, W)``.

    ``moments``, ``history_length``, ``max_frames``: the filter's temporal form (where it has one): the
    moments' variance over ``clamp(history_length, 1, max_frames)`` where the history holds
    ``MIN_TEMPORAL_FRAMES``, the spatial estimate elsewhere."""
    geom = torch.isfinite(depth) & torch.isfinite(normal).all(1, keepdim=True)
    geom &= normal.abs().sum(1, keepdim=True) > 0
    if exclude is not None:
        geom &= ~exclude
    z = torch.where(geom, depth, 0.0)
    n = F.normalize(torch.where(geom, normal, 0.0), dim=1)
    g = geom.to(x.dtype)
    if variance is None:
        variance = spatial_variance(
            x,
            depth.masked_fill(~geom, float("nan")),
            normal,
            kernel_size=variance_kernel_size,
            sigma_spatial=sigma_spatial,
            sigma_depth=sigma_depth,
            sigma_normal=sigma_normal,
        )
        if moments is not None:
            length = torch.nan_to_num(history_length.float(), nan=0.0)
            temporal = moments_variance(moments.float()) / length.clamp(1.0, max_frames)
            variance = torch.where(length >= MIN_TEMPORAL_FRAMES, temporal, variance)
    var = torch.nan_to_num(variance.float(), nan=0.0, posinf=0.0).clamp_min(0.0)
    slope = depth_slope(z, g) if depth_mode == "gradient" else None
    spatial = gaussian_weights(kernel_size, sigma_spatial)
    r = kernel_size // 2
    for i in range(passes):
        s = 1 << i
        R = r * s
        sl = sigma_luminance * (sl_schedule[i] if sl_schedule else 1.0)
        lum = luminance(x)
        if i in guide_passes and guide_mode == "bilateral":
            lum = bilateral_blur(
                lum,
                depth.masked_fill(~geom, float("nan")),
                normal,
                kernel_size=3,
                sigma_spatial=sigma_spatial,
                sigma_depth=sigma_depth,
                sigma_normal=sigma_normal,
            )
        elif i in guide_passes:
            lum = _gated_blur(lum, g)
        inv = 1.0 / (sl * prefilter_variance(var).sqrt() + LUMINANCE_EPS)
        pads = [F.pad(t, (R, R, R, R), mode="replicate") for t in (x, lum, z, n, g, var)]
        xp, lp, zp, np_, gp, vp = pads
        num = torch.zeros_like(x)
        den = torch.zeros_like(g)
        vacc = torch.zeros_like(var)
        for a in range(-r, r + 1):
            for b in range(-r, r + 1):
                oy, ox = a * s, b * s
                dz = (_shift(zp, oy, ox, R) - z).abs()
                if depth_mode == "gradient":
                    if a == 0 and b == 0:
                        tz = torch.zeros_like(dz)
                    else:
                        dist = s * (a * a + b * b) ** 0.5
                        tz = dz / (sigma_depth * slope * dist + DEPTH_EPS)
                else:
                    tz = dz / (sigma_depth * s**depth_step_power)
                dl = (_shift(lp, oy, ox, R) - lum).abs()
                w = torch.exp(-tz - dl * inv) * spatial[(a + r) * kernel_size + (b + r)]
                if sigma_normal > 0:
                    cos = (_shift(np_, oy, ox, R) * n).sum(1, keepdim=True).clamp_min(0.0)
                    w = w * cos.pow(sigma_normal)
                w = w * _shift(gp, oy, ox, R)
                num += w * _shift(xp, oy, ox, R)
                den += w
                vacc += w * w * _shift(vp, oy, ox, R)
        ok = geom & (den > 0)
        x = torch.where(ok, num / den.clamp_min(1e-30), x)
        var = torch.where(ok, vacc / den.clamp_min(1e-30).square(), var)
    return x


if __name__ == "__main__":
    torch.manual_seed(0)
    B, H, W = 1, 37, 53
    x = torch.rand(B, 3, H, W) * 4
    d = 1 + torch.rand(B, 1, H, W) * 0.3
    d[..., :, 20:] += 2
    nrm = F.normalize(torch.randn(B, 3, H, W) * 0.2 + torch.tensor([0, 0, 1.0]).view(1, 3, 1, 1), dim=1)
    ex = torch.zeros(B, 1, H, W, dtype=torch.bool)
    ex[..., 5:8, 5:9] = True
    kw = dict(passes=4, kernel_size=3, sigma_luminance=6.0)
    want = atrous_filter(x, d, nrm, exclude=ex, strategy="fused", **kw)
    got = proto_atrous(x, d, nrm, exclude=ex, **kw)
    print("max |proto - atrous_filter|:", float((got - want).abs().max()), "of", float(want.abs().max()))
