"""A :class:`~torch_ssgi.scenes.Scene` as Mitsuba 3 plugin dicts: shapes, emitters, sensors, integrators.

Translation (what the simulator approximates, the path tracer computes):

- planes become two-sided rectangles reaching :data:`PLANE_HALF_EXTENT` scene units from their point each
  way (the simulator's are infinite), spanned by :func:`~torch_ssgi.scenes.geometry.plane_frame`; boxes
  ``cube`` shapes (turned about +y as the simulator turns them), spheres ``sphere``;
- every surface is two-sided: ``diffuse`` of the object's albedo, or for ``material = "plastic"`` a
  ``roughplastic`` (GGX, alpha ``roughness``) over that albedo, which the simulator shades as diffuse;
  a checkered plane's albedo is a ``checkerboard`` texture with the simulator's squares;
- emission becomes an ``area`` emitter of that radiance (scaled by the ``hdr`` effect's factor when present;
  it then also lights the scene);
- the point light becomes a small spherical area light (radius :data:`LIGHT_RADIUS`) of the same radiant
  intensity; the simulator folds the diffuse BRDF's ``1 / pi`` into its light, so the intensity in
  Mitsuba's units is ``pi * intensity`` and the sphere's radiance ``intensity / LIGHT_RADIUS^2``. A light
  with ``proxy_for`` stands in for an emitter's direct light and is left out: the emitter lights the scene;
- the simulator's ``ambient`` term has no counterpart: the path tracer computes the indirect light;
- the ``sky`` effect becomes an environment map with the sky's horizon-to-zenith gradient (which, unlike
  the simulator's sky, also lights the scene);
- ``thin`` wires become cylinders whose radius is half a pixel's footprint at the wire's middle in the
  first frame (about one pixel wide there, thinner or wider elsewhere, unlike the simulator's exactly
  one-pixel lines); they cast shadows, which the simulator's do not.

Pixel and camera conventions are the simulator's (:mod:`torch_ssgi.scenes.camera`): a perspective sensor
with the vertical field of view ``fov_y``, looking from ``position`` at ``look_at``; pixel ``(x, y)`` has its
centre at ``(x + 0.5, y + 0.5)``, row 0 at the top.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from ..scenes import hdr as hdr_effect
from ..scenes import sky as sky_effect
from ..scenes.camera import frame_camera
from ..scenes.description import Box, Plane, Scene, Sphere, Vec3
from ..scenes.geometry import plane_frame
from ._mitsuba import load_mitsuba

__all__ = [
    "LIGHT_RADIUS",
    "MAX_DEPTH",
    "PLANE_HALF_EXTENT",
    "aov_integrator",
    "gbuffer_sensor",
    "path_integrator",
    "radiance_sensor",
    "scene_dict",
    "settings",
    "wire_radii",
]

#: Radius (scene units) of the spherical area light a point light becomes.
LIGHT_RADIUS = 0.05
#: Half the side of the square a plane becomes (far enough that its edge is below a pixel at the horizon).
PLANE_HALF_EXTENT = 1000.0
#: Longest light path of the path tracer, in Mitsuba's counting (1 = emitters seen directly, 2 = direct
#: light, ...): 6 keeps 4 indirect bounces; Russian roulette starts at depth :data:`RR_DEPTH`.
MAX_DEPTH = 6
RR_DEPTH = 5
#: Bumped whenever the translation changes in a way the settings below do not show (part of cache keys).
TRANSLATION_VERSION = 1
#: Sky environment map resolution (rows span the polar angle; the gradient depends on it only).
SKY_MAP_SIZE = (128, 8)
NEAR_CLIP, FAR_CLIP = 1e-3, 1e5


def settings() -> dict[str, Any]:
    """Everything of the translation that changes a render, for cache keys."""
    return {
        "version": TRANSLATION_VERSION,
        "max_depth": MAX_DEPTH,
        "rr_depth": RR_DEPTH,
        "light_radius": LIGHT_RADIUS,
        "plane_half_extent": PLANE_HALF_EXTENT,
        "sky_map": list(SKY_MAP_SIZE),
        "clip": [NEAR_CLIP, FAR_CLIP],
    }


def _rgb(value: Vec3 | tuple[float, ...]) -> dict[str, Any]:
    return {"type": "rgb", "value": [float(c) for c in value]}


def _diffuse(albedo: Vec3) -> dict[str, Any]:
    return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": _rgb(albedo)}}


def _half_extent(p: Plane) -> float:
    """:data:`PLANE_HALF_EXTENT`, rounded up to an even number of checker squares (so the texture's
    ``uv`` parity is the simulator's ``floor(u / size) + floor(v / size)`` parity)."""
    if p.checker_size <= 0:
        return PLANE_HALF_EXTENT
    period = 2 * p.checker_size
    return period * math.ceil(PLANE_HALF_EXTENT / period)


def _reflectance(mi, obj) -> dict[str, Any]:
    if isinstance(obj, Plane) and obj.checker_size > 0:
        squares = _half_extent(obj) / obj.checker_size
        return {
            "type": "checkerboard",
            "color0": _rgb(obj.albedo),
            "color1": _rgb(obj.checker_albedo),
            "to_uv": mi.ScalarTransform4f().scale([squares, squares, 1.0]),
        }
    return _rgb(obj.albedo)


def _bsdf(mi, obj) -> dict[str, Any]:
    """Two-sided (the simulator's surfaces are solid from both sides) diffuse or rough plastic."""
    reflectance = _reflectance(mi, obj)
    if obj.material == "plastic":
        inner = {
            "type": "roughplastic",
            "distribution": "ggx",
            "alpha": float(obj.roughness),
            "diffuse_reflectance": reflectance,
        }
    else:
        inner = {"type": "diffuse", "reflectance": reflectance}
    return {"type": "twosided", "bsdf": inner}


def _plane(mi, p: Plane) -> dict[str, Any]:
    t, b = (np.asarray(v) for v in plane_frame(p.normal))
    extent = _half_extent(p)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = t * extent, b * extent, p.normal, p.point
    return {"type": "rectangle", "to_world": mi.ScalarTransform4f(m.tolist())}


def _box(mi, bx: Box) -> dict[str, Any]:
    T = mi.ScalarTransform4f
    # The simulator turns boxes by -rotation_y in the right-handed sense (local = world @ R_y(angle)).
    to_world = (
        T()
        .translate([float(c) for c in bx.center])
        .rotate([0.0, 1.0, 0.0], -bx.rotation_y)
        .scale([float(s) / 2 for s in bx.size])
    )
    return {"type": "cube", "to_world": to_world}


def _sphere(mi, s: Sphere) -> dict[str, Any]:
    return {"type": "sphere", "center": [float(c) for c in s.center], "radius": float(s.radius)}


_SHAPES = {Plane: _plane, Box: _box, Sphere: _sphere}


def _sky_bitmap(mi, scene: Scene):
    """The sky gradient as a latitude-longitude map (+y up): rows from the zenith down to the nadir."""
    rows, cols = SKY_MAP_SIZE
    theta = (np.arange(rows) + 0.5) / rows * math.pi
    directions = torch.tensor(np.stack([np.sin(theta), np.cos(theta), np.zeros(rows)], -1))
    radiance = sky_effect.sky_radiance(directions, scene.effects.sky).numpy()  # (rows, 3)
    image = np.repeat(radiance[:, None, :], cols, axis=1).astype(np.float32)
    return mi.Bitmap(image)


def wire_radii(scene: Scene) -> list[float]:
    """Radius of each ``thin`` wire's cylinder: half a pixel's footprint at its middle in the first frame."""
    if scene.effects.thin is None:
        return []
    cam = frame_camera(scene.camera, 0, scene.frames, scene.width, scene.height, dtype=torch.float64)
    radii = []
    for wire in scene.effects.thin.wires:
        middle = [[(a + b) / 2 for a, b in zip(wire.start, wire.end, strict=True)]]
        z = float(cam.to_view(torch.tensor(middle, dtype=torch.float64))[0, 2].abs().clamp_min(1e-3))
        radii.append(0.5 * z / float(cam.K[0, 1, 1]))
    return radii


def scene_dict(scene: Scene) -> dict[str, Any]:
    """The Mitsuba scene dict (shapes and emitters; no sensor or integrator) of ``scene``.

    Example:
        >>> from torch_ssgi.scenes import builtin_scene
        >>> d = scene_dict(builtin_scene("cornell"))
        >>> d["object_5"]["emitter"]["type"], d["light"]["type"]
        ('area', 'sphere')
    """
    mi, _ = load_mitsuba()
    fx = scene.effects
    scale = hdr_effect.emission_scale(fx.hdr, scene.max_emission) if fx.hdr is not None else 1.0
    out: dict[str, Any] = {"type": "scene"}
    for i, obj in enumerate(scene.objects):
        shape = _SHAPES[type(obj)](mi, obj)
        shape["bsdf"] = _bsdf(mi, obj)
        if max(obj.emission) > 0:
            shape["emitter"] = {"type": "area", "radiance": _rgb(tuple(c * scale for c in obj.emission))}
        out[f"object_{i}"] = shape
    light = scene.light
    if not light.proxy_for and light.intensity > 0 and max(light.color) > 0:
        radiance = tuple(c * light.intensity / LIGHT_RADIUS**2 for c in light.color)
        out["light"] = {
            "type": "sphere",
            "center": [float(c) for c in light.position],
            "radius": LIGHT_RADIUS,
            "bsdf": _diffuse((0.0, 0.0, 0.0)),
            "emitter": {"type": "area", "radiance": _rgb(radiance)},
        }
    if fx.sky is not None:
        out["sky"] = {"type": "envmap", "bitmap": _sky_bitmap(mi, scene)}
    if fx.thin is not None:
        for i, (wire, radius) in enumerate(zip(fx.thin.wires, wire_radii(scene), strict=True)):
            out[f"wire_{i}"] = {
                "type": "cylinder",
                "p0": [float(c) for c in wire.start],
                "p1": [float(c) for c in wire.end],
                "radius": radius,
                "bsdf": _diffuse(wire.albedo),
            }
    return out


def _sensor(mi, scene: Scene, frame: int, sampler: dict[str, Any]):
    position, look_at = scene.camera.view_at(frame, scene.frames)
    to_world = mi.ScalarTransform4f().look_at(
        origin=[float(c) for c in position],
        target=[float(c) for c in look_at],
        up=[float(c) for c in scene.camera.up],
    )
    return mi.load_dict(
        {
            "type": "perspective",
            "fov": float(scene.camera.fov_y),
            "fov_axis": "y",
            "near_clip": NEAR_CLIP,
            "far_clip": FAR_CLIP,
            "to_world": to_world,
            "sampler": sampler,
            "film": {
                "type": "hdrfilm",
                "width": scene.width,
                "height": scene.height,
                "rfilter": {"type": "box"},
                "pixel_format": "rgb",
                "sample_border": False,
            },
        }
    )


def radiance_sensor(scene: Scene, frame: int):
    """The frame's sensor for the path tracer: jittered (``independent``) samples, box filter radius 0.5."""
    mi, _ = load_mitsuba()
    return _sensor(mi, scene, frame, {"type": "independent", "sample_count": 1})


def gbuffer_sensor(scene: Scene, frame: int):
    """The frame's sensor for the G-buffer: one sample at each pixel centre (``stratified``, no jitter)."""
    mi, _ = load_mitsuba()
    return _sensor(mi, scene, frame, {"type": "stratified", "sample_count": 1, "jitter": False})


def path_integrator(max_depth: int = MAX_DEPTH):
    """Mitsuba's ``path`` integrator, emitters visible; ``max_depth=1`` keeps only the emitted light that
    camera rays hit (with the same seed and spp, the same samples as the full render's)."""
    mi, _ = load_mitsuba()
    return mi.load_dict(
        {"type": "path", "max_depth": max_depth, "rr_depth": RR_DEPTH, "hide_emitters": False}
    )


#: The G-buffer AOVs rendered, in channel order: world position (3), shading normal (3), albedo (3).
GBUFFER_AOVS = "pos:position,nrm:sh_normal,alb:albedo"


def aov_integrator(aovs: str = GBUFFER_AOVS):
    """Mitsuba's ``aov`` integrator for ``aovs`` (``name:type`` pairs)."""
    mi, _ = load_mitsuba()
    return mi.load_dict({"type": "aov", "aovs": aovs})
