"""Scenes with known ground truth for testing and benchmarking SSGI denoisers.

A :class:`Scene` describes image size, frames, analytic geometry, a light, a camera and the **effects** to
simulate (``noise``, ``motion``, ``sky``, ``hdr``, ``thin``); :class:`SceneSimulator` renders it frame by
frame and computes only those effects. Scenes load from TOML/JSON (:func:`load_scene`) or are built in
Python; built-in scenes ship in ``builtin/`` (:data:`BUILTIN_SCENES`).

Example:
    >>> import dataclasses
    >>> from torch_ssgi.scenes import builtin_scene, simulate
    >>> scene = dataclasses.replace(builtin_scene("cornell"), width=32, height=24, frames=1)
    >>> frame = simulate(scene)[0]
    >>> frame.clean.shape, frame.depth.shape, frame.motion
    (torch.Size([1, 3, 24, 32]), torch.Size([1, 1, 24, 32]), None)
"""

from .description import (
    EFFECT_NAMES,
    FLOAT16_MAX,
    Box,
    Camera,
    Effects,
    HdrEffect,
    Keyframe,
    Light,
    MotionEffect,
    NoiseEffect,
    Plane,
    Scene,
    SkyEffect,
    Sphere,
    ThinEffect,
    Wire,
)
from .errors import SceneError
from .frame import SceneFrame
from .loader import BUILTIN_SCENES, DEFAULT_SCENE, builtin_scene, load_scene, read_scene_file, scene_from_dict
from .simulator import SceneSimulator, simulate

__all__ = [
    "BUILTIN_SCENES",
    "DEFAULT_SCENE",
    "EFFECT_NAMES",
    "FLOAT16_MAX",
    "Box",
    "Camera",
    "Effects",
    "HdrEffect",
    "Keyframe",
    "Light",
    "MotionEffect",
    "NoiseEffect",
    "Plane",
    "Scene",
    "SceneError",
    "SceneFrame",
    "SceneSimulator",
    "SkyEffect",
    "Sphere",
    "ThinEffect",
    "Wire",
    "builtin_scene",
    "load_scene",
    "read_scene_file",
    "scene_from_dict",
    "simulate",
]
