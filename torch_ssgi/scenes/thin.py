"""The ``thin`` effect: wires drawn exactly one pixel wide into the G-buffer, with a depth test.

Each wire (a world-space segment) is projected with the frame's camera and walked along its major screen axis:
one pixel per row (mostly vertical wires) or per column (mostly horizontal ones), the pixel whose centre is
nearest the projected line. Its depth is interpolated perspective-correctly (``1 / z`` is linear on screen),
its normal is the wire's cylinder normal facing the camera, and it is shaded like any surface. So the wire is
one pixel wide at every distance, the hardest case for a 5x5 window; its depth is consistent with the camera,
so motion vectors and reprojection treat it as ordinary geometry. Wires cast no shadows.
"""

from __future__ import annotations

import torch
from kornia.geometry.camera.perspective import project_points, unproject_points
from torch import Tensor

from .camera import FrameCamera
from .description import ThinEffect

__all__ = ["rasterize_wires"]

#: Wire parts closer to the camera than this view depth are clipped.
NEAR = 1e-3


def _clip_to_near(a: Tensor, b: Tensor) -> tuple[Tensor, Tensor] | None:
    za, zb = float(a[2]), float(b[2])
    if za < NEAR and zb < NEAR:
        return None
    if za < NEAR:
        a = a + (b - a) * ((NEAR - za) / (zb - za))
    elif zb < NEAR:
        b = b + (a - b) * ((NEAR - zb) / (za - zb))
    return a, b


def _wire_pixels(a: Tensor, b: Tensor, cam: FrameCamera) -> tuple[Tensor, Tensor, Tensor]:
    """Pixel columns, rows (long) and view depths of the one-pixel-wide line from view point a to b."""
    uv = project_points(torch.stack([a, b])[None], cam.K)[0]
    (u0, v0), (u1, v1) = uv[0], uv[1]
    du, dv = u1 - u0, v1 - v0
    vertical = bool(dv.abs() >= du.abs())
    lo, hi, start, delta, size = (
        (torch.minimum(v0, v1), torch.maximum(v0, v1), v0, dv, cam.height)
        if vertical
        else (torch.minimum(u0, u1), torch.maximum(u0, u1), u0, du, cam.width)
    )
    first, last = max(int(torch.ceil(lo)), 0), min(int(torch.floor(hi)), size - 1)
    if last < first or float(delta.abs()) < 1e-9:
        empty = torch.zeros(0, dtype=torch.long, device=a.device)
        return empty, empty, torch.zeros(0, dtype=a.dtype, device=a.device)
    major = torch.arange(first, last + 1, device=a.device, dtype=a.dtype)
    s = (major - start) / delta
    minor = torch.round(u0 + s * du) if vertical else torch.round(v0 + s * dv)
    inv_z = (1 - s) / a[2] + s / b[2]
    xs, ys = (minor, major) if vertical else (major, minor)
    inside = (xs >= 0) & (xs < cam.width) & (ys >= 0) & (ys < cam.height)
    return xs[inside].long(), ys[inside].long(), 1.0 / inv_z[inside]


def rasterize_wires(
    config: ThinEffect,
    cam: FrameCamera,
    depth: Tensor,
    normal: Tensor,
    albedo: Tensor,
    emission: Tensor,
    hit: Tensor,
) -> int:
    """Draws the wires into the flat G-buffer in place; returns how many pixels they cover.

    Args:
        config: the thin effect.
        cam: the frame's camera.
        depth: view depth ``(H * W,)`` (inf = no geometry so far); normal, albedo, emission ``(H * W, 3)``
            (world-space normals); hit ``(H * W,)`` bool. All updated where a wire is in front.

    Example:
        >>> from torch_ssgi.scenes.description import Camera, ThinEffect, Wire
        >>> from torch_ssgi.scenes.camera import frame_camera
        >>> cam = frame_camera(Camera((0, 0, 5), (0, 0, 0)), 0, 1, 40, 30)
        >>> d, h = torch.full((1200,), float("inf")), torch.zeros(1200, dtype=torch.bool)
        >>> n, al, em = (torch.zeros(1200, 3) for _ in range(3))
        >>> rasterize_wires(ThinEffect((Wire((0, -9, 0), (0, 9, 0)),)), cam, d, n, al, em, h)  # one per row
        30
    """
    rotation = cam.world_from_view[0, :3, :3]
    covered = 0
    for wire in config.wires:
        ends = cam.to_view(torch.tensor([wire.start, wire.end], dtype=depth.dtype, device=depth.device))
        clipped = _clip_to_near(ends[0], ends[1])
        if clipped is None:
            continue
        xs, ys, z = _wire_pixels(*clipped, cam)
        idx = ys * cam.width + xs
        front = z < depth[idx]
        idx, xs, ys, z = idx[front], xs[front], ys[front], z[front]
        if idx.numel() == 0:
            continue
        pixels = torch.stack([xs, ys], -1).to(depth.dtype)[None]
        points = unproject_points(pixels, z[None, :, None], cam.K)[0]
        axis = clipped[1] - clipped[0]
        axis = axis / axis.norm()
        to_cam = -points
        n_view = to_cam - (to_cam @ axis)[:, None] * axis
        n_view = n_view / n_view.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        depth[idx] = z
        normal[idx] = n_view @ rotation.T
        albedo[idx] = torch.tensor(wire.albedo, dtype=depth.dtype, device=depth.device)
        emission[idx] = 0.0
        hit[idx] = True
        covered += int(idx.numel())
    return covered
