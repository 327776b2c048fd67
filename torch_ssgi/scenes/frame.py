"""What the simulator yields per frame."""

from __future__ import annotations

from dataclasses import dataclass, field

from torch import Tensor

__all__ = ["SceneFrame"]


@dataclass
class SceneFrame:
    """One simulated frame (batch of 1), everything a denoiser needs plus the ground truth.

    Attributes:
        index: frame number, from 0.
        depth: linear view depth ``(1, 1, H, W)``; sky pixels hold ``+inf`` or ``0`` (see the sky effect).
        normal: unit world-space normals ``(1, 3, H, W)``; zero on sky.
        albedo: diffuse albedo ``(1, 3, H, W)``; zero on sky.
        noisy: the SSGI signal to denoise ``(1, 3, H, W)``; the same tensor as ``clean`` without ``noise``.
        clean: the ground truth ``(1, 3, H, W)``.
        geometry: ``(1, 1, H, W)`` bool, True where a pixel has geometry (False on sky).
        motion: backward motion vectors ``(1, 2, H, W)`` (``prev_pixel = pixel + motion``, pixels, x then y),
            only with the ``motion`` effect, else None.
        valid: ``(1, 1, H, W)`` bool, False where disoccluded, only with ``motion``, else None.
        emission: ``(1, 3, H, W)``, the part of ``noisy`` that is emitted light seen directly (its own
            samples), so ``noisy - emission`` is the reflected light; only from
            :func:`torch_ssgi.render.render_scene` with ``emission=True``, else None.
        timings_ms: wall-clock milliseconds this frame spent per stage (``geometry``, ``shading``) and per
            effect present (``noise``, ``motion``, ``sky``, ``hdr``, ``thin``); absent effects have no entry.
    """

    index: int
    depth: Tensor
    normal: Tensor
    albedo: Tensor
    noisy: Tensor
    clean: Tensor
    geometry: Tensor
    motion: Tensor | None = None
    valid: Tensor | None = None
    emission: Tensor | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)

    def npz_arrays(self) -> dict[str, Tensor]:
        """The frame under the keys of the ``.npz`` layout that ``simulate`` and ``render`` write
        (:mod:`torch_ssgi.io.npz`): radiance (= ``noisy``), depth, normal, clean, albedo, and motion with
        valid, emission where present. Each ``(1, C, H, W)``."""
        arrays = {
            "radiance": self.noisy,
            "depth": self.depth,
            "normal": self.normal,
            "clean": self.clean,
            "albedo": self.albedo,
        }
        if self.motion is not None:
            arrays["motion"], arrays["valid"] = self.motion, self.valid
        if self.emission is not None:
            arrays["emission"] = self.emission
        return arrays
