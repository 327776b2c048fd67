"""Path-traced frames of a :class:`~torch_ssgi.scenes.Scene` with Mitsuba 3, as the simulator's frames.

:func:`render_scene` returns :class:`~torch_ssgi.scenes.SceneFrame` objects with the simulator's keys,
shapes and conventions, so every consumer of simulated frames reads rendered ones. Per frame:

- ``noisy``: Mitsuba's ``path`` integrator (max depth 6, :data:`~torch_ssgi.render.translate.MAX_DEPTH`:
  up to 4 indirect bounces; Russian roulette from depth 5), with emitters visible to the camera and
  ``spp`` jittered samples per pixel (``independent`` sampler) through a
  **box pixel filter of radius 0.5**, so each sample lands in exactly one pixel and the noise is
  independent per pixel; the seed differs per frame;
- ``clean``: the same integrator at ``reference_spp`` (>= 4096 for a reference; fewer warns) from seeds
  independent of the noisy ones, rendered in passes of at most :data:`PASS_SAMPLES` samples so memory stays
  bounded, averaged with the passes' sample counts as weights; a static camera shares one reference;
- the G-buffer, from Mitsuba's ``aov`` integrator with **one sample at each pixel centre** (a rasteriser's
  G-buffer): ``depth`` is the **linear view depth** ``dot(position - camera_origin, camera_forward)`` from
  the ``position`` AOV (Mitsuba's own ``depth`` AOV is the distance along the ray from the near plane,
  neither linear depth nor Euclidean distance), ``normal`` the world-space shading normal turned towards the
  camera, ``albedo`` the diffuse reflectance (``albedo`` AOV); pixels that hit nothing follow the ``sky``
  effect (depth ``inf`` or ``0``, zero normal and albedo), and without it are an error, as in the simulator;
- ``emission`` only when asked (``emission=True``): the emitted light that the noisy frame's camera rays
  hit, from the same samples (a path tracer of depth 1 with the noisy frame's seed);
- ``motion`` / ``valid`` only for a moving camera: backward motion in pixels (``prev_pixel = pixel +
  motion``) from the two cameras and the linear depth, with the simulator's disocclusion test
  (:func:`torch_ssgi.scenes.motion.motion_vectors`). A static camera renders no motion.

Every G-buffer, reference and noisy render is cached on disk (:mod:`torch_ssgi.render.cache`), keyed by the
scene as seen from the frame's camera, size, spp, seeds, path depth and the mitsuba/drjit versions.
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from ..scenes import motion as motion_effect
from ..scenes import sky as sky_effect
from ..scenes.camera import frame_camera
from ..scenes.description import Camera, Scene
from ..scenes.errors import SceneError
from ..scenes.frame import SceneFrame
from . import translate
from ._mitsuba import load_mitsuba, versions
from .cache import RenderCache, default_cache_folder

__all__ = [
    "DEFAULT_REFERENCE_SPP",
    "DEFAULT_SPP",
    "MAX_SPP",
    "PASS_SAMPLES",
    "LowReferenceWarning",
    "render_scene",
]

DEFAULT_SPP = 2
DEFAULT_REFERENCE_SPP = 4096
#: Largest spp / reference_spp accepted.
MAX_SPP = 1 << 20
#: Most samples (pixels x spp) one reference pass traces, which bounds the renderer's memory.
PASS_SAMPLES = 1 << 21


class LowReferenceWarning(UserWarning):
    """``reference_spp`` below :data:`DEFAULT_REFERENCE_SPP`: the "clean" frames still carry visible noise."""


def _check_int(name: str, value: object, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{name}: expected an int in [{low}, {high}], got {value!r}")
    return value


def _seed(seed: int, role: str, index: int, part: int = 0) -> int:
    """A 31-bit Mitsuba seed per (user seed, role, frame or view, pass): independent streams per role."""
    digest = hashlib.blake2b(f"{seed}:{role}:{index}:{part}".encode(), digest_size=4).digest()
    return int.from_bytes(digest, "little") & 0x7FFFFFFF


class _Renderer:
    def __init__(self, scene: Scene, spp: int, reference_spp: int, seed: int, cache: RenderCache):
        self.scene, self.spp, self.reference_spp = scene, spp, reference_spp
        self.seed, self.cache = seed, cache
        self.versions = versions()
        self._mi_scene = None
        self._gbuffers: dict[int, tuple] = {}

    # -- keys ------------------------------------------------------------------------------------------
    def view_index(self, frame: int) -> int:
        """The frame whose camera this frame shares (0 for every frame of a static camera)."""
        return frame if self.scene.is_moving else 0

    def _view_key(self, frame: int) -> dict:
        """The scene as seen from the frame's camera: everything the renderer reads, nothing else."""
        s, cam = self.scene, self.scene.camera
        position, look_at = cam.view_at(frame, s.frames)
        seen = dataclasses.replace(
            s,
            frames=1,
            name="",
            description="",
            ambient=(0.0, 0.0, 0.0),
            camera=Camera(position=position, look_at=look_at, up=cam.up, fov_y=cam.fov_y),
            effects=dataclasses.replace(s.effects, noise=None, motion=None),
        )
        key = {"view": repr(seen), "translation": translate.settings(), **self.versions}
        if s.effects.thin is not None:  # their radii follow the first frame's camera, not this view's
            key["wire_radii"] = translate.wire_radii(s)
        return key

    # -- mitsuba ---------------------------------------------------------------------------------------
    def _mitsuba_scene(self):
        if self._mi_scene is None:
            mi, _ = load_mitsuba()
            self._mi_scene = mi.load_dict(translate.scene_dict(self.scene))
        return self._mi_scene

    def _render(self, sensor, integrator, spp: int, seed: int) -> np.ndarray:
        mi, _ = load_mitsuba()
        image = mi.render(self._mitsuba_scene(), sensor=sensor, integrator=integrator, spp=spp, seed=seed)
        return np.array(image, dtype=np.float32)

    # -- the three renders -----------------------------------------------------------------------------
    def gbuffer(self, frame: int):
        """(depth, normal, albedo, geometry) of the frame's view as (1, C, H, W) tensors."""
        view = self.view_index(frame)
        if view in self._gbuffers:
            return self._gbuffers[view]
        key = self._view_key(view)
        arrays = self.cache.load("gbuffer", key)
        if arrays is None:
            image = self._render(translate.gbuffer_sensor(self.scene, view), translate.aov_integrator(), 1, 0)
            arrays = {"aov": image}
            self.cache.store("gbuffer", key, arrays)
        result = self._gbuffer_tensors(view, torch.from_numpy(arrays["aov"]))
        self._gbuffers = {view: result}  # the previous view is all motion needs; keep memory flat
        return result

    def _gbuffer_tensors(self, view: int, aov: torch.Tensor):
        s = self.scene
        position, normal, albedo = aov[..., 0:3], aov[..., 3:6], aov[..., 6:9]
        geometry = normal.norm(dim=-1) > 0.5  # misses have zeroed surface interactions
        cam = frame_camera(s.camera, view, s.frames, s.width, s.height, dtype=torch.float32)
        offset = position - cam.position
        forward = cam.world_from_view[0, :3, 2]
        depth = offset @ forward
        facing_away = (normal * offset).sum(-1, keepdim=True) > 0
        normal = torch.where(facing_away, -normal, normal)
        if s.effects.sky is not None:
            depth = torch.where(geometry, depth, sky_effect.sky_depth_value(s.effects.sky))
        else:
            misses = int((~geometry).sum())
            if misses:
                raise SceneError(
                    f"scene {s.name!r}, frame {view}: {misses} pixels hit no geometry; "
                    "add the 'sky' effect or close the scene"
                )
        zero = torch.zeros_like(normal)
        normal = torch.where(geometry[..., None], normal, zero)
        albedo = torch.where(geometry[..., None], albedo, zero)

        def image(t: torch.Tensor) -> torch.Tensor:
            return (t[..., None] if t.ndim == 2 else t).permute(2, 0, 1)[None].contiguous()

        return image(depth), image(normal), image(albedo), image(geometry), cam

    def reference(self, frame: int) -> torch.Tensor:
        view = self.view_index(frame)
        total = self.reference_spp
        key = {**self._view_key(view), "spp": total, "seed": self.seed, "size": self._size()}
        arrays = self.cache.load("reference", key)
        if arrays is None:
            per_pass = max(1, min(total, PASS_SAMPLES // (self.scene.width * self.scene.height)))
            sensor, integrator = translate.radiance_sensor(self.scene, view), translate.path_integrator()
            acc = np.zeros((self.scene.height, self.scene.width, 3), dtype=np.float64)
            done, part = 0, 0
            while done < total:
                n = min(per_pass, total - done)
                acc += n * self._render(sensor, integrator, n, _seed(self.seed, "reference", view, part))
                done, part = done + n, part + 1
            arrays = {"radiance": (acc / total).astype(np.float32)}
            self.cache.store("reference", key, arrays)
        return torch.from_numpy(arrays["radiance"]).permute(2, 0, 1)[None].contiguous()

    def noisy(self, frame: int, kind: str = "noisy") -> torch.Tensor:
        """The noisy frame, or (``kind="emission"``) its directly seen emission: same seed, same samples."""
        view = self.view_index(frame)
        key = {**self._view_key(view), "spp": self.spp, "seed": self.seed, "frame": frame}
        key["size"] = self._size()
        arrays = self.cache.load(kind, key)
        if arrays is None:
            depth = 1 if kind == "emission" else translate.MAX_DEPTH
            sensor, integrator = translate.radiance_sensor(self.scene, view), translate.path_integrator(depth)
            image = self._render(sensor, integrator, self.spp, _seed(self.seed, "noisy", frame))
            arrays = {"radiance": image}
            self.cache.store(kind, key, arrays)
        return torch.from_numpy(arrays["radiance"]).permute(2, 0, 1)[None].contiguous()

    def _size(self) -> list[int]:
        return [self.scene.width, self.scene.height]


def _timed(timings: dict[str, float], name: str, fn, *args):
    start = time.perf_counter()
    out = fn(*args)
    timings[name] = timings.get(name, 0.0) + (time.perf_counter() - start) * 1e3
    return out


def render_scene(
    scene: Scene,
    *,
    spp: int = DEFAULT_SPP,
    reference_spp: int = DEFAULT_REFERENCE_SPP,
    size: tuple[int, int] | None = None,
    frames: int | None = None,
    seed: int | None = None,
    cache: bool | str | Path = True,
    emission: bool = False,
    progress: Callable[[int], None] | None = None,
) -> list[SceneFrame]:
    """Path-traces every frame of ``scene`` with Mitsuba 3 (see the module docstring for the settings).

    Args:
        scene: the :class:`~torch_ssgi.scenes.Scene` (its ``noise`` effect is not used: the noise is real).
        spp: samples per pixel of the noisy ``noisy`` frames, in [1, 2^20].
        reference_spp: samples per pixel of the ``clean`` reference, in [1, 2^20]; below 4096 a
            :class:`LowReferenceWarning` says the reference is itself noisy (fine for tests).
        size: ``(width, height)`` replacing the scene's, or None.
        frames: frame count replacing the scene's, or None.
        seed: base seed in [0, 2^31); None takes the scene's noise seed (0 without the noise effect).
            Noisy frames and reference passes draw independent seeds from it.
        cache: True for :func:`~torch_ssgi.render.cache.default_cache_folder`, a folder, or False.
        emission: also render each frame's directly seen emission (``SceneFrame.emission``): the path
            tracer stopped at the first hit, with the noisy frame's seed and spp, so its samples are the
            noisy frame's and ``noisy - emission`` is the reflected light (camera rays only: cheap).
        progress: called with each frame's index once it is done.

    Returns:
        ``frames`` :class:`~torch_ssgi.scenes.SceneFrame` objects: ``noisy``, ``clean``, ``normal``,
        ``albedo`` ``(1, 3, H, W)``, ``depth`` ``(1, 1, H, W)``, ``geometry`` ``(1, 1, H, W)`` bool, float32;
        ``motion`` ``(1, 2, H, W)`` and ``valid`` ``(1, 1, H, W)`` for a moving camera, else None;
        ``emission`` ``(1, 3, H, W)`` with ``emission=True``, else None; ``timings_ms`` per stage
        (``gbuffer``, ``reference``, ``noisy``, ``emission``, ``motion``; a cache hit counts its load time).

    Raises:
        RendererUnavailable: Mitsuba is not installed (an ImportError saying how to install it).
        TypeError: ``scene`` is not a Scene.
        ValueError: ``spp``, ``reference_spp``, ``frames``, ``size`` or ``seed`` out of range.
        SceneError: a pixel hits no geometry in a scene without the ``sky`` effect.

    Example:
        >>> import warnings
        >>> from torch_ssgi.scenes import builtin_scene
        >>> with warnings.catch_warnings():
        ...     warnings.simplefilter("ignore", LowReferenceWarning)
        ...     frames = render_scene(builtin_scene("cornell"), spp=2, reference_spp=16, size=(16, 12),
        ...                           frames=2, cache=False)
        >>> len(frames), frames[1].noisy.shape, frames[1].depth.shape, frames[1].motion
        (2, torch.Size([1, 3, 12, 16]), torch.Size([1, 1, 12, 16]), None)
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene: expected a torch_ssgi.scenes.Scene, got {type(scene).__name__}")
    _check_int("spp", spp, 1, MAX_SPP)
    _check_int("reference_spp", reference_spp, 1, MAX_SPP)
    changes: dict = {}
    if frames is not None:
        changes["frames"] = _check_int("frames", frames, 1, 10_000)
    if size is not None:
        if not (isinstance(size, (tuple, list)) and len(size) == 2):
            raise ValueError(f"size: expected (width, height), got {size!r}")
        changes["width"], changes["height"] = size
    if changes:
        try:
            scene = dataclasses.replace(scene, **changes)
        except SceneError as err:
            raise ValueError(f"{'frames' if str(err).startswith('frames') else 'size'}: {err}") from None
    if seed is None:
        seed = scene.effects.noise.seed % (1 << 31) if scene.effects.noise is not None else 0
    _check_int("seed", seed, 0, (1 << 31) - 1)
    if not isinstance(emission, bool):
        raise TypeError(f"emission: expected a bool, got {type(emission).__name__}")
    if isinstance(cache, bool):
        store = RenderCache(default_cache_folder() if cache else None)
    elif isinstance(cache, (str, Path)):
        store = RenderCache(cache)
    else:
        raise TypeError(f"cache: expected a bool or a folder path, got {type(cache).__name__}")
    if reference_spp < DEFAULT_REFERENCE_SPP:
        warnings.warn(
            f"reference_spp={reference_spp} < {DEFAULT_REFERENCE_SPP}: the reference ('clean') is itself "
            "noisy; use it for tests, not for quality figures",
            LowReferenceWarning,
            stacklevel=2,
        )

    renderer = _Renderer(scene, spp, reference_spp, seed, store)
    out: list[SceneFrame] = []
    previous = None
    for index in range(scene.frames):
        timings: dict[str, float] = {}
        depth, normal, albedo, geometry, cam = _timed(timings, "gbuffer", renderer.gbuffer, index)
        clean = _timed(timings, "reference", renderer.reference, index)
        noisy = _timed(timings, "noisy", renderer.noisy, index)
        emitted = _timed(timings, "emission", renderer.noisy, index, "emission") if emission else None
        motion = valid = None
        if scene.effects.motion is not None:
            start = time.perf_counter()
            if previous is None:
                motion, valid = motion_effect.first_frame_motion(scene.height, scene.width)
            else:
                motion, valid = motion_effect.motion_vectors(
                    depth, geometry, cam, *previous, scene.effects.motion
                )
            previous = (depth, geometry, cam)
            timings["motion"] = (time.perf_counter() - start) * 1e3
        out.append(
            SceneFrame(
                index=index,
                depth=depth,
                normal=normal,
                albedo=albedo,
                noisy=noisy,
                clean=clean,
                geometry=geometry,
                motion=motion,
                valid=valid,
                emission=emitted,
                timings_ms=timings,
            )
        )
        if progress is not None:
            progress(index)
    return out
