"""Streaming frame sources and writers: what :func:`torch_ssgi.sequence.denoise_sequence` reads and writes.

A source yields :class:`InputFrame` objects one at a time, in frame order, each ``(1, C, H, W)`` float32 on
the CPU, in the project's conventions (linear view depth, ``inf`` where there is no geometry; backward
motion in pixels, x right, y down; see :mod:`torch_ssgi.io.conventions`). Its writer stores each denoised
frame as it comes (``.npz``: one ``denoised.npz`` streamed and renamed into place at the end; EXR: one file
per frame, each renamed into place when complete).

=====================================  ==============================================================
input                                  read as
=====================================  ==============================================================
``x.npz``                              the ``.npz`` layout (:mod:`torch_ssgi.io.npz`), loaded whole
``frame_####.exr`` (``#`` = a digit)    one multi-layer EXR per frame, sorted by frame number
a folder of ``.exr`` files             one file per frame, or one file per pass per frame (see
                                       :mod:`torch_ssgi.io.exr_sequence`)
``x.exr``                              a single frame
=====================================  ==============================================================
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from torch import Tensor

from .errors import FramesError
from .npz import NpzArrayWriter, read_frames

__all__ = ["FrameSource", "FrameWriter", "InputFrame", "NpzSource", "open_frames"]


@dataclass
class InputFrame:
    """One frame of a sequence, ready for :class:`torch_ssgi.SSGIDenoiser`.

    Attributes:
        index: position in the sequence (0-based).
        number: the frame number (from the file name; ``.npz``: the index).
        radiance: ``(1, C, H, W)``; depth ``(1, 1, H, W)``; normal ``(1, 3, H, W)``; motion ``(1, 2, H, W)``
            or None; albedo ``(1, C, H, W)`` or None. float32, CPU.
        name: the output file name for this frame (EXR: the input's); None for ``.npz``.
        payload: what the source's writer needs to write this frame back (EXR: the file's parts).
    """

    index: int
    number: int
    radiance: Tensor
    depth: Tensor
    normal: Tensor
    motion: Tensor | None = None
    albedo: Tensor | None = None
    name: str | None = None
    payload: object = field(default=None, repr=False)


class FrameWriter(Protocol):
    def write(self, frame: InputFrame, denoised: Tensor) -> None: ...
    def close(self) -> list[Path]: ...
    def abort(self) -> None: ...


class FrameSource(Protocol):
    path: Path
    frames: int

    def __iter__(self) -> Iterator[InputFrame]: ...
    def writer(self, out: Path, *, half: bool) -> FrameWriter: ...


class _NpzWriter:
    """Streams ``denoised`` (float32, the layout of ``radiance``) into ``OUT/denoised.npz``."""

    def __init__(self, out: Path, frames: int, shape: tuple[int, ...], sequence: bool) -> None:
        self._writer = NpzArrayWriter(out / "denoised.npz", "denoised", frames, shape, sequence=sequence)

    def write(self, frame: InputFrame, denoised: Tensor) -> None:
        self._writer.write(denoised[0])

    def close(self) -> list[Path]:
        return [self._writer.close()]

    def abort(self) -> None:
        self._writer.abort()


class NpzSource:
    """The frames of one ``.npz`` file (loaded whole; frame numbers are the indices).

    Example:
        >>> import tempfile, os, numpy as np
        >>> path = os.path.join(tempfile.mkdtemp(), "f.npz")
        >>> ones = np.ones((2, 3, 4, 5))
        >>> np.savez(path, radiance=ones, depth=ones[:, 0], normal=ones)
        >>> [(f.number, tuple(f.radiance.shape)) for f in NpzSource(path)]
        [(0, (1, 3, 4, 5)), (1, (1, 3, 4, 5))]
    """

    def __init__(self, path: str | Path, *, albedo: str | None = None) -> None:
        self.path = Path(path)
        self._data = read_frames(self.path, albedo=albedo)
        self.frames = self._data.frames

    def __iter__(self) -> Iterator[InputFrame]:
        d = self._data
        for t in range(self.frames):
            one = slice(t, t + 1)
            yield InputFrame(
                t,
                t,
                d.radiance[one],
                d.depth[one],
                d.normal[one],
                None if d.motion is None else d.motion[one],
                None if d.albedo is None else d.albedo[one],
            )

    def writer(self, out: Path, *, half: bool = False) -> FrameWriter:
        if half:
            raise FramesError(f"{self.path}: --half applies to EXR output only; denoised.npz is float32")
        return _NpzWriter(Path(out), self.frames, tuple(self._data.radiance.shape[1:]), self._data.sequence)


def open_frames(
    path: str | Path,
    *,
    albedo: str | None = None,
    layer_map: Mapping[str, str] | None = None,
    fov: float | None = None,
) -> FrameSource:
    """Opens ``path`` as a frame source (see the module docstring for what is accepted).

    Args:
        path: an ``.npz`` file, an ``.exr`` file, a ``frame_####.exr`` pattern or a folder of EXR files.
        albedo: the albedo layer (EXR, e.g. ``DiffCol``) or key (``.npz``); None: no albedo.
        layer_map: EXR only: ``{role: layer}`` overrides (roles: radiance, depth, normal, motion, albedo).
        fov: EXR only: the camera's horizontal field of view in degrees, to convert a depth that is a
            distance along the ray (Mitsuba's) to view depth.

    Raises:
        FramesError: nothing there, an unknown kind of input, or (for ``.npz``) a bad file.
    """
    path = Path(path)
    text = str(path)
    if path.suffix.lower() == ".npz":
        if layer_map or fov is not None:
            raise FramesError(f"{path}: --map and --fov apply to EXR input only; .npz keys are fixed")
        return NpzSource(path, albedo=albedo)
    if path.is_dir() or path.suffix.lower() == ".exr" or "#" in text:
        from .exr_sequence import ExrSource  # openexr is imported only for EXR input

        return ExrSource(path, albedo=albedo, layer_map=layer_map, fov=fov)
    if not path.exists():
        raise FramesError(f"{path}: file not found")
    raise FramesError(f"{path}: expected an .npz file, an .exr file, a frame_####.exr pattern or a folder")
