"""Scenes from TOML or JSON files, from plain dicts, and the built-in scenes shipped in the package.

File layout (TOML; JSON holds the same tables as objects)::

    name = "cornell"
    width = 256            # pixels, [8, 8192]
    height = 192
    frames = 12
    ambient = [0.05, 0.05, 0.05]

    [camera]               # position, look_at, optional up (default [0, 1, 0]), fov_y (degrees), path
    position = [0, 1, 3.4]
    look_at = [0, 1, 0]
    # path = [{ position = [...], look_at = [...] }, ...]   (a moving camera: needs [effects.motion])

    [light]                # a point light: position, intensity, color, proxy_for (an emitter's name)
    position = [0, 1.9, 0.3]
    intensity = 2.5

    [[objects]]            # type = "plane" | "box" | "sphere", albedo, emission, name, material
    type = "plane"         #   ("diffuse" | "plastic"), roughness, and per type: plane: point, normal,
                           #   checker_size, checker_albedo;  box: center, size, rotation_y;
                           #   sphere: center, radius
    point = [0, 0, 0]
    normal = [0, 1, 0]

    [effects.noise]        # only the effects listed here are simulated: noise, motion, sky, hdr, thin
    spp = 4

Unknown keys are errors, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import tomllib

from . import _fields as f
from ._prefix import field_prefix
from .description import (
    EFFECT_NAMES,
    EFFECT_TYPES,
    PRIMITIVE_TYPES,
    Camera,
    Effects,
    Keyframe,
    Light,
    Scene,
    ThinEffect,
    Wire,
)
from .errors import SceneError

__all__ = [
    "BUILTIN_SCENES",
    "DEFAULT_SCENE",
    "builtin_scene",
    "load_scene",
    "scene_from_dict",
    "read_scene_file",
]

#: Names of the scenes shipped in ``torch_ssgi/scenes/builtin/`` (file stem = name).
BUILTIN_SCENES: tuple[str, ...] = ("cornell", "moving-camera", "hard-cases", "emitter", "textured", "glossy")
DEFAULT_SCENE = "cornell"

_SCENE_KEYS = (
    "name",
    "description",
    "width",
    "height",
    "frames",
    "ambient",
    "camera",
    "light",
    "objects",
    "effects",
)
_CAMERA_KEYS = ("position", "look_at", "up", "fov_y", "path")
_SURFACE_KEYS = ("albedo", "emission", "material", "roughness")
_OBJECT_KEYS = {
    "plane": ("type", "name", "point", "normal", *_SURFACE_KEYS, "checker_size", "checker_albedo"),
    "box": ("type", "name", "center", "size", "rotation_y", *_SURFACE_KEYS),
    "sphere": ("type", "name", "center", "radius", *_SURFACE_KEYS),
}
_OBJECT_REQUIRED = {"plane": ("point", "normal"), "box": ("center", "size"), "sphere": ("center", "radius")}


def _build(field: str, cls: type, data: Any, allowed: tuple[str, ...], required: tuple[str, ...] = ()) -> Any:
    data = f.table(field, data)
    f.check_keys(field, data, allowed, required)
    with field_prefix(field):
        return cls(**data)


def _camera(data: Any) -> Camera:
    data = dict(f.table("camera", data))
    f.check_keys("camera", data, _CAMERA_KEYS, ("position", "look_at"))
    path = f.array("camera.path", data.pop("path", []))
    keys = tuple(
        _build(f"camera.path[{i}]", Keyframe, k, ("position", "look_at"), ("position", "look_at"))
        for i, k in enumerate(path)
    )
    with field_prefix("camera"):
        return Camera(**data, path=keys)


def _object(i: int, data: Any):
    field = f"objects[{i}]"
    data = dict(f.table(field, data))
    kind = f.choice(f"{field}.type", data.get("type"), tuple(PRIMITIVE_TYPES))
    f.check_keys(field, data, _OBJECT_KEYS[kind], _OBJECT_REQUIRED[kind])
    data.pop("type")
    with field_prefix(field):
        return PRIMITIVE_TYPES[kind](**data)


def _effects(data: Any) -> Effects:
    data = f.table("effects", data)
    for name in data:
        if name not in EFFECT_TYPES:
            raise SceneError(f"effects.{name}: unknown effect; expected one of {', '.join(EFFECT_NAMES)}")
    configs = {}
    for name, options in data.items():
        field = f"effects.{name}"
        options = dict(f.table(field, options))
        if name == "thin":
            f.check_keys(field, options, ("wires",), ("wires",))
            wires = f.array(f"{field}.wires", options["wires"])
            options["wires"] = tuple(
                _build(f"{field}.wires[{i}]", Wire, w, ("start", "end", "albedo"), ("start", "end"))
                for i, w in enumerate(wires)
            )
            with field_prefix(field):
                configs[name] = ThinEffect(**options)
            continue
        allowed = tuple(fl for fl in EFFECT_TYPES[name].__dataclass_fields__)
        configs[name] = _build(field, EFFECT_TYPES[name], options, allowed)
    return Effects(**configs)


def scene_from_dict(data: Mapping[str, Any]) -> Scene:
    """Builds and validates a :class:`Scene` from plain data (the parsed TOML/JSON layout above).

    Raises:
        SceneError: naming the first bad field, e.g. ``effects.blur: unknown effect; expected one of ...``.

    Example:
        >>> scene = scene_from_dict({
        ...     "width": 32, "height": 24, "frames": 1,
        ...     "camera": {"position": [0, 1, 3], "look_at": [0, 1, 0]},
        ...     "light": {"position": [0, 2, 1]},
        ...     "objects": [{"type": "plane", "point": [0, 0, -1], "normal": [0, 0, 1]}],
        ...     "effects": {"noise": {"spp": 2}}})
        >>> scene.effects.noise.spp
        2
    """
    data = f.table("scene", data)
    f.check_keys("", data, _SCENE_KEYS, ("width", "height", "frames", "camera", "light", "objects"))
    objects = tuple(_object(i, o) for i, o in enumerate(f.array("objects", data["objects"])))
    kwargs = {
        k: v for k, v in data.items() if k in ("name", "description", "width", "height", "frames", "ambient")
    }
    return Scene(
        camera=_camera(data["camera"]),
        light=_build(
            "light", Light, data["light"], ("position", "intensity", "color", "proxy_for"), ("position",)
        ),
        objects=objects,
        effects=_effects(data.get("effects", {})),
        **kwargs,
    )


def _parse(text: str, suffix: str, source: str) -> Mapping[str, Any]:
    if suffix == ".toml":
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise SceneError(f"{source}: invalid TOML: {err}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise SceneError(f"{source}: invalid JSON: {err}") from None
    if not isinstance(data, Mapping):
        raise SceneError(f"{source}: expected a JSON object at the top level, got {type(data).__name__}")
    return data


def read_scene_file(path: str | Path) -> Scene:
    """Loads a scene from a ``.toml`` or ``.json`` file; errors are prefixed with the file name.

    Raises:
        SceneError: the file is missing, unreadable, not TOML/JSON, or describes an invalid scene.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".json"):
        raise SceneError(
            f"{path}: expected a .toml or .json scene file, got suffix {path.suffix or '(none)'!r}"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(f"{path}: scene file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(f"{path}: cannot read scene file: {err}") from None
    try:
        return scene_from_dict(_parse(text, suffix, str(path)))
    except SceneError as err:
        if str(err).startswith(f"{path}:"):
            raise
        raise SceneError(f"{path}: {err}") from None


def builtin_scene(name: str = DEFAULT_SCENE) -> Scene:
    """One of :data:`BUILTIN_SCENES`, read from the package data.

    Example:
        >>> builtin_scene("cornell").name
        'cornell'
    """
    if name not in BUILTIN_SCENES:
        raise SceneError(
            f"scene: unknown built-in scene {name!r}; expected one of {', '.join(BUILTIN_SCENES)}"
        )
    text = (
        resources.files(__package__).joinpath("builtin").joinpath(f"{name}.toml").read_text(encoding="utf-8")
    )
    return scene_from_dict(_parse(text, ".toml", f"builtin:{name}"))


def load_scene(spec: str | Path) -> Scene:
    """A built-in scene by name, or a scene file by path (``.toml`` / ``.json``).

    Raises:
        SceneError: an unknown name that is not a file, or any error of :func:`read_scene_file`.

    Example:
        >>> load_scene("hard-cases").effects.names
        ('noise', 'sky', 'hdr', 'thin')
    """
    text = str(spec)
    if isinstance(spec, str) and spec in BUILTIN_SCENES:
        return builtin_scene(spec)
    path = Path(spec)
    if path.suffix.lower() in (".toml", ".json") or path.exists():
        return read_scene_file(path)
    raise SceneError(
        f"scene: unknown scene {text!r}; expected a built-in name ({', '.join(BUILTIN_SCENES)}) "
        "or a .toml/.json file"
    )
