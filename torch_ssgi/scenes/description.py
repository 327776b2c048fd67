"""Declarative scene description: geometry, light, camera, and the effects to simulate.

Every dataclass validates itself on construction (also through :func:`dataclasses.replace`), so a scene built
in Python gets the same checks as one loaded from TOML or JSON. Errors are :class:`SceneError` with one line
naming the field, what it got and what it expected.

Conventions: world space is right-handed with +y up; lengths are in scene units; colours are linear RGB.
The camera looks from ``position`` towards ``look_at``; its view space is OpenCV's (x right, y down, z
forward), so the linear view depth of a point is its view-space z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Literal

from . import _fields as f
from ._prefix import field_prefix
from .errors import SceneError

__all__ = [
    "Box",
    "Camera",
    "Effects",
    "EFFECT_NAMES",
    "FLOAT16_MAX",
    "HdrEffect",
    "Keyframe",
    "MATERIALS",
    "Light",
    "MotionEffect",
    "NoiseEffect",
    "Plane",
    "Primitive",
    "Scene",
    "SkyEffect",
    "Sphere",
    "ThinEffect",
    "Wire",
]

Vec3 = tuple[float, float, float]
#: Largest finite float16 value; radiance above it needs the ``hdr`` effect.
FLOAT16_MAX = 65504.0
#: Image sides (pixels) a scene may ask for.
MIN_SIDE, MAX_SIDE = 8, 8192
MAX_FRAMES = 10_000
MAX_SPP = 4096
GREY: Vec3 = (0.75, 0.75, 0.75)
BLACK: Vec3 = (0.0, 0.0, 0.0)
#: Surface materials: ``diffuse`` (Lambertian ``albedo``) or ``plastic`` (``albedo`` under a glossy GGX
#: coating of ``roughness`` alpha). The simulator shades both as diffuse (it has no view-dependent light);
#: :mod:`torch_ssgi.render` renders the coating (Mitsuba's ``roughplastic``).
MATERIALS = ("diffuse", "plastic")
Material = Literal["diffuse", "plastic"]


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


# --- geometry ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Plane:
    """An infinite plane through ``point`` with ``normal`` (both sides are solid; the hit faces the ray).

    ``checker_size > 0`` textures it with a checkerboard of squares that size: ``albedo`` where
    ``floor(u / size) + floor(v / size)`` is even and ``checker_albedo`` where odd, ``u, v`` the hit's
    coordinates from ``point`` along the plane's tangent frame
    (:func:`torch_ssgi.scenes.geometry.plane_frame`).

    Example:
        >>> Plane(point=(0, 0, 0), normal=(0, 2, 0)).normal
        (0.0, 1.0, 0.0)
    """

    point: Vec3
    normal: Vec3
    albedo: Vec3 = GREY
    emission: Vec3 = BLACK
    name: str = ""
    material: Material = "diffuse"
    roughness: float = 0.1
    checker_size: float = 0.0
    checker_albedo: Vec3 = BLACK

    def __post_init__(self) -> None:
        _set(self, "point", f.vec3("point", self.point))
        n = f.non_zero("normal", f.vec3("normal", self.normal))
        length = math.sqrt(sum(c * c for c in n))
        _set(self, "normal", tuple(c / length for c in n))
        _set(self, "checker_size", f.real("checker_size", self.checker_size, low=0.0, high=1e3))
        _set(self, "checker_albedo", f.vec3("checker_albedo", self.checker_albedo, low=0.0, high=1.0))
        _check_surface(self)


@dataclass(frozen=True)
class Box:
    """A box of full extents ``size`` centred at ``center``, turned by ``rotation_y`` degrees about +y.

    Example:
        >>> Box(center=(0, 0.5, 0), size=(1, 1, 1), rotation_y=15).size
        (1.0, 1.0, 1.0)
    """

    center: Vec3
    size: Vec3
    albedo: Vec3 = GREY
    rotation_y: float = 0.0
    emission: Vec3 = BLACK
    name: str = ""
    material: Material = "diffuse"
    roughness: float = 0.1

    def __post_init__(self) -> None:
        _set(self, "center", f.vec3("center", self.center))
        size = f.vec3("size", self.size, low=0.0)
        if min(size) <= 0:
            raise SceneError(f"size: expected 3 numbers > 0, got {list(size)}")
        _set(self, "size", size)
        _set(self, "rotation_y", f.real("rotation_y", self.rotation_y, low=-360.0, high=360.0))
        _check_surface(self)


@dataclass(frozen=True)
class Sphere:
    """A sphere of ``radius`` at ``center``.

    Example:
        >>> Sphere(center=(0, 1, 0), radius=0.5).radius
        0.5
    """

    center: Vec3
    radius: float
    albedo: Vec3 = GREY
    emission: Vec3 = BLACK
    name: str = ""
    material: Material = "diffuse"
    roughness: float = 0.1

    def __post_init__(self) -> None:
        _set(self, "center", f.vec3("center", self.center))
        _set(self, "radius", f.real("radius", self.radius, low=0.0, low_open=True))
        _check_surface(self)


Primitive = Plane | Box | Sphere
PRIMITIVE_TYPES: dict[str, type] = {"plane": Plane, "box": Box, "sphere": Sphere}


def _check_surface(obj: Plane | Box | Sphere) -> None:
    _set(obj, "albedo", f.vec3("albedo", obj.albedo, low=0.0, high=1.0))
    _set(obj, "emission", f.vec3("emission", obj.emission, low=0.0))
    _set(obj, "name", f.text("name", obj.name))
    f.choice("material", obj.material, MATERIALS)
    _set(obj, "roughness", f.real("roughness", obj.roughness, low=0.01, high=1.0))


@dataclass(frozen=True)
class Light:
    """A point light: radiant intensity ``intensity * color``, falling off as 1 / distance^2.

    ``proxy_for`` names an emitting object whose direct light this point light stands in for (the simulator
    does not light the scene with emitters). A path tracer lights the scene with that emitter itself, so
    :mod:`torch_ssgi.render` leaves such a light out; without ``proxy_for`` it becomes a small spherical
    area light of the same intensity.

    Example:
        >>> Light(position=(0, 2, 0), intensity=3.0).color
        (1.0, 1.0, 1.0)
    """

    position: Vec3
    intensity: float = 1.0
    color: Vec3 = (1.0, 1.0, 1.0)
    proxy_for: str = ""

    def __post_init__(self) -> None:
        _set(self, "position", f.vec3("position", self.position))
        _set(self, "intensity", f.real("intensity", self.intensity, low=0.0))
        _set(self, "color", f.vec3("color", self.color, low=0.0))
        _set(self, "proxy_for", f.text("proxy_for", self.proxy_for))


# --- camera ------------------------------------------------------------------------------------------


def _check_view(position: Vec3, look_at: Vec3, up: Vec3) -> None:
    forward = tuple(b - a for a, b in zip(position, look_at, strict=False))
    norm = math.sqrt(sum(c * c for c in forward))
    if norm < 1e-9:
        raise SceneError(f"look_at: expected a point different from position, got {list(look_at)}")
    up_norm = math.sqrt(sum(c * c for c in up))
    cross = (
        forward[1] * up[2] - forward[2] * up[1],
        forward[2] * up[0] - forward[0] * up[2],
        forward[0] * up[1] - forward[1] * up[0],
    )
    if math.sqrt(sum(c * c for c in cross)) < 1e-6 * norm * up_norm:
        raise SceneError(
            f"look_at: expected a view direction not parallel to up {list(up)}, got {list(look_at)}"
        )


@dataclass(frozen=True)
class Keyframe:
    """One point of a camera path: where the camera is and what it looks at."""

    position: Vec3
    look_at: Vec3

    def __post_init__(self) -> None:
        _set(self, "position", f.vec3("position", self.position))
        _set(self, "look_at", f.vec3("look_at", self.look_at))


@dataclass(frozen=True)
class Camera:
    """A pinhole camera, static or moving along ``path``.

    Args:
        position, look_at, up: the (first) view; ``up`` need not be orthogonal to the view direction.
        fov_y: vertical field of view in degrees, in (0, 170).
        path: keyframes the camera moves through, spread evenly over the scene's frames (linear
            interpolation of position and look_at). Empty for a static camera. A path needs the ``motion``
            effect, and the ``motion`` effect needs a path of at least 2 keyframes.

    Example:
        >>> Camera(position=(0, 1, 3), look_at=(0, 1, 0)).is_moving
        False
    """

    position: Vec3
    look_at: Vec3
    up: Vec3 = (0.0, 1.0, 0.0)
    fov_y: float = 40.0
    path: tuple[Keyframe, ...] = ()

    def __post_init__(self) -> None:
        _set(self, "position", f.vec3("position", self.position))
        _set(self, "look_at", f.vec3("look_at", self.look_at))
        _set(self, "up", f.non_zero("up", f.vec3("up", self.up)))
        _set(self, "fov_y", f.real("fov_y", self.fov_y, low=0.0, high=170.0, low_open=True))
        path = tuple(self.path)
        for i, key in enumerate(path):
            if not isinstance(key, Keyframe):
                raise SceneError(f"path[{i}]: expected a Keyframe, got {type(key).__name__}")
            with field_prefix(f"path[{i}]"):
                _check_view(key.position, key.look_at, self.up)
        if len(path) == 1:
            raise SceneError("path: expected no keyframes (static) or at least 2, got 1")
        _set(self, "path", path)
        _check_view(self.position, self.look_at, self.up)

    @property
    def is_moving(self) -> bool:
        return len(self.path) >= 2

    def view_at(self, frame: int, frames: int) -> tuple[Vec3, Vec3]:
        """``(position, look_at)`` at ``frame`` of ``frames`` (the static view when there is no path).

        Example:
            >>> cam = Camera((0, 1, 3), (0, 1, 0), path=(Keyframe((0, 1, 3), (0, 1, 0)),
            ...                                        Keyframe((2, 1, 3), (0, 1, 0))))
            >>> cam.view_at(1, 3)[0]
            (1.0, 1.0, 3.0)
        """
        if not self.is_moving:
            return self.position, self.look_at
        s = 0.0 if frames <= 1 else frame / (frames - 1) * (len(self.path) - 1)
        i = min(int(s), len(self.path) - 2)
        t = s - i
        a, b = self.path[i], self.path[i + 1]

        def lerp(p: Vec3, q: Vec3) -> Vec3:
            return tuple(x + t * (y - x) for x, y in zip(p, q, strict=False))  # type: ignore[return-value]

        return lerp(a.position, b.position), lerp(a.look_at, b.look_at)


# --- effects -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NoiseEffect:
    """Monte-Carlo-like noise on the reflected light, as if estimated with ``spp`` samples per pixel.

    Each sample is ``clean * X`` with ``E[X] = 1``: an exponential variate (variance 1) scaled by
    ``1 - firefly_energy``, plus, with probability ``firefly_probability``, a spike of
    ``firefly_energy / firefly_probability`` (a firefly). The pixel is the mean of ``spp`` samples, so the
    estimate is unbiased and its variance falls as ``1 / spp``; pixels are independent; the three colour
    channels share each sample (one light path carries all of RGB). Seeded per frame from ``seed``.

    Example:
        >>> NoiseEffect(spp=8).variance_factor
        0.125
    """

    spp: int = 4
    seed: int = 0
    firefly_probability: float = 0.0
    firefly_energy: float = 0.25

    def __post_init__(self) -> None:
        _set(self, "spp", f.integer("spp", self.spp, low=1, high=MAX_SPP))
        _set(self, "seed", f.integer("seed", self.seed, low=0, high=2**62))
        _set(
            self,
            "firefly_probability",
            f.real("firefly_probability", self.firefly_probability, low=0.0, high=0.5),
        )
        _set(
            self,
            "firefly_energy",
            f.real("firefly_energy", self.firefly_energy, low=0.0, high=1.0, low_open=True, high_open=True),
        )

    @property
    def has_fireflies(self) -> bool:
        return self.firefly_probability > 0

    @property
    def variance_factor(self) -> float:
        """``Var[pixel] / clean^2``: ``((1 - e)^2 + e^2 (1 - p) / p) / spp`` (``1 / spp`` sans fireflies)."""
        p, e = self.firefly_probability, self.firefly_energy
        per_sample = 1.0 if p == 0 else (1 - e) ** 2 + e * e * (1 - p) / p
        return per_sample / self.spp


@dataclass(frozen=True)
class MotionEffect:
    """Backward motion vectors and a disocclusion mask for a moving camera (the scene's geometry is static).

    ``motion`` holds, per pixel, ``prev_pixel - pixel`` in pixels (x then y), with pixel centres at
    ``+0.5``; ``valid`` is False where the surface was not visible in the previous frame: off screen,
    hidden behind something else (its previous depth differs from the depth found there by more than
    ``depth_tolerance``, relative), or on the first frame.
    """

    depth_tolerance: float = 0.02

    def __post_init__(self) -> None:
        _set(
            self,
            "depth_tolerance",
            f.real("depth_tolerance", self.depth_tolerance, low=0.0, high=1.0, low_open=True),
        )


@dataclass(frozen=True)
class SkyEffect:
    """Pixels with no geometry: depth ``+inf`` (``depth = "inf"``) or ``0`` (``"zero"``), zero normal and
    albedo, radiance blended from ``horizon`` to ``zenith`` by the ray's height. Not noisy (no GI there)."""

    depth: Literal["inf", "zero"] = "inf"
    zenith: Vec3 = (0.25, 0.45, 0.9)
    horizon: Vec3 = (0.8, 0.85, 0.95)

    def __post_init__(self) -> None:
        f.choice("depth", self.depth, ("inf", "zero"))
        _set(self, "zenith", f.vec3("zenith", self.zenith, low=0.0))
        _set(self, "horizon", f.vec3("horizon", self.horizon, low=0.0))


@dataclass(frozen=True)
class HdrEffect:
    """Radiance beyond float16: emitters scaled so the brightest emission channel is ``peak`` (> 65504)."""

    peak: float = 2.0e5

    def __post_init__(self) -> None:
        _set(self, "peak", f.real("peak", self.peak, low=FLOAT16_MAX, high=3.0e38, low_open=True))


@dataclass(frozen=True)
class Wire:
    """A straight wire from ``start`` to ``end``, drawn exactly one pixel wide whatever its distance."""

    start: Vec3
    end: Vec3
    albedo: Vec3 = (0.1, 0.1, 0.1)

    def __post_init__(self) -> None:
        _set(self, "start", f.vec3("start", self.start))
        _set(self, "end", f.vec3("end", self.end))
        _set(self, "albedo", f.vec3("albedo", self.albedo, low=0.0, high=1.0))
        if self.start == self.end:
            raise SceneError(f"end: expected a point different from start, got {list(self.end)}")


@dataclass(frozen=True)
class ThinEffect:
    """One-pixel-wide geometry: ``wires`` rasterised into the G-buffer with a depth test."""

    wires: tuple[Wire, ...] = ()

    def __post_init__(self) -> None:
        wires = tuple(self.wires)
        if not wires:
            raise SceneError("wires: expected at least 1 wire, got none")
        for i, w in enumerate(wires):
            if not isinstance(w, Wire):
                raise SceneError(f"wires[{i}]: expected a Wire, got {type(w).__name__}")
        _set(self, "wires", wires)


EFFECT_TYPES: dict[str, type] = {
    "noise": NoiseEffect,
    "motion": MotionEffect,
    "sky": SkyEffect,
    "hdr": HdrEffect,
    "thin": ThinEffect,
}
#: Effect names in the order the simulator applies them.
EFFECT_NAMES: tuple[str, ...] = tuple(EFFECT_TYPES)


@dataclass(frozen=True)
class Effects:
    """Which effects a scene has: each is its config, or None when absent (absent effects do no work).

    Example:
        >>> Effects(noise=NoiseEffect(spp=2)).names
        ('noise',)
    """

    noise: NoiseEffect | None = None
    motion: MotionEffect | None = None
    sky: SkyEffect | None = None
    hdr: HdrEffect | None = None
    thin: ThinEffect | None = None

    def __post_init__(self) -> None:
        for fld in fields(self):
            value = getattr(self, fld.name)
            want = EFFECT_TYPES[fld.name]
            if value is not None and not isinstance(value, want):
                raise SceneError(f"{fld.name}: expected {want.__name__} or None, got {type(value).__name__}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n in EFFECT_NAMES if getattr(self, n) is not None)


# --- scene -------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Scene:
    """A scene with known ground truth for testing a denoiser.

    Args:
        width, height: image size in pixels, each in [8, 8192].
        frames: number of frames, in [1, 10000].
        camera: the :class:`Camera`.
        light: the point :class:`Light`.
        objects: the primitives (:class:`Plane`, :class:`Box`, :class:`Sphere`), at least one.
        effects: the :class:`Effects` to simulate; only these are computed.
        ambient: constant ambient light (a stand-in for multi-bounce GI), linear RGB.
        name, description: for display.

    Raises:
        SceneError: a field is invalid, or the effects do not fit the scene (a camera path without the
            ``motion`` effect or the reverse, ``hdr`` without an emitter, emission above float16 without
            ``hdr``).

    Example:
        >>> scene = Scene(width=64, height=48, frames=2,
        ...               camera=Camera(position=(0, 1, 3), look_at=(0, 1, 0)),
        ...               light=Light(position=(0, 2, 1), intensity=2.0),
        ...               objects=(Plane(point=(0, 0, -1), normal=(0, 0, 1)),),
        ...               effects=Effects(noise=NoiseEffect(spp=4)))
        >>> scene.effects.names, scene.is_moving
        (('noise',), False)
    """

    width: int
    height: int
    frames: int
    camera: Camera
    light: Light
    objects: tuple[Primitive, ...]
    effects: Effects = field(default_factory=Effects)
    ambient: Vec3 = (0.05, 0.05, 0.05)
    name: str = "scene"
    description: str = ""

    def __post_init__(self) -> None:
        _set(self, "width", f.integer("width", self.width, low=MIN_SIDE, high=MAX_SIDE))
        _set(self, "height", f.integer("height", self.height, low=MIN_SIDE, high=MAX_SIDE))
        _set(self, "frames", f.integer("frames", self.frames, low=1, high=MAX_FRAMES))
        for name, want in (("camera", Camera), ("light", Light), ("effects", Effects)):
            if not isinstance(getattr(self, name), want):
                raise SceneError(
                    f"{name}: expected a {want.__name__}, got {type(getattr(self, name)).__name__}"
                )
        objects = tuple(self.objects)
        if not objects:
            raise SceneError("objects: expected at least 1 primitive (plane, box, sphere), got none")
        for i, obj in enumerate(objects):
            if not isinstance(obj, (Plane, Box, Sphere)):
                raise SceneError(f"objects[{i}]: expected a Plane, Box or Sphere, got {type(obj).__name__}")
        _set(self, "objects", objects)
        _set(self, "ambient", f.vec3("ambient", self.ambient, low=0.0))
        _set(self, "name", f.text("name", self.name))
        _set(self, "description", f.text("description", self.description))
        self._check_effects_fit()

    def _check_effects_fit(self) -> None:
        fx = self.effects
        proxy = self.light.proxy_for
        if proxy and not any(obj.name == proxy and max(obj.emission) > 0 for obj in self.objects):
            emitters = ", ".join(repr(o.name) for o in self.objects if max(o.emission) > 0) or "none"
            raise SceneError(
                f"light.proxy_for: expected the name of an emitting object (emitters: {emitters}), "
                f"got {proxy!r}"
            )
        if self.camera.is_moving and fx.motion is None:
            raise SceneError(
                "camera.path: a camera path moves the camera, which needs the 'motion' effect; "
                "add [effects.motion] or remove camera.path"
            )
        if fx.motion is not None and not self.camera.is_moving:
            raise SceneError(
                "effects.motion: expected a moving camera (camera.path with at least 2 keyframes), "
                "got a static camera"
            )
        brightest = self.max_emission
        if fx.hdr is not None and brightest <= 0:
            raise SceneError("effects.hdr: expected at least one object with emission > 0 to scale, got none")
        if fx.hdr is None and brightest > FLOAT16_MAX:
            raise SceneError(
                f"objects: emission {brightest:g} exceeds float16 range ({FLOAT16_MAX:g}); "
                "add the 'hdr' effect to simulate radiance beyond float16"
            )

    @property
    def max_emission(self) -> float:
        """Largest emission channel over all objects (0 when nothing emits)."""
        return max((c for obj in self.objects for c in obj.emission), default=0.0)

    @property
    def is_moving(self) -> bool:
        """True when the camera moves (which implies the ``motion`` effect)."""
        return self.camera.is_moving

    @property
    def is_noisy(self) -> bool:
        return self.effects.noise is not None
