"""EXR channel naming per renderer, and the conversions to the project's conventions.

The denoiser takes linear **view depth** (distance along the camera's viewing axis) with ``inf`` where there
is no geometry, **normals** in any space that is the same for every frame (world space: a camera that turns
does not change them), and **backward motion** in pixels, x right, y down: the surface at pixel ``p`` was at
``p + motion`` in the previous frame (:mod:`torch_ssgi.reprojection`). Each renderer's passes are converted
to that, as follows (Blender's and Mitsuba's columns were checked on files the renderers wrote:
``scripts/make_blender_fixtures.py``, ``scripts/make_mitsuba_fixtures.py``, and the tests on their output):

===========  =======================================  ==============================  ========================
role         Blender Cycles (multi-layer EXR)          Mitsuba 3 (``aov`` integrator)   plain
===========  =======================================  ==============================  ========================
radiance     ``<ViewLayer>.Combined`` R,G,B (A kept),  the root R,G,B                  root R,G,B
             else ``Diffuse Indirect`` (``DiffInd``)
depth        ``Depth.Z``: view depth; background       the AOV with channel ``T``      root ``Z``: view depth,
             ``1e10`` -> ``inf``                        (type ``depth``): the distance  ``inf``/NaN: none
                                                       along the ray -> view depth
                                                       (needs ``--fov``); 0 -> ``inf``
normal       ``Normal`` X,Y,Z, world space; 0 on the   the AOV named ``sh_normal``,    ``N.X,N.Y,N.Z``
             background (= no geometry)                ``normal`` or ``nn``: world
                                                       space; 0 on the background
motion       ``Vector`` X,Y,Z,W: X,Y is the motion to  none (Mitsuba has no motion     ``motion.X,motion.Y``:
             the previous frame, pixels, y **up** ->    AOV: the temporal pass runs     backward, pixels,
             ``(X, -Y)``; Z,W (to the next frame)       without reprojection)           y down
             unused
albedo       ``--albedo DiffCol`` = ``Diffuse Color``   ``--albedo NAME`` (type        ``--albedo NAME``
                                                       ``albedo``)
===========  =======================================  ==============================  ========================

A file is read with Blender's naming when its header says ``Software: Blender ...`` or it has a Blender
pass layer (``*.Combined``, ``*.Depth``, ``*.Vector``); with Mitsuba's when its header says
``generatedBy: Mitsuba ...``; otherwise with the plain naming. ``--map ROLE=LAYER`` names a layer for a role
(a layer is a channel-name prefix such as ``ViewLayer.Combined``, or one channel's full name); the layer's
values are still converted with the file's naming. Blender's short pass names (``DiffCol``, ``DiffInd``,
``DiffDir``, ``GlossCol`` ...) and the names Blender 5 writes (``Diffuse Color`` ...) are the same layer.
Layer names match case-insensitively, with or without the view-layer prefix.

Mitsuba filters AOVs over the pixel like the image: pixels on a silhouette average depth and normals with
the background's zeros. Render AOVs with ``rfilter`` ``box`` and keep in mind those edge pixels.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import torch
from torch import Tensor

from .errors import FramesError

__all__ = [
    "BLENDER_BACKGROUND_DEPTH",
    "NAMINGS",
    "ROLES",
    "Naming",
    "detect_naming",
    "distance_to_view_depth",
    "layers_of",
    "resolve_role",
]

ROLES: tuple[str, ...] = ("radiance", "depth", "normal", "motion", "albedo")

#: Cycles writes this depth where a ray hits nothing; depths at or above it mean "no geometry".
BLENDER_BACKGROUND_DEPTH = 1e10
_BLENDER_NO_GEOMETRY = 0.5 * BLENDER_BACKGROUND_DEPTH

#: Blender's short pass names (Python API / Blender < 5) -> the layer names Blender 5 writes.
BLENDER_PASS_ALIASES: dict[str, str] = {
    "diffcol": "diffuse color",
    "diffind": "diffuse indirect",
    "diffdir": "diffuse direct",
    "glosscol": "glossy color",
    "glossind": "glossy indirect",
    "glossdir": "glossy direct",
    "transcol": "transmission color",
    "transind": "transmission indirect",
    "transdir": "transmission direct",
    "emit": "emission",
    "env": "environment",
    "ao": "ambient occlusion",
}

RGB = ("R", "G", "B")
XYZ = ("X", "Y", "Z")


@dataclass(frozen=True)
class Naming:
    """One renderer's channel names and conventions.

    Attributes:
        name: ``"blender"``, ``"mitsuba"`` or ``"plain"``.
        layers: per role, the layer names tried in order (``""`` = the root channels; ``"*"`` = any layer
            that has the role's channels, which must then be unique).
        depth_kind: ``"view"`` (linear view depth) or ``"distance"`` (along the camera ray).
        motion_kind: ``"backward"`` (pixels, y down: used as is), ``"blender_vector"`` (``(X, -Y)``)
            or ``"none"``.
    """

    name: str
    layers: Mapping[str, tuple[str, ...]]
    depth_kind: str
    motion_kind: str

    def no_geometry(self, depth: Tensor) -> Tensor:
        """``(.., H, W)`` bool: pixels without geometry under this renderer's convention."""
        bad = ~torch.isfinite(depth)
        if self.name == "blender":
            return bad | (depth >= _BLENDER_NO_GEOMETRY)
        if self.name == "mitsuba":
            return bad | (depth <= 0)
        return bad

    def motion(self, xy: Tensor) -> Tensor:
        """``(1, 2, H, W)`` motion in this renderer's convention -> backward, pixels, x right, y down."""
        if self.motion_kind == "blender_vector":
            return torch.stack((xy[:, 0], -xy[:, 1]), dim=1)
        return xy


NAMINGS: dict[str, Naming] = {
    "blender": Naming(
        "blender",
        {
            "radiance": ("Combined", "Diffuse Indirect", ""),
            "depth": ("Depth", ""),
            "normal": ("Normal",),
            "motion": ("Vector",),
            "albedo": (),
        },
        depth_kind="view",
        motion_kind="blender_vector",
    ),
    "mitsuba": Naming(
        "mitsuba",
        {
            "radiance": ("",),
            "depth": ("*",),
            "normal": ("sh_normal", "normal", "normals", "nn", "geo_normal", "ng"),
            "motion": (),
            "albedo": (),
        },
        depth_kind="distance",
        motion_kind="none",
    ),
    "plain": Naming(
        "plain",
        {
            "radiance": ("", "radiance", "beauty", "rgb"),
            "depth": ("", "depth", "z"),
            "normal": ("N", "normal", "normals"),
            "motion": ("motion",),
            "albedo": (),
        },
        depth_kind="view",
        motion_kind="backward",
    ),
}

#: Per role, the channel sets a layer may hold (first match wins); depth also takes a layer's only channel.
ROLE_CHANNELS: dict[str, tuple[tuple[str, ...], ...]] = {
    "radiance": (RGB,),
    "albedo": (RGB,),
    "normal": (XYZ, RGB),
    "motion": (("X", "Y"), ("U", "V"), ("R", "G")),
    "depth": (("Z",), ("T",), ("V",), ("Y",)),
}
_MITSUBA_DEPTH = ("T",)


def layers_of(channel_names) -> dict[str, dict[str, str]]:
    """Groups channel names into layers: ``{"ViewLayer.Combined": {"R": "ViewLayer.Combined.R", ...}}``.

    The root layer is ``""``. A channel named ``X.Y.Z`` belongs to layer ``X.Y`` as ``Z``.
    """
    layers: dict[str, dict[str, str]] = {}
    for name in channel_names:
        prefix, _, suffix = name.rpartition(".")
        layers.setdefault(prefix, {})[suffix] = name
    return layers


def _normalise(name: str) -> str:
    low = name.strip().lower()
    return BLENDER_PASS_ALIASES.get(low, low)


def _layer_matches(layer: str, wanted: str) -> bool:
    """``wanted`` is the layer itself or its last dotted components (a view-layer prefix is optional)."""
    if wanted == "":
        return layer == ""
    parts = [_normalise(p) for p in layer.split(".")] if layer else []
    want = [_normalise(p) for p in wanted.split(".")]
    return len(parts) >= len(want) and parts[len(parts) - len(want) :] == want


def detect_naming(headers: list[Mapping], channel_names) -> Naming:
    """The naming of a frame: from its headers (``Software``, ``generatedBy``) or Blender pass layers."""
    for header in headers:
        if str(header.get("generatedBy", "")).startswith("Mitsuba"):
            return NAMINGS["mitsuba"]
    for header in headers:
        if str(header.get("Software", "")).startswith("Blender") or "BlenderMultiChannel" in header:
            return NAMINGS["blender"]
    layers = layers_of(channel_names)
    if any(_layer_matches(layer, p) for layer in layers for p in ("Combined", "Vector") if layer):
        return NAMINGS["blender"]
    return NAMINGS["plain"]


def _channels_for(role: str, layer: dict[str, str], naming: Naming) -> tuple[str, ...] | None:
    """The full channel names of ``role`` in ``layer`` (in the role's order), or None."""
    sets = ROLE_CHANNELS[role]
    if role == "depth":
        if "X" in layer and "Y" in layer:  # a vector layer's Z (Blender's Vector, a position) is no depth
            return None
        if naming.name == "mitsuba":
            sets = (_MITSUBA_DEPTH, *sets)
    for wanted in sets:
        if all(c in layer for c in wanted):
            return tuple(layer[c] for c in wanted)
    if role == "depth" and len(layer) == 1:
        return (next(iter(layer.values())),)
    return None


def resolve_role(
    role: str, naming: Naming, channel_names, *, override: str | None, where: str, required: bool
) -> tuple[str, ...] | None:
    """The channel names that hold ``role`` in a frame, or None when it is optional and absent.

    Args:
        role: one of :data:`ROLES`.
        naming: the frame's :class:`Naming`.
        channel_names: every channel name of the frame.
        override: a layer name from ``--map`` / ``--albedo`` (None: the naming's candidates).
        where: the file named in errors.
        required: raise when the role is not found.

    Raises:
        FramesError: a required role is missing, or a layer name matches several layers.
    """
    names = list(channel_names)
    layers = layers_of(names)
    if override is not None:
        if override in names and override not in layers:  # one channel's full name
            layer = {override.rpartition(".")[2]: override}
            found = _channels_for(role, layer, naming) or (override,)
            return found if role == "depth" else _wrong_channels(role, override, layer, where)
        candidates = [override]
    else:
        candidates = list(naming.layers[role])
    for wanted in candidates:
        if wanted == "*":  # Mitsuba's depth AOV: the layer whose only channel is T
            matches = [name for name, layer in layers.items() if set(layer) == set(_MITSUBA_DEPTH)]
        else:
            matches = [name for name in layers if _layer_matches(name, wanted)]
        matches = [m for m in matches if _channels_for(role, layers[m], naming) is not None] or matches
        if len(matches) > 1:
            raise FramesError(
                f"{where}: {role}: layer {wanted or '(root)'!r} is ambiguous, it matches "
                f"{', '.join(repr(m) for m in matches)}; name one with --map {role}=LAYER"
            )
        if matches:
            layer = layers[matches[0]]
            found = _channels_for(role, layer, naming)
            if found is None:
                if override is None and wanted == "":
                    continue  # the root holds other things (e.g. depth Z): try the next candidate
                return _wrong_channels(role, matches[0], layer, where)
            return found
    if override is not None:
        raise FramesError(f"{where}: {role}: no layer {override!r}; layers: {_layer_list(layers)}")
    if required:
        tried = ", ".join(
            repr(c) if c not in ("", "*") else ("(root)" if c == "" else "(any)") for c in candidates
        )
        raise FramesError(
            f"{where}: missing the {role} layer ({naming.name} naming: tried {tried}); layers: "
            f"{_layer_list(layers)}; name one with --map {role}=LAYER"
        )
    return None


def _wrong_channels(role: str, name: str, layer: dict[str, str], where: str):
    want = " or ".join(",".join(s) for s in ROLE_CHANNELS[role])
    raise FramesError(
        f"{where}: {role}: layer {name or '(root)'!r} has channels {','.join(sorted(layer))}; expected {want}"
    )


def _layer_list(layers: dict[str, dict[str, str]]) -> str:
    return (
        ", ".join(f"{name or '(root)'} ({','.join(sorted(ch))})" for name, ch in sorted(layers.items()))
        or "none"
    )


def distance_to_view_depth(distance: Tensor, fov_deg: float) -> Tensor:
    """Distance along the camera ray -> linear view depth, for a pinhole camera.

    Args:
        distance: ``(B, 1, H, W)``.
        fov_deg: the horizontal field of view in degrees (Mitsuba's ``fov`` with ``fov_axis="x"``, the
            default), square pixels, principal point at the image centre.

    Returns:
        ``distance / sqrt(1 + u^2 + v^2)``, ``(B, 1, H, W)``, with ``(u, v)`` the pixel centre's offset
        from the image centre over the focal length in pixels.

    Example:
        >>> d = distance_to_view_depth(torch.full((1, 1, 1, 3), 2.0), 90.0)  # f = 1.5 px
        >>> [round(v, 4) for v in d.flatten().tolist()]
        [1.6641, 2.0, 1.6641]
    """
    if not (isinstance(fov_deg, (int, float)) and 0 < fov_deg < 180):
        raise ValueError(f"fov: expected degrees in (0, 180), got {fov_deg!r}")
    H, W = distance.shape[-2:]
    focal = (W / 2) / math.tan(math.radians(fov_deg) / 2)
    u = (torch.arange(W, dtype=torch.float64) + 0.5 - W / 2) / focal
    v = (torch.arange(H, dtype=torch.float64) + 0.5 - H / 2) / focal
    scale = torch.rsqrt(1 + u[None, :] ** 2 + v[:, None] ** 2).to(distance.dtype)
    return distance * scale
