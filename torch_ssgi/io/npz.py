"""The ``.npz`` layout of G-buffer frames: ``torch-ssgi denoise`` reads it, ``torch-ssgi simulate`` writes it.

=========  ==========================  ==============================  ============================
key        one frame                   a sequence of T frames          meaning
=========  ==========================  ==============================  ============================
radiance   ``(C, H, W)``               ``(T, C, H, W)``                noisy SSGI signal, any C >= 1
depth      ``(H, W)`` or ``(1, H, W)``  ``(T, H, W)`` or ``(T, 1, H, W)``  linear view depth
normal     ``(3, H, W)``               ``(T, 3, H, W)``                normals (any length; 0 = sky)
motion     ``(2, H, W)``  (optional)   ``(T, 2, H, W)``  (optional)    backward motion, pixels, x y
=========  ==========================  ==============================  ============================

Channels first, like torch. ``radiance`` decides the layout: 3-D is one frame, 4-D a sequence with a
leading frame axis. Any real dtype is read and converted to float32. Depth ``inf``/NaN marks pixels without
geometry (see :mod:`torch_ssgi.bilateral`). Other keys are ignored (``simulate`` and ``render`` also write
``clean``, ``albedo`` and, with motion, ``valid``; ``render --emission`` writes ``emission``;
``torch-ssgi denoise --albedo albedo`` reads that key, same layout as ``radiance``). A file that is not a
zip archive is refused with a message naming it, before numpy would take it for a pickle.
:class:`NpzArrayWriter` writes one array frame by frame, so a long sequence is never held in memory twice.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from .atomic import temp_beside
from .errors import FramesError

__all__ = ["FramesError", "GBufferFrames", "NpzArrayWriter", "read_frames", "write_frames"]

REQUIRED_KEYS = ("radiance", "depth", "normal")


@dataclass
class GBufferFrames:
    """Frames as ``(T, C, H, W)`` float32 tensors (``T = 1`` for a single frame).

    Attributes:
        radiance ``(T, C, H, W)``, depth ``(T, 1, H, W)``, normal ``(T, 3, H, W)``, motion ``(T, 2, H, W)``
        or None; sequence: False when the file held one frame (3-D radiance).
    """

    radiance: Tensor
    depth: Tensor
    normal: Tensor
    motion: Tensor | None
    sequence: bool
    albedo: Tensor | None = None

    @property
    def frames(self) -> int:
        return self.radiance.shape[0]

    @property
    def has_motion(self) -> bool:
        """True when motion vectors are given and not all zero."""
        return self.motion is not None and bool((self.motion.abs() > 1e-6).any())


def _as_float(key: str, array: np.ndarray) -> Tensor:
    if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
        raise FramesError(f"{key}: expected a real-valued array, got dtype {array.dtype}")
    return torch.from_numpy(np.ascontiguousarray(array, dtype=np.float32))


def _shaped(
    key: str, t: Tensor, channels: int, sequence: bool, T: int, H: int, W: int, *, squeezable: bool = False
) -> Tensor:
    want = (T, channels, H, W) if sequence else (channels, H, W)
    shown = ("(T, " if sequence else "(") + f"{channels}, H, W)"
    given = tuple(t.shape)
    if squeezable and t.ndim == len(want) - 1:  # depth without its channel axis
        t = t.unsqueeze(-3)
    if tuple(t.shape) != want:
        alt = f" or {('(T, ' if sequence else '(')}H, W)" if squeezable else ""
        raise FramesError(f"{key}: expected shape {shown}{alt} = {want} to match radiance, got {given}")
    return t if sequence else t[None]


#: The first bytes of a zip archive (``numpy.savez`` writes one): a local file header, or an empty archive.
ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
NPY_MAGIC = b"\x93NUMPY"


def _check_zip_magic(path: Path) -> None:
    """Refuses a file that is not a zip archive before numpy reads it: numpy would take it for a pickle and
    answer with a message about ``allow_pickle`` that says nothing of what was expected."""
    with path.open("rb") as fh:
        head = fh.read(8)
    if head[:4] in ZIP_MAGIC:
        return
    if head[:6] == NPY_MAGIC:
        found = "a single .npy array"
    elif not head:
        found = "an empty file"
    else:
        found = f"a file starting with {head!r}"
    raise FramesError(
        f"{path}: cannot read as .npz: expected a zip archive of arrays (numpy.savez or savez_compressed, "
        f"keys radiance, depth, normal), got {found}"
    )


def read_frames(path: str | Path, *, albedo: str | None = None) -> GBufferFrames:
    """Reads and checks a ``.npz`` file in the layout above.

    Args:
        path: the ``.npz`` file.
        albedo: a key holding the albedo (layout of ``radiance``), or None (no albedo read).

    Raises:
        FramesError: missing file, not an npz, a missing key, a wrong shape or dtype.

    Example:
        >>> import tempfile, os
        >>> path = os.path.join(tempfile.mkdtemp(), "f.npz")
        >>> np.savez(path, radiance=np.ones((3, 4, 5)), depth=np.ones((4, 5)), normal=np.ones((3, 4, 5)))
        >>> frames = read_frames(path)
        >>> frames.radiance.shape, frames.depth.shape, frames.sequence
        (torch.Size([1, 3, 4, 5]), torch.Size([1, 1, 4, 5]), False)
    """
    path = Path(path)
    if not path.is_file():
        raise FramesError(f"{path}: file not found")
    _check_zip_magic(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise FramesError(f"{path}: cannot read as .npz: {err}") from None
    for key in REQUIRED_KEYS:
        if key not in arrays:
            found = ", ".join(sorted(arrays)) or "none"
            raise FramesError(
                f"{path}: missing key {key!r}; expected radiance, depth, normal "
                f"(motion optional), found {found}"
            )
    radiance = _as_float("radiance", arrays["radiance"])
    if radiance.ndim not in (3, 4):
        raise FramesError(f"radiance: expected shape (C, H, W) or (T, C, H, W), got {tuple(radiance.shape)}")
    sequence = radiance.ndim == 4
    if not sequence:
        radiance = radiance[None]
    T, C, H, W = radiance.shape
    if min(T, C, H, W) < 1:
        raise FramesError(f"radiance: expected non-empty axes, got shape {tuple(radiance.shape)}")
    depth = _shaped("depth", _as_float("depth", arrays["depth"]), 1, sequence, T, H, W, squeezable=True)
    normal = _shaped("normal", _as_float("normal", arrays["normal"]), 3, sequence, T, H, W)
    motion = None
    if "motion" in arrays:
        motion = _shaped("motion", _as_float("motion", arrays["motion"]), 2, sequence, T, H, W)
    albedo_t = None
    if albedo is not None:
        if albedo not in arrays:
            found = ", ".join(sorted(arrays)) or "none"
            raise FramesError(f"{path}: missing albedo key {albedo!r} (--albedo); found {found}")
        albedo_t = _shaped(albedo, _as_float(albedo, arrays[albedo]), C, sequence, T, H, W)
    return GBufferFrames(radiance, depth, normal, motion, sequence, albedo_t)


def write_frames(path: str | Path, **arrays: Tensor | np.ndarray) -> Path:
    """Writes tensors/arrays (``(T, C, H, W)`` or as given) to a compressed ``.npz``; creates the folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = {
        k: (v.detach().cpu().numpy() if isinstance(v, Tensor) else np.asarray(v)) for k, v in arrays.items()
    }
    np.savez_compressed(path, **out)
    return path


class NpzArrayWriter:
    """Writes one float32 array of a known shape into a compressed ``.npz``, one leading slice at a time.

    The array is streamed into the zip member (``zipfile`` with deflate, the format of
    :func:`numpy.savez_compressed`), under a temporary name that :meth:`close` renames to ``path``; a writer
    left unfinished (an exception inside the ``with`` block) leaves no file.

    Args:
        path: the ``.npz`` file to write.
        key: the array's name in the file.
        frames: how many slices :meth:`write` appends.
        frame_shape: each slice's shape.
        sequence: store ``(frames, *frame_shape)`` (True, default) or, for one frame, ``frame_shape``.

    Example:
        >>> import tempfile, os
        >>> path = os.path.join(tempfile.mkdtemp(), "d.npz")
        >>> with NpzArrayWriter(path, "denoised", 2, (3, 4, 5)) as w:
        ...     for t in range(2):
        ...         w.write(torch.full((3, 4, 5), float(t)))
        >>> np.load(path)["denoised"][:, 0, 0, 0]
        array([0., 1.], dtype=float32)
    """

    def __init__(
        self, path: str | Path, key: str, frames: int, frame_shape: tuple[int, ...], *, sequence: bool = True
    ) -> None:
        if not sequence and frames != 1:
            raise ValueError(f"frames: expected 1 without a frame axis (sequence=False), got {frames}")
        self.path, self.key = Path(path), key
        self.frame_shape = tuple(int(s) for s in frame_shape)
        self.shape = (int(frames), *self.frame_shape) if sequence else self.frame_shape
        self._slice_bytes = int(np.prod(self.frame_shape, dtype=np.int64)) * 4
        self._total = self._slice_bytes * int(frames)
        self._written = 0
        self._tmp = temp_beside(self.path)
        try:
            self._zip = zipfile.ZipFile(self._tmp, "w", compression=zipfile.ZIP_DEFLATED)
            self._member = self._zip.open(f"{key}.npy", "w", force_zip64=True)
            np.lib.format.write_array_header_1_0(
                self._member, {"descr": "<f4", "fortran_order": False, "shape": self.shape}
            )
        except BaseException:
            self._tmp.unlink(missing_ok=True)
            raise

    def write(self, value: Tensor | np.ndarray) -> None:
        """Appends one slice of shape ``frame_shape`` (converted to little-endian float32)."""
        array = value.detach().cpu().numpy() if isinstance(value, Tensor) else np.asarray(value)
        array = np.ascontiguousarray(array, dtype="<f4")
        if array.shape != self.frame_shape or self._written + array.nbytes > self._total:
            raise ValueError(f"{self.key}: expected a slice of shape {self.frame_shape}, got {array.shape}")
        self._member.write(array.tobytes())
        self._written += array.nbytes

    def close(self) -> Path:
        """Finishes the file and renames it into place; every slice must have been written."""
        if self._written != self._total:
            done = self._written // max(self._slice_bytes, 1)
            raise ValueError(
                f"{self.key}: {done} slices written, expected {self._total // self._slice_bytes}"
            )
        self._member.close()
        self._zip.close()
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drops the temporary file; ``path`` is left as it was."""
        for closer in (self._member.close, self._zip.close):
            try:
                closer()
            except Exception:  # noqa: BLE001 - the file is being discarded
                pass
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> NpzArrayWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
