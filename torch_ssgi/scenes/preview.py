"""Preview images: display-space panels (radiance, depth, normals, masks) and a labelled PNG grid."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from PIL import Image, ImageDraw
from torch import Tensor

from .metrics import display

__all__ = ["depth_panel", "mask_panel", "normal_panel", "radiance_panel", "save_grid"]

LABEL_HEIGHT = 16
MIN_PANEL_WIDTH = 192


def _to_uint8(img: Tensor) -> np.ndarray:
    """(1, 3, H, W) or (1, 1, H, W) in [0, 1] -> (H, W, 3) uint8."""
    x = img[0].detach().float().cpu().clamp(0, 1)
    if x.shape[0] == 1:
        x = x.expand(3, -1, -1)
    return (x.permute(1, 2, 0).numpy() * 255 + 0.5).astype(np.uint8)


def radiance_panel(radiance: Tensor, exposure: float) -> np.ndarray:
    """Radiance ``(1, 3, H, W)`` -> display RGB ``(H, W, 3)`` uint8 (see :func:`metrics.display`)."""
    return _to_uint8(display(radiance[:, :3], exposure))


def depth_panel(depth: Tensor) -> np.ndarray:
    """Depth ``(1, 1, H, W)`` -> grey, near = bright: log depth over its 1-99 % range; no geometry = black."""
    d = depth.detach().float()
    ok = torch.isfinite(d) & (d > 0)
    if not bool(ok.any()):
        return _to_uint8(torch.zeros_like(d))
    log_d = torch.where(ok, d, torch.ones_like(d)).log()
    values = log_d[ok]
    lo, hi = torch.quantile(values, 0.01), torch.quantile(values, 0.99)
    scaled = 1.0 - ((log_d - lo) / (hi - lo).clamp_min(1e-12)).clamp(0, 1) * 0.85
    return _to_uint8(torch.where(ok, scaled, torch.zeros_like(d)))


def normal_panel(normal: Tensor) -> np.ndarray:
    """Normals ``(1, 3, H, W)`` -> ``n * 0.5 + 0.5`` as RGB; zero-length normals black."""
    n = torch.nan_to_num(normal.detach().float())
    zero = n.abs().sum(dim=1, keepdim=True) == 0
    return _to_uint8(torch.where(zero, torch.zeros_like(n), n * 0.5 + 0.5))


def mask_panel(mask: Tensor) -> np.ndarray:
    """Bool mask ``(1, 1, H, W)`` -> white where True."""
    return _to_uint8(mask.float())


def save_grid(panels: list[tuple[str, np.ndarray]], path: Path) -> Path:
    """Writes the panels side by side with a label above each; small frames are upscaled (nearest)."""
    H, W = panels[0][1].shape[:2]
    scale = max(1, -(-MIN_PANEL_WIDTH // W))
    tiles = []
    for label, img in panels:
        big = Image.fromarray(img).resize((W * scale, H * scale), Image.NEAREST)
        tile = Image.new("RGB", (W * scale, H * scale + LABEL_HEIGHT), (24, 24, 24))
        tile.paste(big, (0, LABEL_HEIGHT))
        ImageDraw.Draw(tile).text((4, 2), label, fill=(230, 230, 230))
        tiles.append(tile)
    grid = Image.new("RGB", (sum(t.width for t in tiles), tiles[0].height), (24, 24, 24))
    x = 0
    for tile in tiles:
        grid.paste(tile, (x, 0))
        x += tile.width
    path.parent.mkdir(parents=True, exist_ok=True)
    grid.save(path)
    return path
