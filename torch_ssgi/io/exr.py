"""Reading and writing one OpenEXR file, every part, channel and header attribute kept (``openexr`` 3.x).

:func:`read_exr` returns an :class:`ExrImage`: its parts (a Blender 5 multi-layer file has one part per
pass), each with its header and its channels by full name. :func:`write_exr` writes an image back under a
temporary name and renames it into place. Channel pixels keep their type (half, float, uint) unless replaced.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenEXR

from .atomic import atomic_path
from .errors import FramesError

__all__ = ["ExrImage", "ExrPart", "FLOAT_TYPES", "read_exr", "write_exr"]

#: The EXR pixel types a denoiser input may have (uint channels, e.g. object ids, are only copied).
FLOAT_TYPES = (OpenEXR.HALF, OpenEXR.FLOAT)


@dataclass
class ExrPart:
    """One part: its ``name`` (``""`` for a single-part file), ``header`` and ``channels`` (full name ->
    ``OpenEXR.Channel``; empty when read with ``header_only``) and ``channel_names`` in file order."""

    name: str
    header: dict
    channels: dict
    channel_names: tuple[str, ...]

    @property
    def size(self) -> tuple[int, int]:
        """``(height, width)`` of the data window."""
        lo, hi = self.header["dataWindow"]
        return int(hi[1] - lo[1] + 1), int(hi[0] - lo[0] + 1)


@dataclass
class ExrImage:
    """An EXR file's parts; ``multipart`` is True when the file has several (or named) parts."""

    path: Path
    parts: list[ExrPart]
    multipart: bool

    @property
    def channel_names(self) -> list[str]:
        return [name for part in self.parts for name in part.channel_names]

    def part_of(self, channel: str) -> ExrPart:
        for part in self.parts:
            if channel in part.channel_names:
                return part
        raise KeyError(channel)

    def channel(self, name: str) -> OpenEXR.Channel:
        return self.part_of(name).channels[name]


def read_exr(path: str | Path, *, header_only: bool = False) -> ExrImage:
    """Reads an EXR file (all parts, each channel separately).

    Raises:
        FramesError: no such file, not an EXR file, or a channel name in two parts.

    Example:
        >>> import tempfile, os, numpy as np, OpenEXR
        >>> path = os.path.join(tempfile.mkdtemp(), "a.exr")
        >>> OpenEXR.File({}, {"R": np.ones((2, 3), "f")}).write(path)
        >>> image = read_exr(path)
        >>> image.channel_names, image.parts[0].size, image.channel("R").pixels.dtype
        (['R'], (2, 3), dtype('float32'))
    """
    path = Path(path)
    if not path.is_file():
        raise FramesError(f"{path}: file not found")
    try:
        file = OpenEXR.File(str(path), separate_channels=True, header_only=header_only)
    except (RuntimeError, ValueError, OSError) as err:
        raise FramesError(f"{path}: cannot read as OpenEXR: {' '.join(str(err).split())}") from None
    parts = []
    seen: dict[str, str] = {}
    for part in file.parts:
        header = dict(part.header)
        names = tuple(c.name for c in header.get("channels", ()))
        name = part.name() or ""
        for channel in names:
            if channel in seen:
                raise FramesError(
                    f"{path}: channel {channel!r} is in two parts ({seen[channel]!r}, {name!r})"
                )
            seen[channel] = name
        parts.append(ExrPart(name, header, {} if header_only else dict(part.channels), names))
    multipart = len(parts) > 1 or any("name" in p.header for p in parts)
    return ExrImage(path, parts, multipart)


def write_exr(path: str | Path, image: ExrImage) -> Path:
    """Writes ``image`` to ``path`` atomically (temporary name, then rename); headers are written as read."""
    path = Path(path)
    with atomic_path(path) as tmp:
        if image.multipart:
            parts = [OpenEXR.Part(p.header, p.channels, p.name) for p in image.parts]
            file = OpenEXR.File(parts)
        else:
            part = image.parts[0]
            file = OpenEXR.File(part.header, part.channels)
        try:
            file.write(str(tmp))
        except (RuntimeError, ValueError) as err:
            raise FramesError(f"{path}: cannot write OpenEXR: {' '.join(str(err).split())}") from None
    return path


def replaced_channel(old: OpenEXR.Channel, pixels: np.ndarray) -> OpenEXR.Channel:
    """A channel like ``old`` (sampling, linearity) holding ``pixels``."""
    return OpenEXR.Channel(pixels, old.xSampling, old.ySampling, bool(old.pLinear))
