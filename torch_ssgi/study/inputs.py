"""The study's synthetic inputs (G-buffer, temporal sequence) and the peers' guides."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from .options import PEER_FAR_DEPTH


def gbuffer(H: int, W: int, seed: int = 0) -> tuple[Tensor, Tensor, Tensor]:
    """Synthetic float32 G-buffer with a depth step and jitter (the blur benchmark's inputs)."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(1, 3, H, W, generator=g)
    xs = torch.arange(W).view(1, 1, 1, W).float()
    d = 1.0 + 0.5 * (xs > W / 2) + 0.02 * torch.rand(1, 1, H, W, generator=g)
    n = F.normalize(
        torch.randn(1, 3, H, W, generator=g) * 0.1 + torch.tensor([0, 0, 1.0]).view(1, 3, 1, 1), dim=1
    )
    return x, d, n


def peer_guides(d: Tensor, n: Tensor) -> tuple[Tensor, Tensor]:
    """The peers have no 'no geometry' policy: non-finite depth becomes far, non-finite normals zero."""
    d = torch.nan_to_num(d, nan=PEER_FAR_DEPTH, posinf=PEER_FAR_DEPTH, neginf=PEER_FAR_DEPTH)
    return d, torch.nan_to_num(n, nan=0.0, posinf=0.0, neginf=0.0)


def ximgproc():
    try:
        import cv2

        return cv2 if hasattr(cv2, "ximgproc") else None
    except ImportError:
        return None


def temporal_inputs(H: int, W: int, frames: int, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    base = torch.rand(1, 3, H, W, generator=g)
    d = 1.0 + torch.rand(1, 1, H, W, generator=g)
    n = F.normalize(
        torch.randn(1, 3, H, W, generator=g) * 0.1 + torch.tensor([0.0, 0, 1]).view(1, 3, 1, 1), dim=1
    )
    motion = 0.5 * torch.randn(1, 2, H, W, generator=g)
    xs = [base + 0.1 * torch.randn(1, 3, H, W, generator=g) for _ in range(frames)]
    return xs, d, n, motion
