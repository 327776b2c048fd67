"""Tests for torch_ssgi.variance: luminance, spatial estimate, temporal moments."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import make_gbuffer

from torch_ssgi import TemporalAccumulation, bilateral_blur
from torch_ssgi.variance import (
    SpatialVariance,
    luminance,
    luminance_moments,
    moments_variance,
    spatial_variance,
)


def test_luminance_weights():
    x = torch.tensor([1.0, 0.0, 0.0]).view(1, 3, 1, 1)
    assert luminance(x).item() == pytest.approx(0.2126)
    assert luminance(torch.ones(1, 5, 2, 2)).unique().item() == pytest.approx(1.0)


@pytest.mark.parametrize("shape", [(1, 1, 1, 1), (2, 3, 7, 5), (1, 4, 17, 33), (1, 2, 1, 12)])
def test_shapes_and_non_negative(shape):
    x, d, n = make_gbuffer(*shape)
    var = spatial_variance(x, d, n)
    assert var.shape == (shape[0], 1, *shape[2:]) and (var >= 0).all() and torch.isfinite(var).all()


def test_spatial_variance_is_bilateral_moments():
    x, d, n = (t.double() for t in make_gbuffer(1, 3, 9, 11))
    lum = luminance(x)
    m = bilateral_blur(torch.cat([lum, lum * lum], 1), d, n, kernel_size=5)
    want = (m[:, 1:] - m[:, :1] ** 2).clamp_min(0)
    torch.testing.assert_close(spatial_variance(x, d, n, kernel_size=5), want, rtol=1e-12, atol=1e-14)


def test_spatial_variance_tracks_noise_level():
    g = torch.Generator().manual_seed(0)
    d, n = torch.ones(1, 1, 64, 64), torch.zeros(1, 3, 64, 64)
    n[:, 2] = 1
    for std in (0.05, 0.2):
        x = 1.0 + std * torch.randn(1, 1, 64, 64, generator=g)
        var = spatial_variance(x, d, n, kernel_size=7)
        # A Gaussian-weighted window of ~30 effective samples: within 25% of the true variance on average.
        assert var.mean().item() == pytest.approx(std * std, rel=0.25)


def test_flat_image_zero_variance_and_hard_cases():
    x = torch.full((1, 3, 8, 9), 0.3)
    d, n = torch.ones(1, 1, 8, 9), torch.zeros(1, 3, 8, 9)
    n[:, 2] = 1
    assert spatial_variance(x, d, n).abs().max() < 1e-6 * 0.3**2  # float32 rounding of m2 - m1^2 only
    x, d, n = make_gbuffer(1, 3, 8, 9)
    x[:, 0, 3, 3] = math.nan
    x[:, :, 5, 5] = math.inf
    d[:, :, 0, :] = math.inf
    n[:, :, 1, :] = 0.0
    for dtype in (torch.float32, torch.float16, torch.bfloat16):
        var = spatial_variance(x.to(dtype), d.to(dtype), n.to(dtype))
        assert var.dtype == torch.float32 and torch.isfinite(var).all() and (var >= 0).all()
        assert (var[:, :, 0] == 0).all()  # no geometry: own moments, zero variance


def test_fp16_hdr_moments_do_not_overflow():
    x = torch.full((1, 3, 4, 4), 6e4, dtype=torch.float16)
    assert torch.isfinite(luminance_moments(x)).all()


def test_temporal_moments_through_temporal_accumulation():
    g = torch.Generator().manual_seed(1)
    temporal = TemporalAccumulation(0.1)
    for _ in range(60):
        x = 2.0 + 0.3 * torch.randn(1, 3, 8, 8, generator=g)
        m = temporal(luminance_moments(x))
    var = moments_variance(m)
    # x's channels are independent: var(l) = 0.09 * sum(w^2)
    want = 0.09 * (0.2126**2 + 0.7152**2 + 0.0722**2)
    assert var.mean().item() == pytest.approx(want, rel=0.3)


def test_bad_input():
    x, d, n = make_gbuffer(1, 3, 5, 6)
    with pytest.raises(ValueError, match="kernel_size: expected an odd int >= 1, got 4"):
        spatial_variance(x, d, n, kernel_size=4)
    with pytest.raises(ValueError, match="moments: expected shape"):
        moments_variance(torch.ones(1, 3, 2, 2))
    with pytest.raises(ValueError, match="normal: expected shape"):
        spatial_variance(x, d, d)
    with pytest.raises(TypeError, match="x: expected a torch.Tensor"):
        luminance_moments(None)


def test_non_contiguous_module_and_gradcheck():
    x, d, n = make_gbuffer(1, 3, 10, 12)
    xt = x.transpose(2, 3).contiguous().transpose(2, 3)
    torch.testing.assert_close(spatial_variance(xt, d, n), spatial_variance(x, d, n), rtol=0, atol=0)
    torch.testing.assert_close(SpatialVariance(5)(x, d, n), spatial_variance(x, d, n, kernel_size=5))
    xs, ds, ns = (t.double().requires_grad_() for t in make_gbuffer(1, 3, 4, 5, seed=2))
    assert torch.autograd.gradcheck(lambda *a: spatial_variance(*a), (xs, ds, ns), eps=1e-6, atol=1e-5)
