"""Tests for torch_ssgi.pipeline.SSGIDenoiser: the seed's pass order as one module."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import make_gbuffer, needs_native

from torch_ssgi import ATrousFilter, SSGIDenoiser, TemporalAccumulation, bilateral_blur


def test_denoiser_is_blur_then_temporal():
    frames = [make_gbuffer(1, 3, 12, 16, seed=s) for s in range(4)]
    denoiser = SSGIDenoiser(kernel_size=3, sigma_depth=0.2, blend_factor=0.25)
    manual = TemporalAccumulation(0.25)
    for x, d, n in frames:
        want = manual(bilateral_blur(x, d, n, kernel_size=3, sigma_depth=0.2))
        torch.testing.assert_close(denoiser(x, d, n), want, rtol=0, atol=0)
    assert denoiser.blur.kernel_size == 3 and denoiser.temporal.blend_factor == 0.25


def test_reset_restarts_accumulation():
    x, d, n = make_gbuffer(1, 3, 8, 8)
    denoiser = SSGIDenoiser()
    first = denoiser(x, d, n)
    denoiser(x * 0, d, n)
    denoiser.reset()
    torch.testing.assert_close(denoiser(x, d, n), first, rtol=0, atol=0)


def test_gradients_flow_to_the_current_frame():
    x, d, n = (t.double().requires_grad_() for t in make_gbuffer(1, 2, 6, 7))
    denoiser = SSGIDenoiser(kernel_size=3)
    denoiser(x.detach(), d.detach(), n.detach())
    denoiser(x, d, n).sum().backward()
    assert all(torch.isfinite(t.grad).all() and t.grad.abs().sum() > 0 for t in (x, d, n))


@needs_native
def test_native_strategy_denoises_like_the_default():
    # The C++ blur in front of the same temporal stage: the same frames within float32 rounding, and
    # gradients (through the fused recomputation) still reach the current frame.
    frames = [make_gbuffer(1, 3, 12, 20, seed=s) for s in range(4)]
    default, native = SSGIDenoiser(), SSGIDenoiser(strategy="native")
    for x, d, n in frames:
        torch.testing.assert_close(native(x, d, n), default(x, d, n), rtol=2e-6, atol=2e-6)
    x, d, n = (t.requires_grad_() for t in frames[0])
    native(x, d, n).sum().backward()
    assert all(torch.isfinite(t.grad).all() and t.grad.abs().sum() > 0 for t in (x, d, n))


@pytest.mark.parametrize(
    ("strategy", "atrous", "emitters"),
    [
        ("auto", "auto", "auto"),
        ("fused", "fused", "torch"),
        ("compiled", "fused", "torch"),
        ("unfold", "fused", "torch"),
    ],
)
def test_the_strategy_reaches_the_quality_spatial_stages(strategy, atrous, emitters):
    den = SSGIDenoiser(preset="quality", strategy=strategy)
    assert den.atrous.strategy == atrous and den.emitter_rim.strategy == atrous
    assert den.emitters.strategy == emitters


def test_a_torch_strategy_runs_the_quality_filter_on_its_torch_path():
    x, d, n = make_gbuffer(1, 3, 12, 20)
    x[:, :, 2:4, 3:6] = 200.0  # a light: the emitter stages run too
    fused = SSGIDenoiser(preset="quality", strategy="fused", enable_temporal=False, time_passes=True)
    auto = SSGIDenoiser(preset="quality", enable_temporal=False)
    with torch.no_grad():
        got, want = fused(x, d, n), auto(x, d, n)
    assert fused.atrous.last_path == "fused" and fused.paths["blur"] == "fused"
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)


@needs_native
def test_the_native_strategy_runs_the_quality_filter_natively():
    x, d, n = make_gbuffer(1, 3, 12, 20)
    den = SSGIDenoiser(preset="quality", strategy="native", enable_temporal=False)
    with torch.no_grad():
        den(x, d, n)
    assert den.atrous.last_path == "native" and den.emitters.strategy == "native"


def test_compiled_strategy_compiles_the_moving_temporal_mode_too():
    eager, compiled = SSGIDenoiser(), SSGIDenoiser(strategy="compiled", preset="quality")
    assert not eager.temporal.moving["compiled"]
    assert compiled.blur.strategy == "compiled"
    assert compiled.temporal.moving["compiled"] and compiled.temporal.moving["moments"]
    old_order = SSGIDenoiser(strategy="compiled", preset="quality", accumulate_first=False)
    assert old_order.moments.moving["compiled"] and not old_order.temporal.moving["moments"]
    assert "compiled=True" in repr(compiled.temporal)


def _albedo_case(seed=0, H=12, W=16, dtype=torch.float32):
    x, d, n = make_gbuffer(1, 3, H, W, seed=seed, dtype=dtype)
    g = torch.Generator().manual_seed(seed)
    albedo = torch.rand(1, 3, H, W, generator=g).to(dtype)
    albedo[:, :, :3, :4] = 0.0  # not divided out (emitters, sky)
    emission = torch.zeros_like(x)
    emission[:, :, 5:7, 6:9] = 30.0
    return x + emission, d, n, albedo, emission


def test_albedo_and_emission_are_restored_exactly():
    # The filter runs on (radiance - emission) / albedo where albedo > ALBEDO_EPS; the output is multiplied
    # back and the emission added: bit for bit the plain expression, the caller's tensors left as they were.
    from torch_ssgi.pipeline import ALBEDO_EPS

    for preset, kw in (("quality", {}), ("seed", {}), ("quality", {"accumulate_first": False})):
        x, d, n, albedo, emission = _albedo_case()
        kept = [t.clone() for t in (x, d, n, albedo, emission)]
        den = SSGIDenoiser(preset=preset, enable_temporal=False, **kw)
        factor = torch.where(albedo > ALBEDO_EPS, albedo, 1.0)
        signal = (x - emission) / factor
        if den.atrous is not None:
            want = den.atrous(signal, d, n, None) * factor + emission
        else:
            want = den.blur(signal, d, n) * factor + emission
        with torch.no_grad():
            got = den(x, d, n, albedo=albedo, emission=emission)
        assert torch.equal(got, want), (preset, kw)
        assert all(torch.equal(a, b) for a, b in zip((x, d, n, albedo, emission), kept, strict=True))
        assert torch.equal(den(x, d, n, albedo=albedo, emission=emission), want)  # gradient mode too


def test_albedo_without_the_filter():
    # With the blur off: the accumulated demodulated signal times the albedo, plus the emission, frame
    # after frame (the history holds the demodulated signal).
    frames = [_albedo_case(seed=s) for s in range(3)]
    den = SSGIDenoiser(preset="quality", enable_blur=False)
    plain = SSGIDenoiser(preset="quality", enable_blur=False)
    from torch_ssgi.pipeline import ALBEDO_EPS

    for x, d, n, albedo, emission in frames:
        factor = torch.where(albedo > ALBEDO_EPS, albedo, 1.0)
        want = plain(((x - emission) / factor), d, n, emission=None, albedo=None) * factor + emission
        with torch.no_grad():
            assert torch.equal(den(x, d, n, albedo=albedo, emission=emission), want)


def test_gradients_flow_through_albedo_and_emission():
    # The same gradients as the plain expression's, to the radiance, the albedo and the emission.
    from torch_ssgi.pipeline import ALBEDO_EPS

    x, d, n, albedo, emission = _albedo_case(H=9, W=11, dtype=torch.float64)
    den = SSGIDenoiser(preset="quality", enable_temporal=False)
    w = torch.rand(x.shape, generator=torch.Generator().manual_seed(1), dtype=x.dtype)
    grads = []
    for manual in (False, True):
        r, a, e = (t.clone().requires_grad_() for t in (x, albedo, emission))
        if manual:
            factor = torch.where(a > ALBEDO_EPS, a, 1.0)
            out = den.atrous((r - e) / factor, d, n, None) * factor + e
        else:
            out = den(r, d, n, albedo=a, emission=e)
        (out * w).sum().backward()
        grads.append((r.grad, a.grad, e.grad))
    for got, want in zip(*grads, strict=True):
        assert torch.isfinite(got).all() and got.abs().sum() > 0
        torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-12)


def test_a_frame_without_lights_excludes_nothing():
    # No emitter found: the filter runs without an exclusion mask, which gives what an all-False mask
    # gives, on every a-trous path; a found light is excluded (its values kept by the seed blur).
    x, d, n = make_gbuffer(1, 3, 12, 16, seed=4)
    none = torch.zeros(1, 1, 12, 16, dtype=torch.bool)
    for kw in ({}, {"emitter_rim": False}):
        den = SSGIDenoiser(preset="quality", enable_temporal=False, **kw)
        assert torch.equal(den(x, d, n), den.atrous(x, d, n, None, exclude=none))
        for strategy in ("fused", "auto"):
            f = ATrousFilter(4, 3, 2.0, 0.1, 16.0, 6.0, 3, strategy=strategy)
            assert torch.equal(f(x, d, n, None), f(x, d, n, None, exclude=none)), strategy
    seed = SSGIDenoiser(enable_temporal=False, emitters=True)
    assert torch.equal(seed(x, d, n), bilateral_blur(x, d, n))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float16, torch.bfloat16, torch.float64])
def test_albedo_factor_is_the_albedo_above_eps_else_one(dtype):
    from torch_ssgi.pipeline import ALBEDO_EPS, albedo_factor

    special = [0.5, 0.0, -0.0, math.nan, 2.0, ALBEDO_EPS, -1.0, math.inf, -math.inf, 1.5e-3, 9e-4]
    a = torch.cat([torch.tensor(special), torch.rand(500) * 4e-3]).to(dtype).view(1, 1, 1, -1)
    want = torch.where(a > ALBEDO_EPS, a, 1.0)
    assert torch.equal(albedo_factor(a), want)
    g = a.clone().requires_grad_()
    assert torch.equal(albedo_factor(g), want)  # the autograd form: the same values
