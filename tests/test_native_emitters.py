"""Tests for torch_ssgi.native.emitters_op: the C++ kernel behind ``find_emitters(strategy="native")``.

The kernel's contract is the torch path's mask bit for bit: checked on frames with lights on the borders,
rims at ``L/2``, noisy bright surfaces, invalid pixels, subsampled levels, batches, dtypes, threads; plus
its limits, what ``"auto"`` does with them, and the custom operator.
"""

from __future__ import annotations

import math

import pytest
import torch
from conftest import make_gbuffer, needs_native

from torch_ssgi.emitters import LEVEL_SAMPLES, FindEmitters, emitters_path, find_emitters
from torch_ssgi.native.emitters_op import emitters_native

pytestmark = needs_native


def _scene(B=2, H=23, W=31, seed=0, dtype=torch.float32):
    g = torch.Generator().manual_seed(seed)
    x, d, n = make_gbuffer(B, 3, H, W, seed=seed)
    x = x * 0.1 + 0.1
    x[:, :, 0:4, 0:5] = 40.0
    x[:, :, H // 2 : H // 2 + 4, W - 4 :] = 25.0
    x[:, :, H // 2 - 1, W - 5 :] = 12.5
    x[:, :, H - 6 : H - 1, 5:12] = 20.0 + 40.0 * torch.rand(B, 1, 5, 7, generator=g)
    x[0, 1, 1, 1] = math.nan
    d[-1, :, H // 2 + 1, W - 2] = math.inf
    n[0, :, 3, 3] = math.nan
    return x.to(dtype), d.to(dtype), n.to(dtype)


def _both(x, d, n, **kw):
    return find_emitters(x, d, n, strategy="native", **kw), find_emitters(x, d, n, strategy="torch", **kw)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize(
    "kw", [{}, {"min_neighbours": 0}, {"min_neighbours": 8}, {"ratio": 2.0, "tolerance": 0.5}, {"ratio": 1e6}]
)
def test_same_mask_as_the_torch_path(seed, kw):
    a, b = _both(*_scene(seed=seed, H=19 + seed, W=29 + 3 * seed), **kw)
    assert a.dtype == torch.bool and a.shape == b.shape
    assert torch.equal(a, b)


def test_heavy_tailed_noise_odd_sizes():
    # Many bright pixels, some alike by chance: every branch of the neighbour test, vector tails included.
    for s in range(6):
        g = torch.Generator().manual_seed(s)
        H, W = 17 + s, 41 + 5 * s
        x = torch.rand(2, 3, H, W, generator=g) ** 8 * 1000
        d, n = torch.ones(2, 1, H, W), torch.zeros(2, 3, H, W)
        n[:, 2] = 1
        for kw in ({"ratio": 2.0, "tolerance": 0.5}, {"ratio": 1.0, "tolerance": 0.01}):
            assert torch.equal(*_both(x, d, n, **kw)), (s, kw)


def test_subsampled_level_and_dark_frames():
    H, W = 300, 400
    assert H * W > LEVEL_SAMPLES
    x, d, n = make_gbuffer(1, 3, H, W)
    x = x * 0.1 + 0.1
    x[:, :, 100:110, 200:230] = 50.0
    a, b = _both(x, d, n)
    assert torch.equal(a, b) and a.sum() == 300
    z = torch.zeros_like(x)
    z[:, :, 100:110, 200:230] = 50.0
    assert torch.equal(*_both(z, d, n)) and not find_emitters(z, d, n, strategy="native").any()
    assert not find_emitters(torch.zeros_like(x), d, n, strategy="native").any()
    nan = torch.full_like(x, math.nan)
    assert not find_emitters(nan, d, n, strategy="native").any()


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float32])
def test_dtypes_and_non_contiguous(dtype):
    x, d, n = _scene(dtype=dtype)
    assert torch.equal(*_both(x, d, n))
    xs, ds, ns = (torch.cat([t, t], dim=3)[..., ::2] for t in (x, d, n))
    assert not xs.is_contiguous()
    want = find_emitters(*(t.contiguous() for t in (xs, ds, ns)), strategy="torch")
    assert torch.equal(find_emitters(xs, ds, ns, strategy="native"), want)


def test_threads_do_not_change_the_mask():
    x, d, n = _scene(B=1, H=64, W=48)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = find_emitters(x, d, n, strategy="native")
        torch.set_num_threads(max(2, before))
        assert torch.equal(find_emitters(x, d, n, strategy="native"), one)
    finally:
        torch.set_num_threads(before)


def test_limits_and_auto():
    x, d, n = _scene()
    with pytest.raises(ValueError, match="radiance: strategy='native' computes in float32, got float64"):
        find_emitters(x.double(), d.double(), n.double(), strategy="native")
    with pytest.raises(ValueError, match="radiance: strategy='native' reads 3 channels"):
        find_emitters(x[:, :1], d, n, strategy="native")
    with pytest.raises(ValueError, match="strategy: expected one of"):
        find_emitters(x, d, n, strategy="fused")
    assert emitters_path("auto", x) == "native"
    assert emitters_path("auto", x.double()) == "torch" and emitters_path("auto", x[:, :2]) == "torch"
    assert emitters_path("auto", x.requires_grad_()) == "native"  # a bool mask: no gradient to keep
    mod = FindEmitters(strategy="native")
    assert "strategy='native'" in repr(mod) and torch.equal(mod(x, d, n), find_emitters(x, d, n))


def _pair_told_apart_by_rounding():
    """Two pixels ``(2, 3)`` whose luminances are equal rounded once (fma) and differ rounded twice."""
    k = torch.arange(16, dtype=torch.float32)
    grid = torch.stack(torch.meshgrid(k, k, k, indexing="ij"), dim=-1).reshape(-1, 3)
    px = 1000.0 + grid * 2.0**-14  # neighbouring floats around 1000
    x = px.T.reshape(1, 3, 1, -1)
    once = torch.mul(x[:, 0:1], 0.2126).add_(x[:, 1:2], alpha=0.7152).add_(x[:, 2:3], alpha=0.0722).flatten()
    twice = ((x[:, 0:1] * 0.2126 + x[:, 1:2] * 0.7152) + x[:, 2:3] * 0.0722).flatten()
    for i in range(px.shape[0]):
        j = ((once == once[i]) & (twice != twice[i])).nonzero()
        if j.numel():
            return torch.stack([px[i], px[int(j[0])]])
    raise AssertionError("no pair found")


def test_luminance_rounded_as_torch_rounds_it(monkeypatch):
    # The kernel rounds the luminance as this torch build's add(alpha=) does (once with fma); on a build
    # that rounds twice it rounds twice too. A pair of pixels alike under one rounding and not the other,
    # with a tolerance below one ulp, tells them apart.
    from test_emitters import _dense_rule

    import torch_ssgi.native.emitters_op as op

    real = op.torch_add_fuses()
    pair = _pair_told_apart_by_rounding()
    x = torch.full((1, 3, 5, 6), 0.1)
    x[0, :, 2, 2], x[0, :, 2, 3] = pair[0], pair[1]
    d, n = torch.ones(1, 1, 5, 6), torch.zeros(1, 3, 5, 6)
    n[:, 2] = 1
    kw = {"min_neighbours": 1, "tolerance": 1e-9}
    for fused in (True, False):
        monkeypatch.setattr(op, "torch_add_fuses", lambda fused=fused: fused)
        got = find_emitters(x, d, n, strategy="native", **kw)
        assert torch.equal(got, _dense_rule(x, d, n, fused=fused, **kw))
        assert int(got.sum()) == (2 if fused else 0)
    want = _dense_rule(x, d, n, fused=real, **kw)
    assert torch.equal(find_emitters(x, d, n, strategy="torch", **kw), want)


def test_custom_op():
    x, d, n = _scene()
    torch.library.opcheck(emitters_native, (x, d, n, 1, 64.0, 2, 1e-3))
    compiled = torch.compile(lambda a, b, c: find_emitters(a, b, c, strategy="native"), fullgraph=True)
    assert torch.equal(compiled(x, d, n), find_emitters(x, d, n, strategy="torch"))


def test_segment_op_threads_and_custom_op():
    from torch_ssgi.emitter_rim import find_segment
    from torch_ssgi.native.emitters_op import emitter_segment_native

    g = torch.Generator().manual_seed(1)
    x = torch.rand(1, 3, 260, 270, generator=g) ** 8 * 1000  # a segment over most of the frame: bands
    d, n = torch.ones(1, 1, 260, 270), torch.zeros(1, 3, 260, 270)
    n[:, 2] = 1
    kw = {"ratio": 2.0, "tolerance": 0.5, "strategy": "native"}
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = find_segment(x, d, n, **kw)
        torch.set_num_threads(max(3, before))
        many = find_segment(x, d, n, **kw)
    finally:
        torch.set_num_threads(before)
    assert torch.equal(one.segment, many.segment) and one.box == many.box and one.segment.sum() > 10000
    assert torch.equal(many.segment, find_segment(x, d, n, **{**kw, "strategy": "torch"}).segment)
    xs, ds, ns = _scene()
    torch.library.opcheck(emitter_segment_native, (xs, ds, ns, 1, 64.0, 2, 1e-3, 1, 8))
    # The box is read on the host: the call runs eagerly inside a compiled function.
    compiled = torch.compile(lambda a, b, c: find_segment(a, b, c, strategy="native").segment)
    assert torch.equal(compiled(xs, ds, ns), find_segment(xs, ds, ns, strategy="torch").segment)


@pytest.mark.parametrize("seed", range(4))
def test_level_is_the_torch_median(seed):
    # ratio 1 and no neighbour test: the mask is "above the level", so a level one sample off changes it.
    # Negative, zero, repeated and invalid samples; an odd and an even count; a level <= 0 (the positive
    # median then), subsampled frames (stride 2).
    g = torch.Generator().manual_seed(seed)
    for H, W in ((13, 17), (14, 18), (300, 301)):
        x = torch.randn(2, 3, H, W, generator=g)
        x[:, :, ::3] = 0.0
        x[0, :, :, ::4] = x[0, :, :1, ::4]  # repeated values
        x[1] = x[1].abs() * (seed - 1.5)  # image 1: all <= 0 or all >= 0
        x[0, 2, 1, 1] = math.nan
        d, n = torch.ones(2, 1, H, W), torch.zeros(2, 3, H, W)
        n[:, 2] = 1
        d[1, :, 2, 3] = math.inf
        kw = {"ratio": 1.0, "min_neighbours": 0}
        a, b = _both(x, d, n, **kw)
        assert torch.equal(a, b), (seed, H, W)
        assert 0 < int(a[0].sum()) < H * W // 2 + 1
