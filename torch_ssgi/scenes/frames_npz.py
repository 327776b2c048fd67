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
``clean``, ``albedo`` and, with motion, ``valid``; ``render --emission`` writes ``emission``).
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

__all__ = ["FramesError", "GBufferFrames", "read_frames", "write_frames"]

REQUIRED_KEYS = ("radiance", "depth", "normal")


class FramesError(ValueError):
    """The ``.npz`` file is missing, unreadable, or does not follow the layout; one line naming the key."""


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


def read_frames(path: str | Path) -> GBufferFrames:
    """Reads and checks a ``.npz`` file in the layout above.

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
    return GBufferFrames(radiance, depth, normal, motion, sequence)


def write_frames(path: str | Path, **arrays: Tensor | np.ndarray) -> Path:
    """Writes tensors/arrays (``(T, C, H, W)`` or as given) to a compressed ``.npz``; creates the folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = {
        k: (v.detach().cpu().numpy() if isinstance(v, Tensor) else np.asarray(v)) for k, v in arrays.items()
    }
    np.savez_compressed(path, **out)
    return path
