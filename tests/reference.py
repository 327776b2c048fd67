"""Float64 oracle for the bilateral blur: a plain loop over pixels, written independently of the fast paths.

It follows the formula and the hard-case policy as stated in ``torch_ssgi.bilateral``'s docstring, with
``math`` on Python floats, so it shares no code (and no vectorisation trick) with the package.
"""

from __future__ import annotations

import math

import numpy as np
import torch


def _finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


def reference_bilateral_blur(
    radiance: torch.Tensor,
    depth: torch.Tensor,
    normal: torch.Tensor,
    kernel_size: int = 5,
    sigma_spatial: float = 2.0,
    sigma_depth: float = 0.1,
    sigma_normal: float = 16.0,
    tiny: float = float(np.finfo(np.float32).tiny),
) -> torch.Tensor:
    """``(B, C, H, W)`` float64 result; ``tiny`` is the fallback threshold of the dtype being checked."""
    x = radiance.detach().double().cpu().numpy()
    d = depth.detach().double().cpu().numpy()
    n = normal.detach().double().cpu().numpy()
    B, C, H, W = x.shape
    r = kernel_size // 2
    out = np.zeros_like(x)

    def unit(b, y, xx):
        v = n[b, :, y, xx]
        length = math.sqrt(sum(c * c for c in v))
        return [c / max(length, 1e-6) for c in v]

    for b in range(B):
        for y in range(H):
            for xx in range(W):
                centre = x[b, :, y, xx]
                fallback = centre if _finite(centre) else np.zeros(C)
                if not (math.isfinite(d[b, 0, y, xx]) and _finite(n[b, :, y, xx])):
                    out[b, :, y, xx] = fallback
                    continue
                np_ = unit(b, y, xx)
                num = np.zeros(C)
                den = 0.0
                for dy in range(-r, r + 1):
                    for dx in range(-r, r + 1):
                        qy = min(max(y + dy, 0), H - 1)
                        qx = min(max(xx + dx, 0), W - 1)
                        xq = x[b, :, qy, qx]
                        if not (_finite(xq) and math.isfinite(d[b, 0, qy, qx]) and _finite(n[b, :, qy, qx])):
                            continue
                        spatial = math.exp(-(dy * dy + dx * dx) / (2 * sigma_spatial**2))
                        depth_term = math.exp(-abs(d[b, 0, qy, qx] - d[b, 0, y, xx]) / sigma_depth)
                        if sigma_normal == 0:
                            normal_term = 1.0
                        else:
                            cos = sum(a * c for a, c in zip(np_, unit(b, qy, qx), strict=True))
                            normal_term = max(cos, 0.0) ** sigma_normal
                        w = spatial * depth_term * normal_term
                        num += w * xq
                        den += w
                out[b, :, y, xx] = num / den if den >= tiny else fallback
    return torch.from_numpy(out)


def reference_atrous_pass(
    radiance: torch.Tensor,
    depth: torch.Tensor,
    normal: torch.Tensor,
    variance: torch.Tensor,
    step: int = 1,
    kernel_size: int = 5,
    sigma_spatial: float = 2.0,
    sigma_depth: float = 0.1,
    sigma_normal: float = 16.0,
    sigma_luminance: float = 4.0,
    eps: float = 1e-6,
    tiny: float = float(np.finfo(np.float32).tiny),
    depth_scale: float = 1.0,
    guide: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """One a-trous pass of ``torch_ssgi.atrous`` (formula in its docstring), float64 loops.

    Returns ``(out, var_out)``, both float64. Luminance: Rec.709 for 3 channels, else the channel mean;
    the variance prefilter is the 3x3 ``[1, 2, 1]^2 / 16`` blur with clamped coordinates.
    ``depth_scale``: the factor of the depth differences (``depth_step_power``); ``guide``: ``(B, 1, H, W)``,
    the luminance the term compares instead of the radiance's (``prefilter_luminance``).
    """
    x = radiance.detach().double().cpu().numpy()
    d = depth.detach().double().cpu().numpy()
    n = normal.detach().double().cpu().numpy()
    v = variance.detach().double().cpu().numpy()
    lg = guide.detach().double().cpu().numpy() if guide is not None else None
    B, C, H, W = x.shape
    r = kernel_size // 2
    out = np.zeros_like(x)
    vout = np.zeros_like(v)

    def clampc(y, xx):
        return min(max(y, 0), H - 1), min(max(xx, 0), W - 1)

    def lum(vec):
        vec = [c if math.isfinite(c) else 0.0 for c in vec] if not _finite(vec) else list(vec)
        if C == 3:
            return 0.2126 * vec[0] + 0.7152 * vec[1] + 0.0722 * vec[2]
        return sum(vec) / C

    def unit(b, y, xx):
        vv = n[b, :, y, xx]
        length = math.sqrt(sum(c * c for c in vv))
        return [c / max(length, 1e-6) for c in vv]

    for b in range(B):
        for y in range(H):
            for xx in range(W):
                centre = x[b, :, y, xx]
                fallback = centre if _finite(centre) else np.zeros(C)
                if not (math.isfinite(d[b, 0, y, xx]) and _finite(n[b, :, y, xx])):
                    out[b, :, y, xx] = fallback
                    vout[b, 0, y, xx] = v[b, 0, y, xx]
                    continue
                g = 0.0
                for dy in (-1, 0, 1):
                    for dx in (-1, 0, 1):
                        qy, qx = clampc(y + dy, xx + dx)
                        g += (2 - abs(dy)) * (2 - abs(dx)) / 16 * v[b, 0, qy, qx]
                scale = sigma_luminance * math.sqrt(max(g, 0.0)) + eps
                lp = (lum(centre) if _finite(centre) else 0.0) if lg is None else lg[b, 0, y, xx]
                np_ = unit(b, y, xx)
                num = np.zeros(C)
                den = vacc = 0.0
                for oy in range(-r, r + 1):
                    for ox in range(-r, r + 1):
                        qy, qx = clampc(y + oy * step, xx + ox * step)
                        xq = x[b, :, qy, qx]
                        if not (_finite(xq) and math.isfinite(d[b, 0, qy, qx]) and _finite(n[b, :, qy, qx])):
                            continue
                        w = math.exp(-(oy * oy + ox * ox) / (2 * sigma_spatial**2))
                        w *= math.exp(-abs(d[b, 0, qy, qx] - d[b, 0, y, xx]) / sigma_depth * depth_scale)
                        if sigma_normal != 0:
                            cos = sum(a * c for a, c in zip(np_, unit(b, qy, qx), strict=True))
                            w *= max(cos, 0.0) ** sigma_normal
                        lq = lum(xq) if lg is None else lg[b, 0, qy, qx]
                        w *= math.exp(-abs(lq - lp) / scale)
                        num += w * xq
                        den += w
                        vacc += w * w * v[b, 0, qy, qx]
                if den >= tiny:
                    out[b, :, y, xx] = num / den
                    vout[b, 0, y, xx] = vacc / (den * den)
                else:
                    out[b, :, y, xx] = fallback
                    vout[b, 0, y, xx] = v[b, 0, y, xx]
    return torch.from_numpy(out), torch.from_numpy(vout)


def reference_luminance_guide(radiance, depth, normal, exclude=None) -> torch.Tensor:
    """``torch_ssgi.atrous.luminance_guide`` in float64 loops: the gated 3x3 ``[1, 2, 1]^2 / 16`` blur of
    the luminance (non-finite pixels count as 0; the gate: finite radiance, depth and normal, not
    excluded; clamped coordinates), the pixel's own luminance where the window's gate is all 0."""
    x = radiance.detach().double().cpu().numpy()
    d = depth.detach().double().cpu().numpy()
    n = normal.detach().double().cpu().numpy()
    ex = exclude.cpu().numpy() if exclude is not None else np.zeros(d.shape, dtype=bool)
    B, C, H, W = x.shape
    out = np.zeros((B, 1, H, W))

    def lum(vec):
        if not _finite(vec):
            return 0.0
        return 0.2126 * vec[0] + 0.7152 * vec[1] + 0.0722 * vec[2] if C == 3 else sum(vec) / C

    for b in range(B):
        for y in range(H):
            for xx in range(W):
                num = den = 0.0
                for dy in (-1, 0, 1):
                    for dx in (-1, 0, 1):
                        qy, qx = min(max(y + dy, 0), H - 1), min(max(xx + dx, 0), W - 1)
                        ok = _finite(x[b, :, qy, qx]) and math.isfinite(d[b, 0, qy, qx])
                        ok = ok and _finite(n[b, :, qy, qx]) and not ex[b, 0, qy, qx]
                        if ok:
                            k = (2 - abs(dy)) * (2 - abs(dx)) / 16
                            num += k * lum(x[b, :, qy, qx])
                            den += k
                out[b, 0, y, xx] = num / den if den > 0 else lum(x[b, :, y, xx])
    return torch.from_numpy(out)
