"""EXR sequences: finding the frames, reading them as :class:`InputFrame` objects, writing them back.

Inputs (frames sorted by frame number, the number being the last run of digits in the file name):

* ``frame_####.exr``: a pattern, each run of ``#`` standing for a zero-padded frame number (at least that
  many digits), as Blender writes them;
* a folder: every ``*.exr`` in it. When every file has the same name apart from the number, there is one
  multi-layer file per frame. When several names share each number (``Combined_0001.exr``,
  ``Depth_0001.exr`` ...), there is one file per pass per frame: the name before the number (separators
  ``_ . -`` dropped) names the pass, and its channels become that layer's (``Depth_0001.exr``'s ``Z`` is
  ``Depth.Z``; a single-channel depth file may name its channel anything);
* one ``.exr`` file: a single frame.

Every file's header is read before the first frame is denoised: a missing layer, a size or a frame-count
mismatch, or channels that differ from the first frame's are reported before anything is written. Pixel
types are checked as each frame is read (the header-only read does not give them).

Output: one file per input frame under the input file's name (per-pass input: the radiance pass's file).
The radiance layer's R, G, B hold the denoised colour in their input type (``half=True``: float16, values
clamped to +-65504); everything else (alpha, other layers, other parts, header attributes) is copied.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from .conventions import ROLES, Naming, detect_naming, distance_to_view_depth, resolve_role
from .errors import FramesError
from .exr import FLOAT_TYPES, read_exr, replaced_channel, write_exr
from .frames import InputFrame

__all__ = ["ExrSource", "find_frames"]

FLOAT16_MAX = 65504.0
_NUMBERED = re.compile(r"^(?P<prefix>.*?)(?P<number>\d+)$")


@dataclass(frozen=True)
class FrameFiles:
    """One frame's files: ``files`` maps a pass name (``""`` for one file per frame) to its path."""

    number: int
    files: dict[str, Path]


def _number(path: Path) -> tuple[str, int] | None:
    match = _NUMBERED.match(path.stem)
    if not match:
        return None
    return match.group("prefix").rstrip("_.- "), int(match.group("number"))


def _pattern_frames(pattern: Path) -> list[FrameFiles]:
    folder, name = pattern.parent, pattern.name
    if "#" in str(folder):
        raise FramesError(f"{pattern}: '#' may stand for frame numbers in the file name only")
    runs = re.findall(r"#+", name)
    if len(runs) != 1:
        raise FramesError(f"{pattern}: expected one run of '#' for the frame number, e.g. frame_####.exr")
    before, _, after = name.partition(runs[0])
    regex = re.compile(f"^{re.escape(before)}(?P<n>\\d{{{len(runs[0])},}}){re.escape(after)}$")
    if not folder.is_dir():
        raise FramesError(f"{pattern}: folder {folder} not found")
    frames = []
    for path in sorted(folder.iterdir()):
        match = regex.match(path.name)
        if match and path.is_file():
            frames.append(FrameFiles(int(match.group("n")), {"": path}))
    if not frames:
        raise FramesError(f"{pattern}: no file matches (expected names like {name.replace('#', '0')})")
    return _sorted_unique(frames, str(pattern))


def _sorted_unique(frames: list[FrameFiles], where: str) -> list[FrameFiles]:
    frames.sort(key=lambda f: f.number)
    for a, b in zip(frames, frames[1:], strict=False):
        if a.number == b.number:
            raise FramesError(f"{where}: frame {a.number} twice ({a.files[''].name}, {b.files[''].name})")
    return frames


def _folder_frames(folder: Path) -> list[FrameFiles]:
    paths = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() == ".exr")
    if not paths:
        raise FramesError(f"{folder}: no .exr files in this folder")
    parsed = {}
    for path in paths:
        found = _number(path)
        if found is None:
            raise FramesError(
                f"{path}: expected a frame number at the end of the file name (e.g. frame_0001.exr)"
            )
        parsed[path] = found
    passes = sorted({prefix for prefix, _ in parsed.values()})
    if len(passes) == 1:
        return _sorted_unique([FrameFiles(n, {"": p}) for p, (_, n) in parsed.items()], str(folder))
    by_number: dict[int, dict[str, Path]] = {}
    for path, (prefix, n) in parsed.items():
        if prefix in by_number.setdefault(n, {}):
            raise FramesError(
                f"{folder}: pass {prefix!r} has frame {n} twice ({by_number[n][prefix].name}, {path.name})"
            )
        by_number[n][prefix] = path
    counts = {p: sum(p in files for files in by_number.values()) for p in passes}
    if len(set(counts.values())) > 1:
        most = max(counts.values())
        short = [p for p in passes if counts[p] < most]
        missing = sorted(n for n, files in by_number.items() if short[0] not in files)
        raise FramesError(
            f"{folder}: frame-count mismatch between passes: "
            + ", ".join(f"{p or '(no name)'} {counts[p]}" for p in passes)
            + f"; pass {short[0]!r} lacks frame(s) {', '.join(map(str, missing[:5]))}"
        )
    return [FrameFiles(n, dict(sorted(by_number[n].items()))) for n in sorted(by_number)]


def find_frames(path: str | Path) -> list[FrameFiles]:
    """The frames at ``path`` (a pattern, a folder or one file), sorted by frame number.

    Raises:
        FramesError: nothing found, a frame number twice, or passes with different frame counts.
    """
    path = Path(path)
    if "#" in path.name or "#" in str(path.parent):
        return _pattern_frames(path)
    if path.is_dir():
        return _folder_frames(path)
    if not path.is_file():
        raise FramesError(f"{path}: file not found")
    found = _number(path)
    return [FrameFiles(found[1] if found else 0, {"": path})]


class _Frame:
    """One frame's images (per pass) with the channel names prefixed by the pass name."""

    def __init__(self, frame: FrameFiles, *, header_only: bool) -> None:
        self.number = frame.number
        self.images = {p: read_exr(path, header_only=header_only) for p, path in frame.files.items()}
        self.names: dict[str, tuple[str, str]] = {}  # virtual name -> (pass, channel name in its file)
        for p, image in self.images.items():
            for name in image.channel_names:
                self.names[f"{p}.{name}" if p else name] = (p, name)

    @property
    def label(self) -> str:
        return ", ".join(image.path.name for image in self.images.values())

    def size(self) -> tuple[int, int]:
        sizes = {(p, part.name): part.size for p, im in self.images.items() for part in im.parts}
        first = next(iter(sizes.values()))
        for (p, part), size in sizes.items():
            if size != first:
                where = self.images[p].path
                what = f"part {part!r} is " if part else ""
                raise FramesError(
                    f"{where}: size mismatch: {what}{size[1]}x{size[0]}, "
                    f"expected {first[1]}x{first[0]} like the frame's other layers"
                )
        return first

    def pixels(self, virtual: str, role: str) -> np.ndarray:
        p, name = self.names[virtual]
        image = self.images[p]
        channel = image.channel(name)
        if channel.type() not in FLOAT_TYPES:
            raise FramesError(
                f"{image.path}: {role}: channel {name!r} is {channel.type().name}; expected a float channel "
                "(HALF or FLOAT)"
            )
        if channel.xSampling != 1 or channel.ySampling != 1:
            raise FramesError(
                f"{image.path}: {role}: channel {name!r} is subsampled; expected full resolution"
            )
        return channel.pixels


class ExrSource:
    """An EXR sequence as a frame source (see the module docstring).

    Args:
        path: a ``frame_####.exr`` pattern, a folder of EXR files or one EXR file.
        albedo: the albedo layer to read (e.g. ``DiffCol``), or None.
        layer_map: ``{role: layer}`` overrides.
        fov: the camera's horizontal field of view in degrees, needed when the depth is a distance along
            the ray (Mitsuba) to convert it to view depth.

    Raises:
        FramesError: see :func:`find_frames`; a missing or ambiguous layer; a size mismatch; frames whose
            channels differ from the first's; distance depth without ``fov``.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        albedo: str | None = None,
        layer_map: Mapping[str, str] | None = None,
        fov: float | None = None,
    ) -> None:
        self.path = Path(path)
        self._files = find_frames(self.path)
        self.frames = len(self._files)
        overrides = dict(layer_map or {})
        if albedo is not None:
            if overrides.get("albedo", albedo) != albedo:
                raise FramesError(f"--albedo {albedo!r} and --map albedo={overrides['albedo']!r} disagree")
            overrides["albedo"] = albedo
        first = _Frame(self._files[0], header_only=True)
        self.size = first.size()
        headers = [part.header for im in first.images.values() for part in im.parts]
        self.naming: Naming = detect_naming(headers, first.names)
        self.roles: dict[str, tuple[str, ...] | None] = {}
        for role in ROLES:
            self.roles[role] = resolve_role(
                role,
                self.naming,
                first.names,
                override=overrides.get(role),
                where=first.label,
                required=role in ("radiance", "depth", "normal") or role in overrides,
            )
        if self.naming.depth_kind == "distance" and fov is None:
            raise FramesError(
                f"{first.label}: depth {self.roles['depth'][0]!r} is a distance along the camera ray "
                f"({self.naming.name} naming); give --fov (the camera's horizontal field of view in degrees) "
                "to convert it to view depth"
            )
        self.fov = fov
        passes = {first.names[c][0] for c in self.roles["radiance"]}
        self._radiance_pass = passes.pop()
        for frame in self._files[1:]:
            other = _Frame(frame, header_only=True)
            if set(other.names) != set(first.names):
                missing = sorted(set(first.names) - set(other.names))
                extra = sorted(set(other.names) - set(first.names))
                detail = f"missing {', '.join(missing[:4])}" if missing else f"extra {', '.join(extra[:4])}"
                raise FramesError(f"{other.label}: channels differ from {first.label}: {detail}")
            if other.size() != self.size:
                h, w = other.size()
                want = f"{self.size[1]}x{self.size[0]}"
                raise FramesError(
                    f"{other.label}: size mismatch: {w}x{h}, expected {want} like {first.label}"
                )

    def _tensor(self, frame: _Frame, role: str) -> Tensor | None:
        names = self.roles[role]
        if names is None:
            return None
        planes = [frame.pixels(n, role).astype(np.float32, copy=False) for n in names]
        return torch.from_numpy(np.stack(planes))[None].contiguous()

    def __iter__(self) -> Iterator[InputFrame]:
        for index, files in enumerate(self._files):
            frame = _Frame(files, header_only=False)
            if frame.size() != self.size:  # a file replaced since the headers were read
                raise FramesError(f"{frame.label}: size changed while reading")
            radiance = self._tensor(frame, "radiance")
            depth = self._tensor(frame, "depth")
            empty = self.naming.no_geometry(depth)
            if self.naming.depth_kind == "distance":
                depth = distance_to_view_depth(depth, self.fov)
            depth = torch.where(empty, torch.inf, depth)
            normal = self._tensor(frame, "normal")
            motion = self._tensor(frame, "motion")
            if motion is not None:
                motion = self.naming.motion(motion)
            albedo = self._tensor(frame, "albedo")
            image = frame.images[self._radiance_pass]
            channels = [frame.names[c][1] for c in self.roles["radiance"]]
            yield InputFrame(
                index,
                files.number,
                radiance,
                depth,
                normal,
                motion,
                albedo,
                image.path.name,
                (image, channels),
            )

    def writer(self, out: Path, *, half: bool = False) -> _ExrWriter:
        out = Path(out)
        inputs = {p.parent.resolve() for f in self._files for p in f.files.values()}
        if out.resolve() in inputs:
            raise FramesError(f"{out}: the output folder holds the input frames; choose another --out")
        return _ExrWriter(out, half)


class _ExrWriter:
    def __init__(self, out: Path, half: bool) -> None:
        self.out, self.half, self.paths = out, half, []

    def write(self, frame: InputFrame, denoised: Tensor) -> None:
        image, channels = frame.payload
        values = denoised[0].detach().float().cpu().numpy()
        for c, name in enumerate(channels):
            part = image.part_of(name)
            old = part.channels[name]
            if self.half:
                pixels = np.clip(values[c], -FLOAT16_MAX, FLOAT16_MAX).astype(np.float16)
            else:
                dtype = old.pixels.dtype
                pixels = values[c].astype(dtype)
                if dtype == np.float16:
                    pixels = np.clip(values[c], -FLOAT16_MAX, FLOAT16_MAX).astype(np.float16)
            part.channels[name] = replaced_channel(old, np.ascontiguousarray(pixels))
        self.paths.append(write_exr(self.out / frame.name, image))

    def close(self) -> list[Path]:
        return list(self.paths)

    def abort(self) -> None:  # each frame file is complete or absent: nothing to undo
        pass
