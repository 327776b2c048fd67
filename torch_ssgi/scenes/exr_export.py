"""A simulated scene as EXR frames laid out as Blender Cycles writes them (``simulate --format exr``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch

from ..io.exr_blender import write_blender_frame
from .description import Scene
from .simulator import SceneSimulator

__all__ = ["write_exr_frames"]


def write_exr_frames(
    scene: Scene, out: str | Path, *, on_frame: Callable[[int], None] | None = None
) -> list[Path]:
    """Simulates ``scene`` and writes ``OUT/frame_0001.exr`` ... (numbered from 1, as Blender does).

    Each frame holds ``ViewLayer.Combined`` (the noisy signal), ``Depth`` (``1e10`` on the sky),
    ``Normal``, ``Vector`` (with the ``motion`` effect), ``Diffuse Color`` (the albedo) and ``Reference``
    (the ground truth); see :mod:`torch_ssgi.io.exr_blender`. Frames are written as they are simulated.

    Args:
        scene: the :class:`Scene`.
        out: the output folder (created).
        on_frame: called with the frame number after each frame is written.

    Returns:
        The paths written, in order.

    Example:
        >>> import dataclasses, tempfile
        >>> from torch_ssgi.scenes import builtin_scene
        >>> scene = dataclasses.replace(builtin_scene("cornell"), width=16, height=12, frames=2)
        >>> [p.name for p in write_exr_frames(scene, tempfile.mkdtemp())]
        ['frame_0001.exr', 'frame_0002.exr']
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for frame in SceneSimulator(scene):
        number = frame.index + 1
        depth = torch.where(frame.geometry, frame.depth, torch.inf)
        paths.append(
            write_blender_frame(
                out / f"frame_{number:04d}.exr",
                frame.noisy,
                depth,
                frame.normal,
                frame.motion,
                frame.albedo,
                extra={"Reference": frame.clean},
                frame=number,
            )
        )
        if on_frame is not None:
            on_frame(number)
    return paths
