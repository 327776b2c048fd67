"""The clean (ground-truth) signal: diffuse light reflected once, plus a hemispherical ambient term.

``reflected = albedo * (I * color * max(n.l, 0) / r^2 * visible + ambient * (0.75 + 0.25 n_y))``

for a point light at distance ``r`` in direction ``l``, ``visible`` from a shadow ray. It is view-independent
(Lambertian), so a surface point has the same clean value in every frame: what reprojection tests rely on.
Not a renderer contest: it has depth, normal and shadow edges and smooth regions, which is what a denoiser
test needs.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .description import Light, Primitive, Vec3
from .geometry import occluded

__all__ = ["shade"]

#: Shadow-ray origins are pushed off the surface by this much along the normal.
SHADOW_OFFSET = 1e-3


def shade(
    points: Tensor,
    normals: Tensor,
    albedo: Tensor,
    light: Light,
    ambient: Vec3,
    occluders: tuple[Primitive, ...],
) -> Tensor:
    """Reflected radiance ``(N, 3)`` of surface points.

    Args:
        points: world positions ``(N, 3)``.
        normals: unit world normals ``(N, 3)`` facing the viewer.
        albedo: diffuse albedo ``(N, 3)`` in [0, 1].
        light: the point light.
        ambient: ambient radiance (RGB).
        occluders: primitives that cast shadows.

    Example:
        >>> from torch_ssgi.scenes.description import Light
        >>> p, n = torch.zeros(1, 3), torch.tensor([[0.0, 1.0, 0.0]])
        >>> shade(p, n, torch.ones(1, 3), Light((0, 2, 0), intensity=4.0), (0, 0, 0), ()).tolist()
        [[1.0, 1.0, 1.0]]
    """
    to_light = torch.tensor(light.position, dtype=points.dtype, device=points.device) - points
    dist2 = (to_light * to_light).sum(-1, keepdim=True).clamp_min(1e-12)
    cos = ((normals * to_light).sum(-1, keepdim=True) * dist2.rsqrt()).clamp_min(0.0)
    lit = cos[:, 0] > 0
    visible = torch.ones_like(cos)
    if occluders and bool(lit.any()):
        origins = points[lit] + SHADOW_OFFSET * normals[lit]
        blocked = occluded(occluders, origins, to_light[lit] - SHADOW_OFFSET * normals[lit])
        visible[lit] = (~blocked).to(points.dtype)[:, None]
    color = torch.tensor(light.color, dtype=points.dtype, device=points.device) * light.intensity
    direct = color * cos * visible / dist2
    amb = torch.tensor(ambient, dtype=points.dtype, device=points.device) * (0.75 + 0.25 * normals[:, 1:2])
    return albedo * (direct + amb)
