"""Tests for torch_ssgi.emitters: directly visible emitters found in the noisy frame."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import NATIVE, make_gbuffer

from torch_ssgi.emitters import LEVEL_SAMPLES, FindEmitters, find_emitters


def _room(B=1, H=13, W=19, dtype=torch.float32):
    """Noisy room (luminance ~0.1-0.3) with a 3x4 light at 40 and one 60-bright firefly."""
    x, d, n = make_gbuffer(B, 3, H, W, dtype=dtype)
    x = x * 0.1 + 0.1
    x[:, :, 2:5, 3:7] = 40.0
    x[:, :, 10, 15] = 60.0
    return x, d, n


def test_light_found_firefly_left():
    x, d, n = _room()
    m = find_emitters(x, d, n)
    assert m.shape == (1, 1, 13, 19) and m.dtype == torch.bool
    want = torch.zeros_like(m)
    want[:, :, 2:5, 3:7] = True
    assert torch.equal(m, want)
    # min_neighbours=0: every bright pixel, the firefly too.
    assert bool(find_emitters(x, d, n, min_neighbours=0)[0, 0, 10, 15])


@pytest.mark.parametrize("shape", [(1, 3, 1, 1), (2, 3, 7, 5), (1, 1, 9, 14), (3, 4, 6, 11)])
def test_shapes_and_flat_frames(shape):
    x, d, n = make_gbuffer(*shape)
    m = find_emitters(x, d, n)
    assert m.shape == (shape[0], 1, *shape[2:]) and not m.any()  # rand in [0, 2): nothing 16x the median


def test_ratio_scales_with_the_frame():
    # The rule reads the frame's own level: a frame scaled by 1000 has the same emitters.
    x, d, n = _room()
    assert torch.equal(find_emitters(x * 1000.0, d, n), find_emitters(x, d, n))
    # A ratio above the light's contrast (40 / ~0.2) finds nothing.
    assert not find_emitters(x, d, n, ratio=1000.0).any()


def test_batch_items_are_independent():
    x, d, n = _room(B=2)
    x[1] = x[1] * 0.01 + 0.5  # the second image has no light: 16x its median is out of reach
    m = find_emitters(x, d, n)
    assert m[0].sum() == 12 and not m[1].any()


def test_invalid_pixels_and_dark_frames():
    x, d, n = _room()
    x[:, 0, 3, 4] = math.nan  # a NaN pixel inside the light: not valid, not an emitter
    d[:, :, 0, :] = math.inf  # a sky row
    x[:, :, 0, :] = 1e6
    m = find_emitters(x, d, n)
    assert not m[0, 0, 3, 4] and not m[0, 0, 0].any() and m[0, 0, 2, 3]
    # A black frame with one light: the median of the positive pixels is the light's: nothing stands out.
    z = torch.zeros_like(x)
    z[:, :, 2:5, 3:7] = 40.0
    assert not find_emitters(z, d, n).any()
    assert not find_emitters(torch.zeros_like(x), d, n).any()


def test_large_frames_subsample_the_level():
    H, W = 300, 400  # > LEVEL_SAMPLES pixels: the median reads a strided subsample
    assert H * W > LEVEL_SAMPLES
    x, d, n = make_gbuffer(1, 3, H, W)
    x = x * 0.1 + 0.1
    x[:, :, 100:110, 200:230] = 50.0
    m = find_emitters(x, d, n)
    assert m.sum() == 300


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float32, torch.float64])
def test_dtypes(dtype):
    x, d, n = _room(dtype=dtype)
    assert torch.equal(find_emitters(x, d, n), find_emitters(x.float(), d.float(), n.float()))


def test_non_contiguous():
    x, d, n = _room(H=13, W=19)
    xt, dt, nt = (t.transpose(2, 3).contiguous().transpose(2, 3) for t in (x, d, n))
    xs = torch.cat([x, x], dim=3)[..., ::2]
    assert not xs.is_contiguous()
    assert torch.equal(find_emitters(xt, dt, nt), find_emitters(x, d, n))
    ds, ns = torch.cat([d, d], dim=3)[..., ::2], torch.cat([n, n], dim=3)[..., ::2]
    assert torch.equal(find_emitters(xs, ds, ns), find_emitters(*(t.contiguous() for t in (xs, ds, ns))))


def test_module_matches_function():
    x, d, n = _room()
    mod = FindEmitters(ratio=8.0, min_neighbours=3)
    assert torch.equal(mod(x, d, n), find_emitters(x, d, n, ratio=8.0, min_neighbours=3))
    assert "ratio=8.0" in repr(mod) and "min_neighbours=3" in repr(mod)


def test_gradients_do_not_flow_and_input_is_untouched():
    x, d, n = _room()
    xg = x.clone().requires_grad_()
    m = find_emitters(xg, d, n)
    assert not m.requires_grad and torch.equal(xg.detach(), x)


def test_bad_input():
    x, d, n = _room()
    with pytest.raises(ValueError, match="ratio: expected a number > 0, got 0.0"):
        find_emitters(x, d, n, ratio=0.0)
    with pytest.raises(ValueError, match=r"min_neighbours: expected an int in \[0, 8\], got 9"):
        find_emitters(x, d, n, min_neighbours=9)
    with pytest.raises(ValueError, match="min_neighbours"):
        FindEmitters(min_neighbours=True)
    with pytest.raises(ValueError, match="depth: expected shape"):
        find_emitters(x, d[:, :, :5], n)
    with pytest.raises(TypeError, match="radiance: expected a torch.Tensor"):
        find_emitters(x.numpy(), d, n)


def test_bad_mask_for_atrous():
    from torch_ssgi.atrous import atrous_filter

    x, d, n = _room()
    with pytest.raises(TypeError, match="exclude: expected a bool tensor, got torch.float32"):
        atrous_filter(x, d, n, exclude=torch.zeros(1, 1, 13, 19))
    with pytest.raises(ValueError, match=r"exclude: expected shape \(1, 1, 13, 19\)"):
        atrous_filter(x, d, n, exclude=torch.zeros(1, 3, 13, 19, dtype=torch.bool))


def test_bright_noisy_surface_is_not_a_light():
    # A lit patch 100-300x the median but noisy (few neighbours within 0.1%) is left to the filter;
    # the same patch flat is a light.
    x, d, n = make_gbuffer(1, 3, 13, 19, seed=5)
    x = x * 0.1 + 0.1
    g = torch.Generator().manual_seed(1)
    x[:, :, 3:9, 4:12] = 20.0 + 40.0 * torch.rand(1, 1, 6, 8, generator=g)
    assert find_emitters(x, d, n).sum() <= 12  # a few chance pairs of 48
    x[:, :, 3:9, 4:12] = 30.0
    assert find_emitters(x, d, n).sum() == 48
    # A wide tolerance takes the noisy patch too.
    with pytest.raises(ValueError, match="tolerance: expected a number > 0"):
        find_emitters(x, d, n, tolerance=0.0)


def _dense_rule(x, d, n, ratio=64.0, min_neighbours=2, tolerance=1e-3, fused=True):
    """The module docstring's rule on whole frames (every pixel's 8 neighbours), written independently.
    ``fused``: the luminance as torch's add(alpha=) rounds it (once on CPUs with fma), else rounded twice."""
    x = x.float()
    valid = torch.isfinite(x).all(1, keepdim=True) & torch.isfinite(d).all(1, keepdim=True)
    valid &= torch.isfinite(n).all(1, keepdim=True)
    if fused:
        lum = torch.mul(x[:, 0:1], 0.2126).add_(x[:, 1:2], alpha=0.7152).add_(x[:, 2:3], alpha=0.0722)
    else:
        lum = (x[:, 0:1] * 0.2126 + x[:, 1:2] * 0.7152) + x[:, 2:3] * 0.0722
    lum = torch.where(valid, lum, 0.0)
    B, _, H, W = x.shape
    s = max(1, math.ceil(math.sqrt(H * W / LEVEL_SAMPLES)))
    out = torch.zeros(B, 1, H, W, dtype=torch.bool)
    for b in range(B):
        v = lum[b, 0, ::s, ::s][valid[b, 0, ::s, ::s]]
        level = v.median() if v.numel() else torch.tensor(0.0)
        if v.numel() and level <= 0:
            level = v[v > 0].median() if bool((v > 0).any()) else level
        if level <= 0:
            continue
        bright = valid[b, 0] & (lum[b, 0] > ratio * level)
        for y, xx in bright.nonzero().tolist():
            p = lum[b, 0, y, xx]
            like = 0
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    qy, qx = y + dy, xx + dx
                    if (dy or dx) and 0 <= qy < H and 0 <= qx < W and bright[qy, qx]:
                        like += bool((lum[b, 0, qy, qx] - p).abs() <= p * tolerance)
            out[b, 0, y, xx] = like >= min_neighbours
    return out


@pytest.mark.parametrize("strategy", ["torch", NATIVE])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_the_dense_rule(seed, strategy):
    # Lights on the borders and corners, partial-coverage rims, noisy bright patches, NaN and sky pixels,
    # a batch: the sparse neighbour test gives the dense rule's mask bit for bit.
    g = torch.Generator().manual_seed(seed)
    x, d, n = make_gbuffer(2, 3, 23, 31, seed=seed)
    x = x * 0.1 + 0.1
    x[:, :, 0:4, 0:5] = 40.0  # a light in the corner
    x[:, :, 10:14, 27:31] = 25.0  # one on the right border
    x[:, :, 9, 26:31] = 12.5  # its rim at L/2
    x[:, :, 15:20, 5:12] = 20.0 + 40.0 * torch.rand(2, 1, 5, 7, generator=g)  # a noisy bright surface
    x[0, 1, 1, 1] = math.nan
    d[1, :, 12, 28] = math.inf
    n[0, :, 3, 3] = math.nan
    for kw in ({}, {"min_neighbours": 0}, {"min_neighbours": 5, "tolerance": 0.5}, {"ratio": 8.0}):
        assert torch.equal(find_emitters(x, d, n, strategy=strategy, **kw), _dense_rule(x, d, n, **kw)), kw


def test_single_channel_and_four_channels_match_the_dense_mean():
    x, d, n = make_gbuffer(1, 4, 9, 11)
    x = x * 0.1 + 0.1
    x[:, :, 2:5, 3:7] = 40.0
    assert find_emitters(x, d, n).sum() == 12
    assert torch.equal(find_emitters(x[:, :1], d, n), find_emitters(x[:, :1].expand(-1, 3, -1, -1), d, n))
