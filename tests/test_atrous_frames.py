"""The torch path's frame handling between passes: padded pass outputs read as views, and the sanitising
skipped for inputs known to be finite. Both must give the bits of the plain forms."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from conftest import make_gbuffer

import torch_ssgi.atrous as atrous_module
from torch_ssgi.atrous import _replicate_border_, _rows, atrous_filter
from torch_ssgi.atrous_prefilter import _sum121
from torch_ssgi.bilateral import _padded_rows

OPTIONS = [
    {},
    {"passes": 4, "kernel_size": 3, "depth_step_power": 2.0, "prefilter_luminance": True},
    {"passes": 3, "kernel_size": 5, "sigma_luminance": None},
]


@pytest.mark.parametrize("pad", [1, 3, 8])
def test_replicated_border_is_replicate_padding(pad):
    t = torch.randn(2, 3, 7, 11)
    buf = torch.full((2, 3, 7 + 2 * pad, 11 + 2 * pad), math.nan)
    buf[:, :, pad : pad + 7, pad : pad + 11] = t
    _replicate_border_(buf, pad)
    assert torch.equal(buf, F.pad(t, (pad, pad, pad, pad), mode="replicate"))


@pytest.mark.parametrize(("y0", "y1", "r"), [(0, 3, 2), (2, 7, 4), (5, 7, 1), (0, 7, 0)])
def test_rows_of_a_padded_frame_are_the_padded_rows(y0, y1, r):
    t = torch.randn(1, 2, 7, 9)
    pad = 4
    padded = F.pad(t, (pad, pad, pad, pad), mode="replicate")
    want = _padded_rows(t, y0, y1, r, torch.float32)
    assert torch.equal(_rows(padded, pad, y0, y1, r, torch.float32), want)
    assert torch.equal(_rows(t, 0, y0, y1, r, torch.float32), want)


def test_sum121_of_a_padded_frame_is_that_of_the_frame():
    v = torch.rand(2, 1, 6, 10)
    padded = F.pad(v, (3, 3, 3, 3), mode="replicate")
    assert torch.equal(_sum121(padded, 3), _sum121(v))


@pytest.mark.parametrize("kw", OPTIONS)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float16])
def test_finite_shortcut_and_padded_passes_give_the_plain_bits(monkeypatch, kw, dtype):
    x, d, n = (t.to(dtype) for t in make_gbuffer(2, 3, 21, 34, seed=4))
    d[0, :, :3, :4] = math.inf  # no geometry there: kept, gives no weight
    ex = torch.zeros(2, 1, 21, 34, dtype=torch.bool)
    ex[1, :, 5:8, 9:12] = True
    with torch.no_grad():
        fast = atrous_filter(x, d, n, exclude=ex, return_variance=True, strategy="fused", **kw)
        # The sanitising every pass did before: known_finite never answers, no pass output is padded.
        monkeypatch.setattr(atrous_module, "known_finite", lambda t: False)
        monkeypatch.setattr(atrous_module, "_replicate_border_", _fail)
        real_pass = atrous_module._pass
        monkeypatch.setattr(atrous_module, "_pass", lambda *a, **k: real_pass(*a, **{**k, "pad_out": 0}))
        plain = atrous_filter(x, d, n, exclude=ex, return_variance=True, strategy="fused", **kw)
    assert torch.equal(fast[0], plain[0])
    assert (fast[1] is None and plain[1] is None) or torch.equal(fast[1], plain[1])


def _fail(*args):
    raise AssertionError("no pass output should be padded")


@pytest.mark.parametrize("kw", OPTIONS)
@pytest.mark.parametrize("grad", [False, True])
def test_row_tiles_give_the_bits_of_one_tile(monkeypatch, kw, grad):
    x, d, n = make_gbuffer(2, 3, 19, 23, seed=6)
    x[0, :, 4, 5] = math.nan  # healed from its neighbours, tile edges or not
    with torch.set_grad_enabled(grad):
        one = atrous_filter(x.requires_grad_(grad), d, n, return_variance=True, strategy="fused", **kw)
        for pixels in (2 * 23, 3 * 2 * 23 + 1, 7 * 2 * 23):  # 1, 3 and 7 rows per tile
            monkeypatch.setattr(atrous_module, "ATROUS_TILE_PIXELS", pixels)
            tiled = atrous_filter(x, d, n, return_variance=True, strategy="fused", **kw)
            assert torch.equal(tiled[0], one[0])
            assert (tiled[1] is None and one[1] is None) or torch.equal(tiled[1], one[1])


@pytest.mark.parametrize("dtype", [torch.float32, torch.float16])
def test_outputs_without_a_graph_can_join_one_later(dtype):
    # The passes run in inference mode; what they return must be ordinary tensors all the same.
    x, d, n = (t.to(dtype) for t in make_gbuffer(1, 3, 9, 13))
    with torch.no_grad():
        out, var = atrous_filter(x, d, n, return_variance=True, strategy="fused")
    assert not out.is_inference() and not var.is_inference()
    assert out.dtype == dtype and var.dtype == torch.float32
    w = torch.ones(13, requires_grad=True)
    (out.float() * w).sum().add((var * w).sum()).backward()
    assert w.grad is not None and torch.isfinite(w.grad).all()
    with torch.inference_mode():  # the caller's own inference mode: its tensors, as it asked
        assert atrous_filter(x, d, n, strategy="fused").is_inference()
