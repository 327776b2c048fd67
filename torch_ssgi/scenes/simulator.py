"""The scene simulator: ray-casts a :class:`Scene` per frame and applies only the effects it lists.

Per frame, in order (stages in brackets run only for effects the scene has):

1. ``geometry``: primary rays through the pixel centres (kornia unprojection), nearest primitive per ray.
2. [``thin``]: one-pixel-wide wires drawn into the G-buffer with a depth test.
3. [``sky``]: misses become sky (depth inf or 0, zero normal); without ``sky`` a miss is an error.
4. ``shading``: the clean reflected light (direct with shadows + ambient) and what emitters emit.
5. [``hdr``]: emission scaled beyond float16.
6. [``noise``]: the reflected light replaced by a Monte-Carlo-like estimate; else ``noisy is clean``.
7. [``motion``]: motion vectors and the disocclusion mask against the previous frame.

Each stage's wall-clock cost is recorded per frame (``SceneFrame.timings_ms``) and summed over the frames
rendered so far (``SceneSimulator.timings_ms``), so the cost of every effect is visible, and an absent
effect's cost is not merely small but absent.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import torch
from torch import Tensor

from . import hdr as hdr_effect
from . import motion as motion_effect
from . import noise as noise_effect
from . import sky as sky_effect
from . import thin as thin_effect
from .camera import FrameCamera, frame_camera
from .description import Scene
from .errors import SceneError
from .frame import SceneFrame
from .geometry import closest_hits
from .shading import shade

__all__ = ["SceneSimulator", "simulate"]


@dataclass
class _GBuffer:
    cam: FrameCamera
    rays: Tensor  # (N, 3) world directions, view-z scaled
    depth: Tensor  # (N,)
    normal: Tensor  # (N, 3)
    albedo: Tensor
    emission: Tensor
    geometry: Tensor  # (N,) bool
    sky: Tensor | None  # (N, 3) sky radiance (0 on geometry), only with the sky effect


class SceneSimulator:
    """Renders the frames of a scene on demand (in order is cheapest; any order works).

    Args:
        scene: the :class:`Scene`.
        device: where to simulate (``"cpu"``, ``"cuda"``, ...).
        dtype: float dtype of every output (float32 default; float64 for exact tests).

    Attributes:
        timings_ms: milliseconds per stage summed over every frame rendered so far.

    Example:
        >>> from torch_ssgi.scenes import builtin_scene
        >>> import dataclasses
        >>> scene = dataclasses.replace(builtin_scene("cornell"), width=32, height=24, frames=2)
        >>> frames = list(SceneSimulator(scene))
        >>> frames[1].noisy.shape, frames[1].motion is None, sorted(frames[1].timings_ms)
        (torch.Size([1, 3, 24, 32]), True, ['geometry', 'noise', 'shading'])
    """

    def __init__(
        self, scene: Scene, *, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32
    ):
        if not isinstance(scene, Scene):
            raise TypeError(f"scene: expected a torch_ssgi.scenes.Scene, got {type(scene).__name__}")
        if dtype not in (torch.float32, torch.float64):
            raise TypeError(f"dtype: expected torch.float32 or torch.float64, got {dtype}")
        self.scene = scene
        self.device = torch.device(device)
        self.dtype = dtype
        self.timings_ms: dict[str, float] = {}
        self._previous: tuple[int, Tensor, Tensor, FrameCamera] | None = None

    def __len__(self) -> int:
        return self.scene.frames

    def __iter__(self) -> Iterator[SceneFrame]:
        for i in range(self.scene.frames):
            yield self.render(i)

    @contextmanager
    def _stage(self, timings: dict[str, float], name: str):
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        start = time.perf_counter()
        yield
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        ms = (time.perf_counter() - start) * 1e3
        timings[name] = timings.get(name, 0.0) + ms

    def _gbuffer(self, index: int, timings: dict[str, float], stage_prefix: str = "") -> _GBuffer:
        scene, fx = self.scene, self.scene.effects
        H, W = scene.height, scene.width
        with self._stage(timings, stage_prefix or "geometry"):
            cam = frame_camera(scene.camera, index, scene.frames, W, H, dtype=self.dtype, device=self.device)
            rays = cam.world_rays()
            hits = closest_hits(scene.objects, cam.position[None], rays)
        depth, normal, albedo, emission, geometry = hits.t, hits.normal, hits.albedo, hits.emission, hits.hit
        if fx.thin is not None:
            with self._stage(timings, stage_prefix or "thin"):
                thin_effect.rasterize_wires(fx.thin, cam, depth, normal, albedo, emission, geometry)
        sky = None
        if fx.sky is not None:
            with self._stage(timings, stage_prefix or "sky"):
                miss = ~geometry
                depth = torch.where(miss, sky_effect.sky_depth_value(fx.sky), depth)
                sky = torch.zeros_like(rays)
                sky[miss] = sky_effect.sky_radiance(rays[miss], fx.sky)
        else:
            misses = int((~geometry).sum())
            if misses:
                raise SceneError(
                    f"scene {scene.name!r}, frame {index}: {misses} pixels hit no geometry; "
                    "add the 'sky' effect or close the scene"
                )
        return _GBuffer(cam, rays, depth, normal, albedo, emission, geometry, sky)

    def _image(self, flat: Tensor) -> Tensor:
        """(N, C) or (N,) -> (1, C, H, W)."""
        H, W = self.scene.height, self.scene.width
        if flat.ndim == 1:
            flat = flat[:, None]
        return flat.T.reshape(1, -1, H, W).contiguous()

    def render(self, index: int) -> SceneFrame:
        """Simulates frame ``index`` (0-based) of the scene.

        Raises:
            IndexError: ``index`` is outside ``[0, frames)``.
            SceneError: a pixel hits no geometry in a scene without the ``sky`` effect.
        """
        scene, fx = self.scene, self.scene.effects
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < scene.frames:
            raise IndexError(f"index: expected an int in [0, {scene.frames}), got {index!r}")
        timings: dict[str, float] = {}
        gb = self._gbuffer(index, timings)

        with self._stage(timings, "shading"):
            reflected = torch.zeros_like(gb.rays)
            g = gb.geometry
            points = gb.cam.position + gb.depth[g, None] * gb.rays[g]
            reflected[g] = shade(
                points, gb.normal[g], gb.albedo[g], scene.light, scene.ambient, scene.objects
            )
            reflected_img = self._image(reflected)
            emitted_img = self._image(gb.emission)
        if fx.hdr is not None:
            with self._stage(timings, "hdr"):
                emitted_img = hdr_effect.scale_emission(emitted_img, fx.hdr, scene.max_emission)
        if gb.sky is not None:
            emitted_img = emitted_img + self._image(gb.sky)
        clean = reflected_img + emitted_img
        noisy = clean
        if fx.noise is not None:
            with self._stage(timings, "noise"):
                generator = noise_effect.frame_generator(fx.noise.seed, index, self.device)
                noisy = noise_effect.noisy_estimate(reflected_img, fx.noise, generator) + emitted_img

        depth, geometry = self._image(gb.depth), self._image(gb.geometry)
        motion = valid = None
        if fx.motion is not None:
            with self._stage(timings, "motion"):
                motion, valid = self._motion(index, depth, geometry, gb.cam, timings)
            self._previous = (index, depth, geometry, gb.cam)

        for name, ms in timings.items():
            self.timings_ms[name] = self.timings_ms.get(name, 0.0) + ms
        return SceneFrame(
            index=index,
            depth=depth,
            normal=self._image(gb.normal),
            albedo=self._image(gb.albedo),
            noisy=noisy,
            clean=clean,
            geometry=geometry,
            motion=motion,
            valid=valid,
            timings_ms=timings,
        )

    def _motion(self, index: int, depth: Tensor, geometry: Tensor, cam: FrameCamera, timings):
        H, W = self.scene.height, self.scene.width
        if index == 0:
            return motion_effect.first_frame_motion(H, W, dtype=self.dtype, device=self.device)
        if self._previous is not None and self._previous[0] == index - 1:
            _, prev_depth, prev_geometry, prev_cam = self._previous
        else:  # random access: re-cast the previous frame's G-buffer (its cost is counted as motion)
            prev = self._gbuffer(index - 1, {}, stage_prefix="motion")
            prev_depth, prev_geometry, prev_cam = (
                self._image(prev.depth),
                self._image(prev.geometry),
                prev.cam,
            )
        return motion_effect.motion_vectors(
            depth, geometry, cam, prev_depth, prev_geometry, prev_cam, self.scene.effects.motion
        )


def simulate(
    scene: Scene,
    *,
    device: torch.device | str = "cpu",
    dtype: torch.dtype = torch.float32,
) -> list[SceneFrame]:
    """All frames of ``scene`` (a list of :class:`SceneFrame`).

    Example:
        >>> from torch_ssgi.scenes import builtin_scene
        >>> import dataclasses
        >>> scene = dataclasses.replace(builtin_scene("moving-camera"), width=32, height=24, frames=3)
        >>> frames = simulate(scene)
        >>> len(frames), frames[2].motion.shape, frames[2].valid.dtype
        (3, torch.Size([1, 2, 24, 32]), torch.bool)
    """
    return list(SceneSimulator(scene, device=device, dtype=dtype))
