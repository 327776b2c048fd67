"""Reprojection of the temporal history under motion, with per-tap disocclusion tests (SVGF-style).

Motion is backward screen-space motion in pixels: the surface seen at pixel centre ``c = (x + 0.5, y + 0.5)``
was at ``c + motion`` in the previous frame. The history is fetched there with a bilinear filter whose four
taps are tested one by one; rejected taps drop out and the accepted weights are renormalised:

* a tap is **off screen** when it lies outside the image (no clamping: an off-screen tap is rejected);
* a tap is **empty** when its history pixel is empty (after reset, or never had a valid sample);
* a tap fails **depth** when ``|d_prev - d| > depth_threshold * |d|`` (relative linear depth);
* a tap fails **normal** when ``dot(n_prev, n) < normal_threshold`` (both normalised);
* pixels *without geometry* (non-finite depth or normal, or a zero-length normal: sky) accept only taps that
  also had no geometry, with no depth or normal test;
* a non-finite motion vector rejects all four taps (it is never propagated).

When the accepted weight is below ``MIN_ACCEPTED_WEIGHT`` the pixel is **disoccluded**: its history restarts
(length 0, the next output is the current sample). The WGSL twin (``shaders/temporal_reproject.wgsl``) follows
the same rules.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ._finite import finite_pixels
from .bilateral import NORMAL_EPS

__all__ = ["MIN_ACCEPTED_WEIGHT", "unit_normals", "geometry_mask", "reproject"]

#: Below this accepted bilinear weight a pixel counts as disoccluded (SVGF uses the same 0.01).
MIN_ACCEPTED_WEIGHT = 0.01


def unit_normals(normal: Tensor) -> Tensor:
    """Normals divided by ``max(|n|, 1e-6)``; non-finite normals become zero vectors. ``(B, 3, H, W)``."""
    n = torch.where(finite_pixels(normal), normal, 0.0)
    return n * torch.rsqrt((n * n).sum(dim=1, keepdim=True).clamp_min(NORMAL_EPS * NORMAL_EPS))


def geometry_mask(depth: Tensor, unit_normal: Tensor) -> Tensor:
    """``(B, 1, H, W)`` bool: finite depth and a non-zero (normalised) normal."""
    return torch.isfinite(depth) & ((unit_normal * unit_normal).sum(dim=1, keepdim=True) > 0.25)


def reproject(
    slot: Tensor,
    channels: int,
    motion: Tensor,
    depth: Tensor,
    unit_normal: Tensor,
    *,
    depth_threshold: float,
    normal_threshold: float,
    row0: int = 0,
) -> tuple[Tensor, Tensor, Tensor]:
    """Fetches the previous frame's history at ``pixel + motion`` with tested bilinear taps.

    Args:
        slot: the history slot ``(B, C + 5, H, W)``, best in ``channels_last`` memory format (the taps
            are then row gathers; :class:`torch_ssgi.TemporalAccumulation` keeps it in contiguous planes
            for its native kernel and converts it once per frame): the ``C`` values (radiance, and with
            ``moments=True`` its luminance moments; 0 where empty), history length (0 = empty), previous
            depth (NaN = no geometry), previous unit normal.
        channels: ``C``, the values fetched.
        motion: backward motion in pixels ``(B, 2, H, W)``, x then y.
        depth: current linear depth ``(B, 1, H, W)``.
        unit_normal: current normals from :func:`unit_normals` ``(B, 3, H, W)``.
        depth_threshold: relative depth tolerance, > 0.
        normal_threshold: minimum cosine between normals, in [-1, 1].
        row0: ``motion``, ``depth`` and ``unit_normal`` may cover only the rows ``[row0, row0 + h)`` of the
            frame (a row tile); the slot is always the whole previous frame. An int, or a 0-dim tensor
            of the slot's dtype (under ``torch.compile`` one graph then serves every tile).

    Returns:
        ``(history, length, accepted)``: reprojected radiance ``(B, C, H, W)`` (NaN where disoccluded),
        history length ``(B, 1, H, W)`` (0 where disoccluded), accepted weight ``(B, 1, H, W)``.
    """
    B, K, H, W = slot.shape
    h = motion.shape[2]
    C = channels
    dev, dt = slot.device, slot.dtype
    motion = motion.to(dt)
    finite_motion = finite_pixels(motion)
    motion = torch.where(finite_motion, motion, 0.0)
    xs = torch.arange(W, device=dev, dtype=dt).view(1, 1, 1, W)
    ys = (torch.arange(h, device=dev, dtype=dt) + row0).view(1, 1, h, 1)
    # Texel space of the previous frame: centre at +0.5, so the sample point is (x + motion_x).
    u = xs + motion[:, 0:1]
    v = ys + motion[:, 1:2]
    x0, y0 = torch.floor(u), torch.floor(v)
    fx, fy = u - x0, v - y0
    geom = geometry_mask(depth, unit_normal)
    not_geom = ~geom
    d = depth.to(dt)
    depth_tol = depth_threshold * d.abs()
    # Pixel-major rows of the slot (a view when it is channels_last): one row gather fetches a whole tap.
    rows = slot.permute(0, 2, 3, 1).reshape(B * H * W, K)
    batch = (torch.arange(B, device=dev) * (H * W)).view(B, 1, 1, 1)
    acc = None  # radiance and length, weighted
    wsum = None
    for oy in (0, 1):
        for ox in (0, 1):
            tx, ty = x0 + ox, y0 + oy
            w = (fx if ox else 1 - fx) * (fy if oy else 1 - fy)
            inside = (tx >= 0) & (tx <= W - 1) & (ty >= 0) & (ty <= H - 1) & finite_motion
            index = (ty.clamp(0, H - 1) * W + tx.clamp(0, W - 1)).long() + batch
            tap = rows.index_select(0, index.view(-1)).view(B, h, W, K).permute(0, 3, 1, 2)
            prev_vals, prev_len = tap[:, : C + 1], tap[:, C : C + 1]
            prev_d, prev_n = tap[:, C + 1 : C + 2], tap[:, C + 2 :]
            filled = prev_len > 0  # an empty history pixel has length 0 (and radiance 0) in the slot
            prev_geom = prev_d == prev_d  # the slot stores NaN depth for pixels without geometry
            depth_ok = (prev_d - d).abs() <= depth_tol
            normal_ok = (prev_n * unit_normal).sum(dim=1, keepdim=True) >= normal_threshold
            same_surface = (geom & prev_geom & depth_ok & normal_ok) | (not_geom & ~prev_geom)
            w = w * (inside & filled & same_surface)
            acc = w * prev_vals if acc is None else acc.addcmul(w, prev_vals)
            wsum = w if wsum is None else wsum + w
    kept = wsum >= MIN_ACCEPTED_WEIGHT
    mean = acc / torch.where(kept, wsum, 1.0)
    # The taps are channels_last views of the slot; the results go back to the frame's contiguous layout
    # (under torch.compile mixed layouts downstream turn into strided scalar loops).
    history = torch.where(kept, mean[:, :C], torch.nan).contiguous()
    length = torch.where(kept, mean[:, C:], 0.0).contiguous()
    return history, length, wsum
