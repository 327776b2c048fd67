"""Tests for SSGIDenoiser(preset=...): "seed" is the seed's pipeline, "quality" the variance-guided filter."""

from __future__ import annotations

import dataclasses
import math

import kornia
import pytest
import torch
from conftest import make_gbuffer

from torch_ssgi import SSGIDenoiser, TemporalAccumulation, bilateral_blur
from torch_ssgi.atrous import atrous_filter
from torch_ssgi.emitter_rim import EVIDENCE_REACH, emitter_segment, filter_among
from torch_ssgi.emitters import bright_at, find_emitters
from torch_ssgi.pipeline import PRESETS
from torch_ssgi.scenes import builtin_scene, simulate
from torch_ssgi.scenes.metrics import display, exposure_for
from torch_ssgi.variance import luminance_moments, moments_variance, spatial_variance


def _filter_kw(cfg, sigma_depth=0.1):
    """The quality preset's a-trous settings (its depth sigma scaled from the constructor's)."""
    return dict(
        passes=cfg["passes"],
        kernel_size=cfg["kernel_size"],
        sigma_luminance=cfg["sigma_luminance"],
        variance_kernel_size=cfg["variance_kernel_size"],
        sigma_depth=sigma_depth * cfg["sigma_depth_scale"],
        depth_step_power=cfg["depth_step_power"],
        prefilter_luminance=cfg["prefilter_luminance"],
    )


def test_seed_preset_is_the_default_and_exact():
    frames = [make_gbuffer(1, 3, 12, 16, seed=s) for s in range(3)]
    a, b = SSGIDenoiser(), SSGIDenoiser(preset="seed")
    manual = TemporalAccumulation(0.1)
    assert a.preset == "seed"
    for x, d, n in frames:
        want = manual(bilateral_blur(x, d, n))
        torch.testing.assert_close(a(x, d, n), want, rtol=0, atol=0)
        torch.testing.assert_close(b(x, d, n), want, rtol=0, atol=0)


def test_quality_preset_without_the_new_stages_is_atrous_then_temporal():
    cfg = PRESETS["quality"]
    frames = [make_gbuffer(1, 3, 12, 16, seed=s) for s in range(6)]
    den = SSGIDenoiser(preset="quality", emitters=False, accumulate_first=False)
    assert den.passes == ("blur", "temporal")
    manual, moments = TemporalAccumulation(0.1), TemporalAccumulation(0.1)
    kw = _filter_kw(cfg)
    for i, (x, d, n) in enumerate(frames):
        m = moments(luminance_moments(x))
        # Before 4 frames: the filter's own spatial estimate (variance=None).
        var = moments_variance(m) if i + 1 >= 4 else None
        want = manual(atrous_filter(x, d, n, var, **kw))
        torch.testing.assert_close(den(x, d, n), want, rtol=0, atol=0)
    den.reset()
    assert den.moments.history is None and den.temporal.history is None


@pytest.mark.parametrize("moving", [False, True])
def test_quality_preset_accumulates_the_samples_then_filters(moving):
    # SVGF's order: emitters found on the raw frame, the samples accumulated (moving mode; zero motion for
    # a static camera), the temporal moments' variance over the frames the mean holds, then the filter.
    cfg = PRESETS["quality"]
    assert cfg["accumulate_first"] and cfg["emitters"] and not cfg["firefly"]
    frames = [make_gbuffer(1, 3, 12, 16, seed=s) for s in range(6)]
    for i, (x, *_) in enumerate(frames):
        x[:, :, 2:4, 2:5] = 200.0  # a light
        if i % 2:
            x[:, :, 4, 3] = 100.0  # half its samples: coverage evidence, the rim joins the light
    den = SSGIDenoiser(preset="quality")
    assert den.passes == ("temporal", "blur")
    assert not cfg["accumulate_clamp"] and not den.temporal.moving["clamp"]
    # The samples' history without the clip box; their moments in the same pass, never clipped: what a
    # second unclipped accumulator of the moments gives.
    assert den.temporal.moving["moments"] and den.moments is None
    manual, moments = TemporalAccumulation(0.1, clamp=False), TemporalAccumulation(0.1, clamp=False)
    kw = _filter_kw(cfg)
    for i, (x, d, n) in enumerate(frames):
        motion = torch.full((1, 2, 12, 16), 0.25 * i) if moving else torch.zeros(1, 2, 12, 16)
        found = find_emitters(x, d, n)
        assert found.sum() == 6
        # The light and its rim where the rim shows coverage (a bright ring pixel within reach).
        ring = emitter_segment(found, cfg["emitter_rim"]) & ~found
        near = emitter_segment(ring & bright_at(x, d, n, ring), EVIDENCE_REACH)
        exclude = found | (ring & near)
        assert exclude.sum() == (20 if i % 2 else 6)
        acc = manual(x, motion=motion, depth=d, normal=n)
        m = moments(luminance_moments(x), motion=motion, depth=d, normal=n)
        length = moments.history_length
        var = None
        if bool((length >= 4).any()):
            # Too short a history: the filter's spatial estimate, which the excluded pixels (no geometry
            # to the filter) give no weight either.
            var = torch.where(
                length >= 4,
                moments_variance(m) / length.clamp(1, 19),
                spatial_variance(
                    acc,
                    d.masked_fill(exclude, math.inf),
                    n,
                    kernel_size=cfg["variance_kernel_size"],
                    sigma_depth=kw["sigma_depth"],
                ),
            )
        want = atrous_filter(acc, d, n, var, exclude=exclude, **kw)
        # ... then the light and its rim filtered among themselves only.
        want = filter_among(
            want,
            d,
            n,
            exclude,
            kernel_size=cfg["rim_kernel_size"],
            sigma_spatial=cfg["sigma_spatial"],
            sigma_depth=0.1 * cfg["rim_sigma_depth_scale"],
        )
        got = den(x, d, n, motion if moving else None)
        # The filter computes the variance itself: equal to the one above to float32 rounding.
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)
        # No light reaches the room: outside the segment the filter never read it (50x the light changes
        # nothing there beyond float rounding of the native variance estimate).
        away = ~emitter_segment(exclude).expand_as(x)
        lit = acc.clone()
        lit[exclude.expand_as(x)] = 1e4
        ref = atrous_filter(lit, d, n, var, exclude=exclude, **kw)
        torch.testing.assert_close(got[away], ref[away], rtol=1e-3, atol=1e-4)
    assert bool((length >= 4).any()) or moving


def test_emission_is_kept_out_of_the_filter():
    x, d, n = make_gbuffer(1, 3, 12, 16, seed=1)
    emission = torch.zeros_like(x)
    emission[:, :, 3:5, 4:8] = 50.0
    emission[:, :, 3, 3] = 25.0  # a sub-pixel edge: half the samples hit the light
    for preset in ("seed", "quality"):
        den = SSGIDenoiser(preset=preset, enable_temporal=False)
        out = den(x + emission, d, n, emission=emission)
        torch.testing.assert_close(out - emission, den(x, d, n), rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match="emission: expected shape"):
        den(x, d, n, emission=emission[:, :2])


def test_emitter_rim_flag():
    assert SSGIDenoiser(preset="quality").emitter_rim.rim == PRESETS["quality"]["emitter_rim"]
    assert SSGIDenoiser(preset="quality", emitter_rim=False).emitter_rim is None
    assert SSGIDenoiser(preset="quality", emitters=False).emitter_rim is None  # goes with the emitters
    assert SSGIDenoiser(preset="quality", emitter_rim=2).emitter_rim.rim == 2
    with pytest.raises(ValueError, match="emitter_rim: needs the quality preset's a-trous filter"):
        SSGIDenoiser(emitter_rim=1)
    with pytest.raises(ValueError, match="emitter_rim: needs"):
        SSGIDenoiser(preset="quality", emitters=False, emitter_rim=1)
    with pytest.raises(ValueError, match="rim: expected an int >= 0, got -1"):
        SSGIDenoiser(preset="quality", emitter_rim=-1)
    # Kept raw, the light keeps its values; with its rim, the rim's 2-spp pixel is averaged.
    x, d, n = make_gbuffer(1, 3, 12, 16, seed=3)
    x[:, :, 2:4, 2:5] = 200.0
    x[:, :, 4, 3] = 100.0
    raw = SSGIDenoiser(preset="quality", enable_temporal=False, emitter_rim=False)(x, d, n)
    rim = SSGIDenoiser(preset="quality", enable_temporal=False)(x, d, n)
    assert torch.equal(raw[:, :, 2:4, 2:5], x[:, :, 2:4, 2:5])
    assert 0.5 < rim[0, 0, 4, 3] < 200.0 and rim[0, 0, 4, 3] != raw[0, 0, 4, 3]


def test_new_stage_flags():
    with pytest.raises(TypeError, match="emitters: expected a bool"):
        SSGIDenoiser(preset="quality", emitters="yes")
    with pytest.raises(TypeError, match="accumulate_first: expected a bool"):
        SSGIDenoiser(preset="quality", accumulate_first=1)
    with pytest.raises(ValueError, match="accumulate_first: needs the quality preset's a-trous filter"):
        SSGIDenoiser(accumulate_first=True)
    # The seed preset with emitters: the blur, with the lights keeping their own values.
    x, d, n = make_gbuffer(1, 3, 12, 16, seed=2)
    x[:, :, 2:4, 2:5] = 80.0
    out = SSGIDenoiser(enable_temporal=False, emitters=True)(x, d, n)
    assert torch.equal(out[:, :, 2:4, 2:5], x[:, :, 2:4, 2:5])
    blur = bilateral_blur(x, d, n)
    keep = ~find_emitters(x, d, n).expand_as(x)
    torch.testing.assert_close(out[keep], blur[keep], rtol=0, atol=0)


def test_quality_moving_mode_and_gradients():
    x, d, n = (t.double() for t in make_gbuffer(1, 3, 10, 12))
    motion = torch.zeros(1, 2, 10, 12, dtype=torch.double)
    den = SSGIDenoiser(preset="quality")
    for _ in range(5):
        out = den(x, d, n, motion)
    assert torch.isfinite(out).all() and den.temporal.history_length.min() == 5
    assert den.temporal.moments.shape == (1, 2, 10, 12) and den.temporal.moments.dtype == torch.float64
    xg = x.clone().requires_grad_()
    den(xg, d, n, motion).sum().backward()
    assert torch.isfinite(xg.grad).all() and xg.grad.abs().sum() > 0


def test_albedo_demodulation():
    x, d, n = make_gbuffer(1, 3, 12, 16)
    albedo = torch.rand(1, 3, 12, 16) * 0.8 + 0.1
    albedo[:, :, 0:3] = 0.0  # emitter rows: not divided out
    den = SSGIDenoiser(preset="quality", enable_temporal=False)
    out = den(x * albedo.clamp_min(1e-3).where(albedo > 1e-3, 1.0), d, n, albedo=albedo)
    assert torch.isfinite(out).all()
    seed = SSGIDenoiser(enable_temporal=False)
    base = x.where(albedo <= 1e-3, x * albedo)
    want = bilateral_blur(x, d, n).where(albedo > 1e-3, bilateral_blur(base, d, n)) * albedo.where(
        albedo > 1e-3, 1.0
    )
    torch.testing.assert_close(
        seed(base, d, n, albedo=albedo)[:, :, 3:], want[:, :, 3:], rtol=1e-5, atol=1e-6
    )
    with pytest.raises(ValueError, match="albedo: expected shape"):
        den(x, d, n, albedo=albedo[:, :, :5])


def test_bad_preset():
    with pytest.raises(ValueError, match="preset: expected one of 'seed', 'quality', got 'best'"):
        SSGIDenoiser(preset="best")
    with pytest.raises(TypeError, match="firefly: expected a bool"):
        SSGIDenoiser(firefly=1)


def test_firefly_option():
    x, d, n = make_gbuffer(1, 3, 12, 16)
    x[:, :, 6, 6] = 500.0
    plain = SSGIDenoiser(preset="quality", enable_temporal=False)(x, d, n)
    clamped = SSGIDenoiser(preset="quality", enable_temporal=False, firefly=True)(x, d, n)
    assert clamped.max() < plain.max()


def _psnr(a, b, e):
    return float(kornia.metrics.psnr(display(a, e), display(b, e), 1.0))


@pytest.mark.parametrize("name,bound", [("cornell", 34.0), ("hard-cases", 34.0), ("emitter", 30.0)])
def test_noise_free_image_is_barely_changed(name, bound):
    # The bound: on a noise-free frame the quality filter's output stays above `bound` dB PSNR (display
    # space) against its input and closer to it than the seed blur (which blurs noise-free images too).
    # Measured at 128x96 with the 4-pass preset: cornell 35.5 dB (seed 32.9), hard-cases 41.6 (38.0),
    # emitter 30.8 (29.2): at the light's edge the spatial variance of the signal itself is large, so the
    # luminance term lets some of the light bleed, though less than the seed blur does.
    scene = builtin_scene(name)
    scene = dataclasses.replace(scene, frames=1, width=128, height=96)
    f = simulate(scene)[0]
    e = exposure_for(f.clean, f.geometry)
    q = SSGIDenoiser(preset="quality", enable_temporal=False)(f.clean, f.depth, f.normal)
    s = SSGIDenoiser(enable_temporal=False)(f.clean, f.depth, f.normal)
    assert torch.isfinite(q).all()
    pq, ps = _psnr(q, f.clean, e), _psnr(s, f.clean, e)
    assert pq > bound and pq > ps, (pq, ps)


def test_hard_cases_fp16_sky_nan():
    x, d, n = make_gbuffer(1, 3, 16, 18)
    d[:, :, :3] = math.inf
    n[:, :, :3] = 0
    x[:, 0, 8, 8] = math.nan
    for dtype in (torch.float16, torch.float32):
        den = SSGIDenoiser(preset="quality")
        for _ in range(5):
            out = den(x.to(dtype), d.to(dtype), n.to(dtype))
        assert out.dtype == dtype and torch.isfinite(out).all()
