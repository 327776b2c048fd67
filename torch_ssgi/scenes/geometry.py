"""Ray casting against analytic primitives, vectorised over all rays (no per-pixel Python loops).

Rays are ``origin + t * direction`` with ``origins`` ``(N, 3)`` or ``(1, 3)`` and ``directions`` ``(N, 3)``
(not necessarily unit length). Every intersection returns ``t`` ``(N,)`` (``+inf`` on a miss, only hits with
``t > t_min`` count) and the unit surface normal ``(N, 3)`` at the hit, facing against the ray.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from .description import Box, Plane, Primitive, Sphere

__all__ = ["SurfaceHits", "checker_albedo", "closest_hits", "intersect", "occluded", "plane_frame"]

#: Hits closer than this (scene units along a view-z-scaled ray) are ignored: avoids self-intersection.
T_MIN = 1e-4


def _vec(v, like: Tensor) -> Tensor:
    return torch.tensor(v, dtype=like.dtype, device=like.device)


def _facing(normal: Tensor, directions: Tensor) -> Tensor:
    flip = (normal * directions).sum(-1, keepdim=True) > 0
    return torch.where(flip, -normal, normal)


def _plane(p: Plane, origins: Tensor, directions: Tensor, t_min: float) -> tuple[Tensor, Tensor]:
    n = _vec(p.normal, directions)
    denom = directions @ n
    dist = (_vec(p.point, directions) - origins) @ n
    safe = torch.where(denom.abs() > 1e-12, denom, torch.ones_like(denom))
    t = torch.where((denom.abs() > 1e-12), dist / safe, torch.full_like(denom, math.inf))
    t = torch.where(t > t_min, t, math.inf)
    return t, _facing(n.expand_as(directions), directions)


def _sphere(s: Sphere, origins: Tensor, directions: Tensor, t_min: float) -> tuple[Tensor, Tensor]:
    c = _vec(s.center, directions)
    oc = origins - c
    a = (directions * directions).sum(-1)
    b = (oc * directions).sum(-1)
    cc = (oc * oc).sum(-1) - s.radius * s.radius
    disc = b * b - a * cc
    root = disc.clamp_min(0).sqrt()
    t0, t1 = (-b - root) / a, (-b + root) / a
    t = torch.where(t0 > t_min, t0, torch.where(t1 > t_min, t1, math.inf))
    t = torch.where(disc >= 0, t, math.inf)
    point = origins + torch.nan_to_num(t, posinf=0.0)[:, None] * directions
    return t, _facing((point - c) / s.radius, directions)


def _box(bx: Box, origins: Tensor, directions: Tensor, t_min: float) -> tuple[Tensor, Tensor]:
    angle = math.radians(bx.rotation_y)
    cos, sin = math.cos(angle), math.sin(angle)
    # local_from_world rotation about +y (row-vector form: local = world @ R).
    R = _vec([[cos, 0.0, -sin], [0.0, 1.0, 0.0], [sin, 0.0, cos]], directions)
    o = (origins - _vec(bx.center, directions)) @ R
    d = directions @ R
    d = torch.where(d.abs() < 1e-12, torch.full_like(d, 1e-12), d)
    half = _vec(bx.size, directions) / 2
    t_a, t_b = (-half - o) / d, (half - o) / d
    t_near = torch.minimum(t_a, t_b).amax(-1)
    t_far = torch.maximum(t_a, t_b).amin(-1)
    t = torch.where(t_near > t_min, t_near, t_far)
    t = torch.where((t_near <= t_far) & (t > t_min), t, math.inf)
    local = o + torch.nan_to_num(t, posinf=0.0)[:, None] * d
    axis = (local.abs() / half).argmax(-1, keepdim=True)
    n_local = torch.zeros_like(local).scatter_(-1, axis, torch.sign(local.gather(-1, axis)))
    return t, _facing(n_local @ R.T, directions)


_INTERSECT = {Plane: _plane, Sphere: _sphere, Box: _box}


def intersect(primitive: Primitive, origins: Tensor, directions: Tensor, t_min: float = T_MIN):
    """Nearest hit of each ray with one primitive: ``(t (N,), normal (N, 3))``, ``t = inf`` on a miss.

    Example:
        >>> from torch_ssgi.scenes.description import Sphere
        >>> t, n = intersect(Sphere((0, 0, 0), 1.0), torch.tensor([[0., 0, 5]]), torch.tensor([[0., 0, -1]]))
        >>> t.item(), n[0].tolist()
        (4.0, [0.0, 0.0, 1.0])
    """
    return _INTERSECT[type(primitive)](primitive, origins, directions, t_min)


def plane_frame(normal) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Unit ``(tangent, bitangent)`` spanning a plane of unit ``normal``: a fixed function of the normal
    (``tangent = normalize(helper x normal)``, ``bitangent = normal x tangent``, ``helper`` +y, or +z for
    normals within ~25 degrees of +-y), shared by the simulator and the renderer so textures agree.

    Example:
        >>> tangent, bitangent = plane_frame((0.0, 1.0, 0.0))  # a floor: u along -x, v along +z
        >>> tangent, tuple(c + 0.0 for c in bitangent)
        ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    """
    n = [float(c) for c in normal]
    h = (0.0, 0.0, 1.0) if abs(n[1]) > 0.9 else (0.0, 1.0, 0.0)

    def cross(a, b):
        return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])

    t = cross(h, n)
    length = math.sqrt(sum(c * c for c in t))
    t = tuple(c / length for c in t)
    return t, cross(n, t)  # type: ignore[return-value]


def checker_albedo(plane: Plane, points: Tensor) -> Tensor:
    """Albedo ``(N, 3)`` of a checkered plane at world ``points`` ``(N, 3)`` (see :class:`Plane`)."""
    t, b = plane_frame(plane.normal)
    local = points - _vec(plane.point, points)
    u, v = local @ _vec(t, points), local @ _vec(b, points)
    odd = (torch.floor(u / plane.checker_size) + torch.floor(v / plane.checker_size)).remainder(2) > 0.5
    return torch.where(odd[:, None], _vec(plane.checker_albedo, points), _vec(plane.albedo, points))


@dataclass
class SurfaceHits:
    """What each ray hit first: ``t`` ``(N,)`` (inf = miss), ``normal`` ``(N, 3)``, ``albedo`` and
    ``emission`` ``(N, 3)`` (0 on a miss), ``hit`` ``(N,)`` bool."""

    t: Tensor
    normal: Tensor
    albedo: Tensor
    emission: Tensor
    hit: Tensor


def closest_hits(primitives: tuple[Primitive, ...], origins: Tensor, directions: Tensor) -> SurfaceHits:
    """The first primitive along each ray, with its normal, albedo and emission."""
    N = directions.shape[0]
    best_t = torch.full((N,), math.inf, dtype=directions.dtype, device=directions.device)
    normal = torch.zeros_like(directions)
    albedo = torch.zeros_like(directions)
    emission = torch.zeros_like(directions)
    for prim in primitives:
        t, n = intersect(prim, origins, directions)
        closer = (t < best_t)[:, None]
        best_t = torch.minimum(best_t, t)
        normal = torch.where(closer, n, normal)
        if isinstance(prim, Plane) and prim.checker_size > 0:
            points = origins + torch.nan_to_num(t, posinf=0.0)[:, None] * directions
            prim_albedo = checker_albedo(prim, points)
        else:
            prim_albedo = _vec(prim.albedo, directions)
        albedo = torch.where(closer, prim_albedo, albedo)
        emission = torch.where(closer, _vec(prim.emission, directions), emission)
    return SurfaceHits(best_t, normal, albedo, emission, torch.isfinite(best_t))


def occluded(primitives: tuple[Primitive, ...], points: Tensor, to_light: Tensor) -> Tensor:
    """``(N,)`` bool: something lies strictly between ``points`` and ``points + to_light`` (shadow rays)."""
    blocked = torch.zeros(points.shape[0], dtype=torch.bool, device=points.device)
    for prim in primitives:
        t, _ = intersect(prim, points, to_light)
        blocked |= t < 1.0 - 1e-4
    return blocked
