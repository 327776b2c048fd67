"""wgpu a-trous filter and firefly clamp vs the torch ops, including the hard cases.

Tolerance: both passes store float32, so the wgpu result equals the torch result within float32 rounding and
exp/pow accuracy: checked as the torch result rounded to float16 within 1 float16 ulp (the same
``wgpu_assert_fp16_close`` as the other passes) and within 1e-4 relative (1e-5 absolute).
"""

from __future__ import annotations

import math

import pytest
import torch
from conftest import make_gbuffer, tiny_weight_sum_gbuffer

from torch_ssgi.atrous import atrous_filter
from torch_ssgi.firefly import firefly_clamp

pytestmark = pytest.mark.wgpu


@pytest.fixture(scope="module")
def runners(wgpu_device):
    from torch_ssgi.wgpu.atrous import TensorATrousFilter, TensorFireflyClamp

    return TensorATrousFilter(wgpu_device), TensorFireflyClamp(wgpu_device)


def _close(check, out, ref):
    check(out.float(), ref.float(), ulps=1)
    torch.testing.assert_close(out.float(), ref.float(), rtol=1e-4, atol=1e-5)


def _hard(C=3, H=13, W=15):
    x, d, n = make_gbuffer(1, C, H, W, seed=17)
    n[:, :, 0:3, 0:4] = 0.0
    d[:, :, 0:3, 0:4] = math.inf
    d[:, :, 5, 5] = math.nan
    x[:, 0, 4, 7] = math.nan
    x[:, :, 9, 10] = math.inf
    n[:, :, 10, 0:3] = 0.0
    return x, d, n


@pytest.mark.parametrize("size", [(1, 1), (7, 5), (17, 33), (64, 97)])
def test_random_gbuffers(runners, wgpu_assert_fp16_close, size):
    x, d, n = make_gbuffer(2, 3, *size, seed=1)
    _close(wgpu_assert_fp16_close, runners[0](x, d, n), atrous_filter(x, d, n))


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize(
    ("passes", "kernel_size", "lum"), [(1, 5, 4.0), (3, 3, 4.0), (4, 3, 2.0), (2, 5, None)]
)
def test_channels_passes(runners, wgpu_assert_fp16_close, channels, passes, kernel_size, lum):
    x, d, n = make_gbuffer(1, channels, 19, 23, seed=channels + passes)
    kw = dict(passes=passes, kernel_size=kernel_size, sigma_luminance=lum)
    _close(wgpu_assert_fp16_close, runners[0](x, d, n, **kw), atrous_filter(x, d, n, **kw))


def test_given_variance_and_zero_variance(runners, wgpu_assert_fp16_close):
    x, d, n = make_gbuffer(1, 3, 12, 14)
    var = torch.rand(1, 1, 12, 14) * 0.1
    _close(wgpu_assert_fp16_close, runners[0](x, d, n, var), atrous_filter(x, d, n, var))
    flat = torch.full_like(x, 0.7)
    out = runners[0](flat, d, n, torch.zeros(1, 1, 12, 14), passes=3)
    torch.testing.assert_close(out, flat, rtol=1e-6, atol=0)


def test_hard_cases(runners, wgpu_assert_fp16_close):
    x, d, n = _hard()
    var = torch.rand(1, 1, 13, 15) * 0.1
    for sn in (16.0, 0.0, 2.5):
        _close(
            wgpu_assert_fp16_close,
            runners[0](x, d, n, var, sigma_normal=sn),
            atrous_filter(x, d, n, var, sigma_normal=sn),
        )
    out16 = runners[0](x.half(), d.half(), n.half(), var)
    assert out16.dtype == torch.float16 and torch.isfinite(out16).all()


def test_tiny_weight_sum_matches_torch(runners, wgpu_assert_fp16_close):
    # Both twins propagate vacc / den / den; the variance stays on the GPU, so this checks the output it
    # steers in the later passes, against torch.
    x, d, n = tiny_weight_sum_gbuffer()
    kw = dict(passes=3, kernel_size=3, sigma_depth=0.02)
    out = runners[0](x, d, n, **kw)
    assert torch.isfinite(out).all()
    _close(wgpu_assert_fp16_close, out, atrous_filter(x, d, n, **kw))


def test_firefly(runners):
    x, d, n = _hard()
    x = x**4 * 3
    out, ref = runners[1](x, d, n), firefly_clamp(x, d, n)
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-6, equal_nan=True)
    for k in (1.0, 2.0):
        y, dd, nn = make_gbuffer(2, 4, 11, 17, seed=int(k))
        y = y**4
        torch.testing.assert_close(
            runners[1](y, dd, nn, k_sigma=k, kernel_size=3),
            firefly_clamp(y, dd, nn, k_sigma=k, kernel_size=3),
            rtol=1e-5,
            atol=1e-6,
        )


def test_bad_input(runners):
    x, d, n = make_gbuffer(1, 5, 6, 7)
    with pytest.raises(ValueError, match="radiance: expected C <= 4 channels on wgpu"):
        runners[0](x, d, n)
    with pytest.raises(ValueError, match="passes: expected an int >= 1"):
        runners[0](x[:, :3], d, n, passes=0)
    with pytest.raises(ValueError, match="k_sigma"):
        runners[1](x[:, :3], d, n, k_sigma=-1.0)


@pytest.mark.parametrize("variance_given", [False, True])
def test_exclude(runners, wgpu_assert_fp16_close, variance_given):
    x, d, n = _hard()
    x[:, :, 6:9, 2:6] = 50.0  # a light, kept out
    m = torch.zeros(1, 1, 13, 15, dtype=torch.bool)
    m[:, :, 6:9, 2:6] = True
    var = (0.05 + 0.1 * torch.rand(1, 1, 13, 15)) if variance_given else None
    out = runners[0](x, d, n, var, passes=3, kernel_size=3, exclude=m)
    # Against the torch path the shader mirrors: beside the light the estimated variance cancels to ~0,
    # where the luminance term magnifies float32 rounding (the native kernel differs there by 5e-4).
    ref = atrous_filter(x, d, n, var, passes=3, kernel_size=3, exclude=m, strategy="fused")
    _close(wgpu_assert_fp16_close, out, ref)
    assert torch.equal(out[:, :, 6:9, 2:6], x[:, :, 6:9, 2:6])
    with pytest.raises(TypeError, match="exclude: expected a bool tensor"):
        runners[0](x, d, n, exclude=m.float())


@pytest.mark.parametrize("max_frames", [math.inf, 9.0])
def test_temporal_moments_choose_the_variance_per_pixel(runners, wgpu_assert_fp16_close, max_frames):
    # The pipeline's input: the moments' variance where the history is long enough, the spatial estimate
    # elsewhere (short, 0 or NaN histories), with excluded pixels and hard pixels.
    x, d, n = _hard(H=17, W=19)
    g = torch.Generator().manual_seed(4)
    lum = x.mean(1, keepdim=True).nan_to_num(0.0, 0.0, 0.0)
    m = torch.cat([lum, lum.square() + 0.2 * torch.rand(1, 1, 17, 19, generator=g)], dim=1)
    h = torch.randint(0, 12, (1, 1, 17, 19), generator=g).float()
    h[:, :, 5:9] = 6.0
    h[:, :, 0, 3] = math.nan
    exclude = torch.zeros(1, 1, 17, 19, dtype=torch.bool)
    exclude[:, :, 12:14, 4:8] = True
    kw = dict(passes=4, kernel_size=3, moments=m, history_length=h, max_frames=max_frames, exclude=exclude)
    _close(wgpu_assert_fp16_close, runners[0](x, d, n, **kw), atrous_filter(x, d, n, **kw))
    with pytest.raises(ValueError, match="moments: give either variance or moments"):
        runners[0](x, d, n, torch.ones(1, 1, 17, 19), moments=m, history_length=h)
