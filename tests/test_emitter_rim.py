"""Tests for torch_ssgi.emitter_rim: a light and its rim filtered among themselves."""

from __future__ import annotations

import pytest
import torch
from conftest import NATIVE, make_gbuffer

from torch_ssgi.atrous import atrous_filter
from torch_ssgi.emitter_rim import (
    EMITTER_RIM,
    EVIDENCE_REACH,
    TILE,
    EmitterSegment,
    FilterAmong,
    _tiles,
    emitter_segment,
    filter_among,
    find_segment,
)
from torch_ssgi.emitters import FindEmitters, bright_at, find_emitters


def _lit(B=1, H=13, W=19, dtype=torch.float32):
    """A noisy room with a 3x4 light at 40 whose rim holds 2-spp coverage values (0, 20, 40)."""
    x, d, n = make_gbuffer(B, 3, H, W, dtype=dtype)
    x = x * 0.1 + 0.1
    x[:, :, 4:7, 6:10] = 40.0
    x[:, :, 3, 5:11] = torch.tensor([0.0, 20.0, 40.0, 0.0, 20.0, 20.0], dtype=dtype)
    m = torch.zeros(B, 1, H, W, dtype=torch.bool)
    m[:, :, 4:7, 6:10] = True
    return x, d, n, m


def test_segment_dilates_within_the_image():
    m = torch.zeros(2, 1, 7, 9, dtype=torch.bool)
    m[0, 0, 0, 0] = True  # a corner: the dilation is clipped
    m[1, 0, 3, 4] = True
    s = emitter_segment(m)
    assert s.shape == m.shape and s.dtype == torch.bool
    assert int(s[0].sum()) == 4 and int(s[1].sum()) == 9
    assert bool(s[1, 0, 2:5, 3:6].all()) and int(emitter_segment(m, rim=2)[1].sum()) == 25
    assert torch.equal(emitter_segment(m, rim=0), m) and emitter_segment(m, rim=0) is not m
    assert not emitter_segment(torch.zeros_like(m)).any()


def test_segment_matches_a_full_frame_max_pool():
    g = torch.Generator().manual_seed(3)
    m = torch.rand(2, 1, 15, 21, generator=g) > 0.97
    for rim in (1, 2, 3):
        want = torch.nn.functional.max_pool2d(m.float(), 2 * rim + 1, 1, rim) > 0
        assert torch.equal(emitter_segment(m, rim), want)


def test_filter_among_reads_and_writes_the_segment_only():
    x, d, n, m = _lit()
    s = emitter_segment(m)
    out = filter_among(x, d, n, s)
    assert torch.equal(out[~s.expand_as(x)], x[~s.expand_as(x)])  # the room is untouched
    # Inside the segment: the one-pass filter with every tap outside it weighted 0 (the room's values
    # changed arbitrarily make no difference).
    y = torch.where(s, x, torch.full_like(x, 1e4))
    assert torch.allclose(filter_among(y, d, n, s)[s.expand_as(x)], out[s.expand_as(x)])
    full = atrous_filter(x, d, n, exclude=~s, passes=1, kernel_size=3, sigma_luminance=None)
    assert torch.allclose(out, torch.where(s, full, x), rtol=1e-6, atol=1e-6)
    # The rim's coverage noise is averaged: the 0 and 40 pixels of the rim row move toward each other.
    assert 0.0 < out[0, 0, 3, 5] < 40.0 and out[0, 0, 3, 7] < 40.0


def test_empty_segment_is_the_identity():
    x, d, n, m = _lit()
    assert filter_among(x, d, n, torch.zeros_like(m)) is x


@pytest.mark.parametrize("strategy", ["fused", "native"])
def test_strategies_agree(strategy):
    x, d, n, m = _lit(B=2, H=11, W=17)
    s = emitter_segment(m)
    ref = filter_among(x.double(), d.double(), n.double(), s, strategy="fused").float()
    assert torch.allclose(filter_among(x, d, n, s, strategy=strategy), ref, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float32, torch.float64])
def test_dtypes(dtype):
    x, d, n, m = _lit(dtype=dtype)
    out = filter_among(x, d, n, emitter_segment(m))
    assert out.dtype == dtype and out.shape == x.shape
    ref = filter_among(x.float(), d.float(), n.float(), emitter_segment(m))
    tol = 1e-5 if dtype in (torch.float32, torch.float64) else 0.5
    assert torch.allclose(out.float(), ref, atol=tol, rtol=0.02)


def test_non_contiguous_and_odd_sizes():
    x, d, n, m = _lit(H=9, W=23)
    s = emitter_segment(m)
    xt, dt, nt = (t.transpose(2, 3).contiguous().transpose(2, 3) for t in (x, d, n))
    assert torch.allclose(filter_among(xt, dt, nt, s), filter_among(x, d, n, s))


def test_gradcheck():
    x, d, n = make_gbuffer(1, 1, 6, 7)
    x[:, :, 2:4, 2:5] = 40.0
    m = torch.zeros(1, 1, 6, 7, dtype=torch.bool)
    m[:, :, 2:4, 2:5] = True
    s = emitter_segment(m)
    xg = x.double().requires_grad_()
    assert torch.autograd.gradcheck(lambda t: filter_among(t, d.double(), n.double(), s), (xg,))


def test_module_matches_function():
    x, d, n, m = _lit()
    f = FilterAmong(rim=2, sigma_spatial=1.0)
    want = filter_among(x, d, n, emitter_segment(m, 2), sigma_spatial=1.0)
    assert torch.equal(f(x, d, n, f.segment(m)), want)
    assert torch.equal(f(x.clone(), d, n, f.segment(m), inplace=True), want)
    assert "rim=2" in repr(f) and FilterAmong().rim == EMITTER_RIM


def test_bad_input():
    x, d, n, m = _lit()
    with pytest.raises(ValueError, match=r"rim: expected an int >= 0, got -1"):
        emitter_segment(m, -1)
    with pytest.raises(ValueError, match="rim: expected an int"):
        FilterAmong(rim=True)
    with pytest.raises(ValueError, match=r"mask: expected a bool tensor of shape \(B, 1, H, W\)"):
        emitter_segment(m.float())
    with pytest.raises(TypeError, match="segment: expected a bool tensor"):
        filter_among(x, d, n, m.float())
    with pytest.raises(ValueError, match="kernel_size"):
        filter_among(x, d, n, m, kernel_size=2)
    with pytest.raises(ValueError, match=r"segment: expected shape \(1, 1, 13, 19\)"):
        filter_among(x, d, n, m[:, :, :5])


@pytest.mark.parametrize("strategy", ["fused", NATIVE])
def test_sparse_tiles_match_the_whole_frame(strategy):
    # Lights far apart in a frame not a multiple of the tile (the last tiles overlap the ones before):
    # the tiled pass equals the one pass over the whole frame with every pixel outside the segment excluded.
    x, d, n = make_gbuffer(2, 3, 83, 101, seed=4)
    x = x * 0.1 + 0.1
    m = torch.zeros(2, 1, 83, 101, dtype=torch.bool)
    for b, (y, xx) in enumerate([(0, 0), (40, 50)]):
        m[b, :, y : y + 3, xx : xx + 4] = True
    m[0, :, 79:83, 97:101] = True  # the bottom-right corner
    m[1, :, 81:83, 3:9] = True
    x = torch.where(m, torch.full_like(x, 40.0), x)
    s = emitter_segment(m)
    tb, *_ = _tiles(s, TILE, TILE)
    assert tb.numel() == 4  # the sparse path runs (its tiles cover less than the bounding box)
    kw = dict(passes=1, kernel_size=3, sigma_luminance=None, strategy=strategy)
    full = atrous_filter(x, d, n, exclude=~s, **kw)
    got = filter_among(x, d, n, s, strategy=strategy)
    torch.testing.assert_close(got, torch.where(s, full, x), rtol=1e-6, atol=1e-6)
    inplace = x.clone()
    assert FilterAmong(strategy=strategy)(inplace, d, n, s, inplace=True) is inplace
    torch.testing.assert_close(inplace, got, rtol=0, atol=0)


def test_the_rim_joins_where_it_shows_coverage():
    m = torch.zeros(1, 1, 9, 30, dtype=torch.bool)
    m[:, :, 3:6, 2:28] = True  # a long light
    ring = emitter_segment(m) & ~m
    none = emitter_segment(m, bright=torch.zeros_like(m))
    assert torch.equal(none, m)  # all-or-nothing edges: the light keeps to itself
    hit = torch.zeros_like(m)
    hit[0, 0, 2, 3] = True  # one partial pixel above the light's left end
    s = emitter_segment(m, bright=hit, reach=4)
    joined = s & ~m
    assert bool(joined[0, 0, 2, 1:8].all()) and not joined[0, 0, :, 8:].any()  # within 4 pixels of it
    assert torch.equal(emitter_segment(m, bright=hit, reach=40), emitter_segment(m))
    assert torch.equal(emitter_segment(m, bright=hit | ~ring, reach=0), m | (ring & hit))  # read on the ring


def test_bright_at_is_find_emitters_without_neighbours():
    x, d, n, m = _lit(B=2)
    x[1, :, 0, 0] = float("nan")
    where = torch.ones_like(m)
    where[:, :, ::2] = False
    want = find_emitters(x, d, n, min_neighbours=0) & where
    assert torch.equal(bright_at(x, d, n, where), want)
    assert not bright_at(x, d, n, torch.zeros_like(m)).any()
    assert torch.equal(bright_at(x, d, n, where, ratio=1e6), torch.zeros_like(m))


def test_module_segment_reads_the_frame():
    x, d, n, m = _lit()
    f = FilterAmong()
    ring = emitter_segment(m) & ~m
    s = f.segment(m, x, d, n)
    assert torch.equal(s, m | (ring & emitter_segment(ring & bright_at(x, d, n, ring), EVIDENCE_REACH)))
    assert bool((s & ~m).any())  # the rim's 2-spp row (0, L/2, L) is evidence
    x2 = torch.where(ring, torch.full_like(x, 0.1), x)
    assert torch.equal(f.segment(m, x2, d, n), m)  # a clean edge
    assert "reach=8" in repr(f)
    with pytest.raises(ValueError, match="reach: expected an int >= 0, got -1"):
        FilterAmong(reach=-1)
    with pytest.raises(ValueError, match="reach: expected an int >= 0"):
        emitter_segment(m, bright=m, reach=-2)
    with pytest.raises(ValueError, match=r"bright: expected shape \(1, 1, 13, 19\)"):
        emitter_segment(m, bright=m[:, :, :4])


# ---- find_segment: the emitters and their segment in one call ----------------------------------------------


def _rimmed(B=2, H=29, W=37, seed=0):
    """Lights on the borders and inside, rims at 2 spp, a noisy bright patch, invalid pixels."""
    g = torch.Generator().manual_seed(seed)
    x, d, n = make_gbuffer(B, 3, H, W, seed=seed)
    x = x * 0.1 + 0.1
    x[:, :, 0:4, 0:5] = 40.0
    x[:, :, 4, 0:6] = torch.tensor([20.0, 0.0, 40.0, 20.0, 0.0, 20.0])  # coverage evidence below it
    x[:, :, H // 2 : H // 2 + 4, W - 4 :] = 25.0
    x[:, :, H // 2 - 1, W - 5 :] = 12.5
    x[:, :, H - 6 : H - 1, 5:12] = 20.0 + 40.0 * torch.rand(B, 1, 5, 7, generator=g)
    x[0, 1, 1, 1] = float("nan")
    x[-1, :, 4, 2] = float("inf")
    d[-1, :, H // 2 + 1, W - 2] = float("inf")
    n[0, :, 3, 3] = float("nan")
    return x, d, n


def _reference(x, d, n, rim, reach, **kw):
    """The two public calls find_segment stands for: find_emitters, then the module's segment of the frame."""
    mask = find_emitters(x, d, n, strategy="torch", **kw)
    f = FilterAmong(rim, reach=reach)
    return mask, f.segment(mask, x, d, n, kw.get("ratio", 64.0))


def _box_of(s):
    if not s.any():
        return None
    rows, cols = s.any(dim=3).any(dim=0).view(-1).nonzero(), s.any(dim=2).any(dim=0).view(-1).nonzero()
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


@pytest.mark.parametrize("strategy", ["torch", NATIVE])
@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize(
    "kw",
    [{}, {"rim": 0}, {"rim": 2, "reach": 3}, {"reach": 0}, {"rim": 5, "reach": 40}, {"min_neighbours": 0}],
)
def test_find_segment_is_find_emitters_then_segment(strategy, seed, kw):
    x, d, n = _rimmed(H=29 + seed, W=37 + 2 * seed, seed=seed)
    rim, reach = kw.get("rim", EMITTER_RIM), kw.get("reach", EVIDENCE_REACH)
    rest = {k: v for k, v in kw.items() if k not in ("rim", "reach")}
    mask, want = _reference(x, d, n, rim, reach, **rest)
    got = find_segment(x, d, n, rim=rim, reach=reach, strategy=strategy, **rest)
    assert isinstance(got, EmitterSegment)
    assert got.segment.dtype == torch.bool and got.segment.shape == (2, 1, x.shape[2], x.shape[3])
    assert torch.equal(got.emitters, mask) and torch.equal(got.segment, want)
    assert got.box == _box_of(want)
    assert (want & ~mask).any() or rim == 0 or "min_neighbours" in kw  # the rim joins somewhere


@pytest.mark.parametrize("strategy", ["torch", NATIVE])
def test_find_segment_hard_frames(strategy):
    x, d, n = _rimmed()
    for frame in (torch.zeros_like(x), torch.full_like(x, float("nan")), x * 0.0 + 0.5):
        got = find_segment(frame, d, n, strategy=strategy)
        assert not got.segment.any() and not got.emitters.any() and got.box is None
    # Missing geometry under a light: those pixels are not bright, the rest of the light is found.
    d2, n2 = d.clone(), n.clone()
    d2[:, :, 1, 1] = float("nan")
    n2[:, :, 2, 2] = 0.0  # a zero normal is geometry (finite): found as the torch path finds it
    mask, want = _reference(x, d2, n2, EMITTER_RIM, EVIDENCE_REACH)
    got = find_segment(x, d2, n2, strategy=strategy)
    assert torch.equal(got.segment, want) and not got.emitters[:, :, 1, 1].any()
    # Heavy-tailed noise, a low ratio: many bright pixels, many lights, a segment over most of the frame
    # (the kernel's threaded bands).
    g = torch.Generator().manual_seed(3)
    big = torch.rand(1, 3, 300, 301, generator=g) ** 8 * 1000
    db, nb = torch.ones(1, 1, 300, 301), torch.zeros(1, 3, 300, 301)
    nb[:, 2] = 1
    kw = {"ratio": 2.0, "tolerance": 0.5}
    mask, want = _reference(big, db, nb, EMITTER_RIM, EVIDENCE_REACH, **kw)
    got = find_segment(big, db, nb, strategy=strategy, **kw)
    assert torch.equal(got.segment, want) and torch.equal(got.emitters, mask) and got.box == _box_of(want)
    assert want.sum() > 10000


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float64])
def test_find_segment_dtypes_and_non_contiguous(dtype):
    x, d, n = (t.to(dtype) for t in _rimmed())
    mask, want = _reference(x, d, n, EMITTER_RIM, EVIDENCE_REACH)
    assert torch.equal(find_segment(x, d, n).segment, want)
    xs, ds, ns = (torch.cat([t, t], dim=3)[..., ::2] for t in (x, d, n))
    assert not xs.is_contiguous()
    want = _reference(*(t.contiguous() for t in (xs, ds, ns)), EMITTER_RIM, EVIDENCE_REACH)[1]
    assert torch.equal(find_segment(xs, ds, ns).segment, want)


def test_find_segment_bad_input():
    x, d, n = _rimmed()
    with pytest.raises(ValueError, match="rim: expected an int >= 0, got -1"):
        find_segment(x, d, n, rim=-1)
    with pytest.raises(ValueError, match="reach: expected an int >= 0, got 1.5"):
        find_segment(x, d, n, reach=1.5)
    with pytest.raises(ValueError, match="min_neighbours: expected an int in"):
        find_segment(x, d, n, min_neighbours=9)
    with pytest.raises(ValueError, match="strategy: expected one of"):
        find_segment(x, d, n, strategy="fused")
    with pytest.raises(ValueError, match="depth"):
        find_segment(x, d[:, :, :5], n)


def test_module_find_and_box():
    x, d, n = _rimmed()
    finder = FindEmitters(ratio=32.0, tolerance=1e-2)
    f = FilterAmong(2, reach=4)
    got = f.find(x, d, n, finder)
    want = find_segment(x, d, n, rim=2, reach=4, ratio=32.0, tolerance=1e-2)
    assert torch.equal(got.segment, want.segment) and got.box == want.box
    assert torch.equal(f.find(x, d, n).segment, find_segment(x, d, n, rim=2, reach=4).segment)
    # The known box gives the same filter as finding it; in place and into a copy.
    ref = f(x, d, n, got.segment)
    assert torch.equal(f(x, d, n, got.segment, box=got.box), ref)
    y = x.clone()
    assert f(y, d, n, got.segment, inplace=True, box=got.box) is y and torch.equal(y, ref)
    with pytest.raises(ValueError, match=r"box: expected a non-empty \(y0, y1, x0, x1\) inside the image"):
        f(x, d, n, got.segment, box=(0, 0, 1, 2))
    with pytest.raises(ValueError, match="box: expected"):
        f(x, d, n, got.segment, box=(0, 100, 0, 5))


@pytest.mark.parametrize("layout", ["transposed", "channels_last"])
def test_sparse_tiles_non_contiguous(layout):
    # Two distant lights: the tiled pass (not the bounding box), on strided inputs and outputs.
    x, d, n = make_gbuffer(2, 3, 90, 110)
    m = torch.zeros(2, 1, 90, 110, dtype=torch.bool)
    m[0, :, 2:6, 3:9] = True
    m[1, :, 80:85, 95:104] = True
    x = torch.where(m, torch.full_like(x, 40.0), x)
    s = emitter_segment(m)
    want = filter_among(x, d, n, s)
    if layout == "transposed":
        xs, ds, ns = (t.transpose(2, 3).contiguous().transpose(2, 3) for t in (x, d, n))
    else:
        xs, ds, ns = (t.contiguous(memory_format=torch.channels_last) for t in (x, d, n))
    assert not xs.is_contiguous()
    assert torch.equal(filter_among(xs, ds, ns, s), want)
    f = FilterAmong()
    y = xs.clone()
    assert f(y, ds, ns, s, inplace=True, box=_box_of(s)) is y and torch.equal(y, want)
    assert not torch.equal(want, x)
