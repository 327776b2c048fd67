"""Tests for the a-trous filter's formula options: ``depth_step_power`` (the depth tolerance growing with the
step) and ``prefilter_luminance`` (pass 0 compares :func:`torch_ssgi.atrous.luminance_guide`)."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import NATIVE, make_gbuffer
from reference import reference_atrous_pass, reference_luminance_guide

from torch_ssgi.atrous import ATrousFilter, atrous_filter, depth_scales, luminance_guide

#: The paths every option test runs (the native kernel where a compiler exists).
STRATEGIES = ["fused", NATIVE]


def _var(x, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (0.05 + 0.2 * torch.rand(x.shape[0], 1, *x.shape[2:], generator=g)).to(x.dtype)


def _hard(x, d, n):
    """Non-finite radiance, depth and normal, a zero normal, and a pixel whose whole 3x3 window has no
    gated sample."""
    x[:, -1, 4, 4] = math.nan
    x[:, 0, 2, 6] = math.inf
    d[:, :, 0:2, 0:3] = math.inf
    n[:, :, 6, 1] = 0.0
    n[:, 0, 5, 7] = math.nan
    x[:, :, 0:3, 9:12] = math.nan  # (1, 10) sees only non-finite radiance
    return x, d, n


# --- luminance_guide ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("C", "H", "W"), [(3, 7, 13), (1, 9, 12), (2, 1, 5)])
@pytest.mark.parametrize("excluded", [False, True])
def test_luminance_guide_matches_reference(C, H, W, excluded):
    x, d, n = (t.double() for t in make_gbuffer(2, C, H, W, seed=C))
    if H > 6 and W > 11:
        x, d, n = _hard(x, d, n)
    ex = None
    if excluded:
        ex = torch.zeros(2, 1, H, W, dtype=torch.bool)
        ex[:, :, : max(1, H // 2), 1:3] = True
    want = reference_luminance_guide(x, d, n, ex)
    got = luminance_guide(x, d, n, ex)
    assert got.shape == (2, 1, H, W) and got.dtype == torch.float64
    torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-12)


def test_luminance_guide_falls_back_to_the_own_luminance_without_gated_neighbours():
    x, d, n = make_gbuffer(1, 3, 6, 7)
    d[:] = math.inf  # no geometry anywhere: every window's gate is 0
    lum = 0.2126 * x[:, 0:1] + 0.7152 * x[:, 1:2] + 0.0722 * x[:, 2:3]
    torch.testing.assert_close(luminance_guide(x, d, n), lum, rtol=1e-6, atol=1e-7)


def test_luminance_guide_dtypes_and_non_contiguous():
    x, d, n = make_gbuffer(1, 3, 10, 9)
    want = luminance_guide(x, d, n)
    xt, dt, nt = (t.transpose(2, 3).contiguous().transpose(2, 3) for t in (x, d, n))
    torch.testing.assert_close(luminance_guide(xt, dt, nt), want, rtol=0, atol=0)
    half = luminance_guide(x.half(), d.half(), n.half())
    assert half.dtype == torch.float32
    torch.testing.assert_close(half, luminance_guide(*(t.half().float() for t in (x, d, n))))


def test_luminance_guide_bad_input():
    x, d, n = make_gbuffer(1, 3, 5, 6)
    with pytest.raises(ValueError, match=r"depth: expected shape \(B, 1, H, W\)"):
        luminance_guide(x, n, n)
    with pytest.raises(ValueError, match="exclude"):
        luminance_guide(x, d, n, torch.zeros(1, 1, 5, 7, dtype=torch.bool))


# --- the filter with the options, against the float64 reference ------------------------------------


@pytest.mark.parametrize("power", [0.5, 1.0, 2.0])
def test_depth_step_power_scales_each_pass(power):
    x, d, n = (t.double() for t in make_gbuffer(1, 3, 9, 11, seed=4))
    var = _var(x)
    kw = dict(kernel_size=3, sigma_depth=0.03)
    ref0, ref0_var = reference_atrous_pass(x, d, n, var, step=1, **kw)  # pass 0: scale 1
    ref1, ref1_var = reference_atrous_pass(ref0, d, n, ref0_var, step=2, depth_scale=2.0**-power, **kw)
    out, out_var = atrous_filter(
        x, d, n, var, passes=2, depth_step_power=power, return_variance=True, strategy="fused", **kw
    )
    torch.testing.assert_close(out, ref1, rtol=1e-10, atol=1e-12)
    torch.testing.assert_close(out_var, ref1_var, rtol=1e-10, atol=1e-14)


def test_depth_scales():
    assert depth_scales(3, 0.0) == [1.0, 1.0, 1.0]
    assert depth_scales(3, 1.0) == [1.0, 0.5, 0.25]
    assert depth_scales(2, 0.5)[1] == 2**-0.5


@pytest.mark.parametrize("C", [1, 3])
def test_prefilter_luminance_guides_pass_0_only(C):
    x, d, n = (t.double() for t in make_gbuffer(1, C, 8, 13, seed=C))
    x, d, n = _hard(x, d, n)
    var = _var(x)
    ex = torch.zeros(1, 1, 8, 13, dtype=torch.bool)
    ex[:, :, 5:7, 2:4] = True
    guide = reference_luminance_guide(x, d, n, ex)
    dx = d.masked_fill(ex, math.inf)  # the reference's "no geometry" is the filter's exclusion
    ref0, ref0_var = reference_atrous_pass(x, dx, n, var, kernel_size=3, guide=guide)
    ref1, _ = reference_atrous_pass(ref0, dx, n, ref0_var, step=2, kernel_size=3)
    out = atrous_filter(
        x, d, n, var, passes=2, kernel_size=3, prefilter_luminance=True, exclude=ex, strategy="fused"
    )
    torch.testing.assert_close(out, ref1, rtol=1e-10, atol=1e-12)


# --- what a user relies on ---------------------------------------------------------------------------


def _slanted_wall(H=24, W=40, seed=0):
    """A noisy flat-lit wall whose depth rises 0.04 per pixel: a tilted plane, no edge."""
    g = torch.Generator().manual_seed(seed)
    clean = torch.full((1, 3, H, W), 0.5)
    x = clean * (1 + 0.5 * torch.randn(1, 1, H, W, generator=g))
    d = 1.0 + 0.04 * torch.arange(W, dtype=torch.float32).expand(1, 1, H, W)
    n = torch.zeros(1, 3, H, W)
    n[:, 2] = 1.0
    return x, d, n, clean


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_depth_step_power_lets_the_wide_passes_filter_a_slanted_wall(strategy):
    x, d, n, clean = _slanted_wall()
    kw = dict(passes=4, kernel_size=3, sigma_depth=0.03, sigma_luminance=6.0, strategy=strategy)
    flat = atrous_filter(x, d, n, **kw)
    grown = atrous_filter(x, d, n, depth_step_power=2.0, **kw)
    assert (grown - clean).square().mean() < 0.6 * (flat - clean).square().mean()


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_depth_step_power_keeps_a_depth_edge(strategy):
    x, d, n = make_gbuffer(1, 3, 16, 24)  # depth step of 0.5 at W // 2
    x[:, :, :, 12:] += 5.0
    out = atrous_filter(
        x, d, n, passes=4, kernel_size=3, sigma_depth=0.03, depth_step_power=2.0, strategy=strategy
    )
    assert out[:, :, :, :10].max() < 2.5 and out[:, :, :, 14:].min() > 4.5


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_prefilter_luminance_lets_pass_0_average_a_lone_bright_sample(strategy):
    x = torch.full((1, 3, 15, 17), 1.0)
    g = torch.Generator().manual_seed(1)
    x = x * (1 + 0.2 * torch.randn(1, 1, 15, 17, generator=g))
    x[:, :, 7, 8] = 12.0  # a firefly: its own luminance stops every tap of the raw term
    d, n = torch.ones(1, 1, 15, 17), torch.zeros(1, 3, 15, 17)
    n[:, 2] = 1.0
    kw = dict(passes=1, kernel_size=3, sigma_luminance=4.0, strategy=strategy)
    raw = atrous_filter(x, d, n, **kw)[0, 0, 7, 8]
    guided = atrous_filter(x, d, n, prefilter_luminance=True, **kw)[0, 0, 7, 8]
    assert guided < 0.8 * raw


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_options_keep_a_flat_noise_free_image(strategy):
    x = torch.full((1, 3, 12, 14), 0.7)
    d, n = torch.ones(1, 1, 12, 14), torch.zeros(1, 3, 12, 14)
    n[:, 2] = 1
    out = atrous_filter(x, d, n, passes=3, depth_step_power=2.0, prefilter_luminance=True, strategy=strategy)
    torch.testing.assert_close(out, x, rtol=1e-6, atol=0)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_options_on_hard_pixels_stay_finite(strategy):
    x, d, n = _hard(*make_gbuffer(2, 3, 9, 14, seed=2))
    out = atrous_filter(x, d, n, passes=3, depth_step_power=2.0, prefilter_luminance=True, strategy=strategy)
    assert out.shape == x.shape and torch.isfinite(out).all()


# --- bad input, module, layout, dtypes, gradients ----------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"depth_step_power": -1.0}, ValueError, "depth_step_power: expected a number >= 0, got -1.0"),
        ({"depth_step_power": math.inf}, ValueError, "depth_step_power: expected a finite number"),
        ({"depth_step_power": "2"}, TypeError, "depth_step_power: expected a real number"),
        ({"prefilter_luminance": 1}, ValueError, "prefilter_luminance: expected a bool, got 1"),
        (
            {"prefilter_luminance": True, "sigma_luminance": None},
            ValueError,
            "prefilter_luminance: True needs the luminance term, got sigma_luminance=None",
        ),
    ],
)
def test_bad_options(kwargs, exc, match):
    x, d, n = make_gbuffer(1, 3, 5, 6)
    with pytest.raises(exc, match=match):
        atrous_filter(x, d, n, **kwargs)
    with pytest.raises(exc, match=match):
        ATrousFilter(**kwargs)


def test_module_equals_function_with_options():
    x, d, n = make_gbuffer(2, 3, 9, 13)
    kw = dict(passes=3, kernel_size=3, sigma_depth=0.03, depth_step_power=2.0, prefilter_luminance=True)
    m = ATrousFilter(**kw)
    torch.testing.assert_close(m(x, d, n), atrous_filter(x, d, n, **kw), rtol=0, atol=0)
    assert "depth_step_power=2.0" in repr(m) and "prefilter_luminance=True" in repr(m)


def test_options_non_contiguous_inputs():
    x, d, n = make_gbuffer(1, 3, 12, 10)
    kw = dict(passes=2, depth_step_power=1.0, prefilter_luminance=True)
    xt, dt, nt = (t.transpose(2, 3).contiguous().transpose(2, 3) for t in (x, d, n))
    torch.testing.assert_close(atrous_filter(xt, dt, nt, **kw), atrous_filter(x, d, n, **kw), rtol=0, atol=0)


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float64])
def test_options_dtypes(dtype):
    x, d, n = make_gbuffer(1, 3, 11, 13)
    kw = dict(passes=3, kernel_size=3, depth_step_power=2.0, prefilter_luminance=True)
    out = atrous_filter(x.to(dtype), d.to(dtype), n.to(dtype), **kw)
    assert out.dtype == dtype and torch.isfinite(out).all()
    ref = atrous_filter(*(t.to(dtype).float() for t in (x, d, n)), **kw)
    tol = {torch.float16: 2e-2, torch.bfloat16: 8e-2, torch.float64: 1e-5}[dtype]
    torch.testing.assert_close(out.float(), ref, rtol=tol, atol=tol)


def test_options_gradcheck():
    x, d, n = (t.double().requires_grad_() for t in make_gbuffer(1, 2, 4, 5, seed=3))
    var = _var(x).double().requires_grad_()
    assert torch.autograd.gradcheck(
        lambda *a: atrous_filter(*a, passes=2, kernel_size=3, depth_step_power=1.5, prefilter_luminance=True),
        (x, d, n, var),
        eps=1e-6,
        atol=1e-5,
    )


def test_options_grad_path_equals_no_grad_path():
    x, d, n = make_gbuffer(1, 3, 9, 11)
    kw = dict(passes=3, kernel_size=3, depth_step_power=2.0, prefilter_luminance=True, strategy="fused")
    with torch.no_grad():
        fast = atrous_filter(x, d, n, **kw)
    slow = atrous_filter(x.requires_grad_(), d, n, **kw)
    torch.testing.assert_close(slow.detach(), fast, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_luminance_guide_of_values_near_the_float_maximum_stays_finite(strategy):
    x, d, n = make_gbuffer(1, 3, 9, 12)
    x[:, :, 2:7, 3:9] = 3e38  # each below float32's maximum, their weighted sum of 9 is not
    assert torch.isfinite(luminance_guide(x, d, n)).all()
    out = atrous_filter(x, d, n, passes=2, kernel_size=3, prefilter_luminance=True, strategy=strategy)
    assert torch.isfinite(out).all()
