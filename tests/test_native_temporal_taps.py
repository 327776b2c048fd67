"""The native moving kernel's two ways of reading the bilinear taps (torch_ssgi/native/temporal_lanes.h):
the window fetch (row loads and permutes, where a vector's taps span few rows and columns) and the gathers
(everywhere else). Both read the same elements, so the frames must be bitwise equal; the kernel's flag 16
turns the window fetch off. Inputs: smooth, jittered and divergent motion, taps off every edge, NaN motion,
narrow and odd widths, batches."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import needs_native

from torch_ssgi.native import temporal_op

pytestmark = needs_native

GATHERS_ONLY = 16  # the kernel's flag: no window fetch


def _moving(prev, x, motion, d, n, flags, threads=1):
    """One frame of the f32 moving kernel: ``(output, new slot)``."""
    B, C, H, W = x.shape
    G = C + (2 if flags & 8 else 0)
    out, slot = torch.empty(B, C, H, W), torch.full((B, G + 5, H, W), -1.0)
    params = torch.tensor([0.1, 0.1, 0.9, 2.0, 32.0])
    ptrs = [t.data_ptr() if t is not None else None for t in (prev, x, motion, d, n, out, slot)]
    rc = temporal_op._entry("moving", torch.float32)(*ptrs, B, C, H, W, params.data_ptr(), flags, threads)
    assert rc == 0
    return out, slot


def _bits(t):
    return t.contiguous().view(torch.int32)


def _scene(B, H, W, motion_kind, seed):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(B, 3, H, W, generator=g) * 2
    x[0, 1, H // 2, W // 3] = math.nan
    step = 0.5 * (torch.arange(W) >= W // 2).float().expand(B, 1, H, W)
    d = 1 + step + 0.02 * torch.rand(B, 1, H, W, generator=g)
    d[:, :, H // 3, W // 4] = math.inf
    n = torch.nn.functional.normalize(
        torch.rand(B, 3, H, W, generator=g) + torch.tensor([0, 0, 2.0]).view(1, 3, 1, 1), dim=1
    )
    n[:, :, : H // 4, : W // 5] = 0.0  # sky
    jitter = torch.randn(B, 2, H, W, generator=g)
    rows, cols = torch.meshgrid(torch.arange(H) - H / 2, torch.arange(W) - W / 2, indexing="ij")
    zoom = 0.1 * torch.stack([cols, rows])  # the taps of a vector stretched over more columns than lanes
    motion = {
        "jittered pan": 0.5 + 0.3 * jitter,
        "wide jitter": 1.5 * jitter,  # tap rows spanning more than the window's rows: gathers
        "uniform": torch.full((B, 2, H, W), -0.25),
        "off the right and bottom": torch.full((B, 2, H, W), 3.5) + 0.2 * jitter,
        "off the left and top": torch.full((B, 2, H, W), -2.75) + 0.2 * jitter,
        "far off screen": torch.full((B, 2, H, W), 1e6) * jitter.sign(),
        "zoom": zoom.expand(B, 2, H, W),
    }[motion_kind].clone()
    motion[-1, :, H // 2, W // 5] = math.nan
    return x, motion, d, n


def _history(x, d, n, flags, motion):
    """A full previous slot: the first frame's, then one more frame."""
    _, slot = _moving(None, x, motion, d, n, flags | GATHERS_ONLY)
    _, slot = _moving(slot, x.flip(3).contiguous(), motion, d, n, flags | GATHERS_ONLY)
    return slot


MOTIONS = [
    "jittered pan",
    "wide jitter",
    "uniform",
    "off the right and bottom",
    "off the left and top",
    "far off screen",
    "zoom",
]


@pytest.mark.parametrize("motion_kind", MOTIONS)
@pytest.mark.parametrize("flags", [1 | 2 | 4, 1 | 8, 2 | 4 | 8])  # clamp; moments; both, no history length
@pytest.mark.parametrize("size", [(2, 9, 53), (1, 17, 32), (1, 6, 47), (1, 5, 20), (1, 4, 130)])
def test_window_fetch_equals_gathers_bitwise(size, flags, motion_kind):
    B, H, W = size
    x, motion, d, n = _scene(B, H, W, motion_kind, seed=H * W)
    prev = _history(x, d, n, flags, motion)
    cur = torch.rand(x.shape, generator=torch.Generator().manual_seed(5))
    window = _moving(prev, cur, motion, d, n, flags)
    gathers = _moving(prev, cur, motion, d, n, flags | GATHERS_ONLY)
    for a, b in zip(window, gathers, strict=True):
        assert torch.equal(_bits(a), _bits(b))
    assert not torch.equal(_bits(window[1]), _bits(prev))  # the frame did something


def test_window_fetch_is_thread_count_independent():
    x, motion, d, n = _scene(2, 31, 70, "jittered pan", seed=2)
    prev = _history(x, d, n, 1 | 2 | 4, motion)
    one = _moving(prev, x, motion, d, n, 1 | 2 | 4, threads=1)
    many = _moving(prev, x, motion, d, n, 1 | 2 | 4, threads=3)
    for a, b in zip(one, many, strict=True):
        assert torch.equal(_bits(a), _bits(b))
