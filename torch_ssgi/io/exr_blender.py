"""Writing frames as Blender Cycles writes them: a multi-layer, multi-part EXR, one part per pass.

``torch-ssgi simulate --format exr`` uses it, so a sample sequence reads exactly like a Blender render
(:mod:`torch_ssgi.io.conventions`, Blender column): view layer ``ViewLayer``; ``Combined`` R,G,B,A (alpha
1), ``Depth`` Z (view depth, ``1e10`` where there is no geometry), ``Normal`` X,Y,Z, ``Vector`` X,Y,Z,W
(X,Y: the motion to the previous frame, pixels, y up; Z,W, the motion to the next frame, are written as 0,
as torch_ssgi does not use them), ``Diffuse Color`` R,G,B; any extra pass (e.g. ``Reference``, the ground
truth) as R,G,B. Radiance passes are float16 like Blender's colour passes; data passes float32.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenEXR
import torch
from torch import Tensor

from .atomic import atomic_path
from .conventions import BLENDER_BACKGROUND_DEPTH

__all__ = ["VIEW_LAYER", "write_blender_frame"]

VIEW_LAYER = "ViewLayer"


def _planes(x: Tensor, dtype) -> list[np.ndarray]:
    return [np.ascontiguousarray(c, dtype=dtype) for c in x.detach().float().cpu()[0].numpy()]


def write_blender_frame(
    path: str | Path,
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    motion: Tensor | None = None,
    albedo: Tensor | None = None,
    *,
    extra: dict[str, Tensor] | None = None,
    frame: int | None = None,
) -> Path:
    """Writes one frame in Blender's multi-layer layout (see the module docstring), atomically.

    Args:
        path: the ``.exr`` file.
        radiance: ``(1, 3, H, W)``; depth ``(1, 1, H, W)`` view depth (non-finite: no geometry);
            normal ``(1, 3, H, W)``; motion ``(1, 2, H, W)`` backward, pixels, y down, or None;
            albedo ``(1, 3, H, W)`` or None.
        extra: more RGB passes ``{name: (1, 3, H, W)}``, written as float16.
        frame: the frame number for the ``Frame`` header attribute.

    Example:
        >>> import tempfile, os
        >>> path = os.path.join(tempfile.mkdtemp(), "frame_0001.exr")
        >>> x, d, n = torch.rand(1, 3, 4, 6), torch.full((1, 1, 4, 6), 2.0), torch.zeros(1, 3, 4, 6)
        >>> _ = write_blender_frame(path, x, d, n, torch.zeros(1, 2, 4, 6))
        >>> from torch_ssgi.io.exr import read_exr
        >>> [p.name for p in read_exr(path).parts]
        ['ViewLayer.Combined', 'ViewLayer.Depth', 'ViewLayer.Normal', 'ViewLayer.Vector']
    """
    H, W = radiance.shape[-2:]
    passes: list[tuple[str, dict[str, np.ndarray]]] = []
    rgb = _planes(radiance[:, :3], np.float16)
    passes.append(("Combined", {**dict(zip("RGB", rgb, strict=True)), "A": np.ones((H, W), np.float16)}))
    d = depth.detach().float().cpu()
    d = torch.where(torch.isfinite(d), d, BLENDER_BACKGROUND_DEPTH)
    passes.append(("Depth", {"Z": _planes(d, np.float32)[0]}))
    passes.append(("Normal", dict(zip("XYZ", _planes(normal, np.float32), strict=True))))
    if motion is not None:
        mx, my = _planes(motion, np.float32)
        zero = np.zeros((H, W), np.float32)
        passes.append(("Vector", {"X": mx, "Y": -my, "Z": zero, "W": zero.copy()}))
    if albedo is not None:
        passes.append(("Diffuse Color", dict(zip("RGB", _planes(albedo, np.float16), strict=True))))
    for name, value in (extra or {}).items():
        passes.append((name, dict(zip("RGB", _planes(value[:, :3], np.float16), strict=True))))
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, "Software": "torch-ssgi"}
    if frame is not None:
        header["Frame"] = str(frame)
    parts = []
    for name, channels in passes:
        layer = f"{VIEW_LAYER}.{name}"
        parts.append(OpenEXR.Part(dict(header), {f"{layer}.{c}": v for c, v in channels.items()}, layer))
    path = Path(path)
    with atomic_path(path) as tmp:
        OpenEXR.File(parts).write(str(tmp))
    return path
