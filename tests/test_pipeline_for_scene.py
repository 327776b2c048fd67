"""Tests for SSGIDenoiser's optional stages, for_scene and per-pass timings."""

from __future__ import annotations

import dataclasses

import kornia.metrics
import pytest
import torch
from conftest import make_gbuffer

from torch_ssgi import BilateralBlur, SSGIDenoiser, TemporalAccumulation
from torch_ssgi.scenes import Effects, builtin_scene, simulate
from torch_ssgi.scenes.metrics import display, exposure_for


def small(name: str, frames: int = 6, **changes):
    return dataclasses.replace(builtin_scene(name), width=96, height=72, frames=frames, **changes)


def test_default_denoiser_is_unchanged_blur_then_temporal():
    x, d, n = make_gbuffer(B=1, H=17, W=33)
    denoiser, blur, temporal = SSGIDenoiser(), BilateralBlur(), TemporalAccumulation()
    assert denoiser.passes == ("blur", "temporal")
    for t in range(3):
        xt = x * (1 + 0.1 * t)
        assert torch.equal(denoiser(xt, d, n), temporal(blur(xt, d, n)))
    assert denoiser.timings == {}  # no timing unless asked for


@pytest.mark.parametrize(
    ("blur", "temporal", "passes"),
    [
        (True, False, ("blur",)),
        (False, True, ("temporal",)),
        (False, False, ()),
    ],
)
def test_stages_can_be_disabled(blur, temporal, passes):
    x, d, n = make_gbuffer(B=1, H=17, W=33)
    denoiser = SSGIDenoiser(enable_blur=blur, enable_temporal=temporal)
    assert denoiser.passes == passes
    ref_blur, ref_temporal = BilateralBlur(), TemporalAccumulation()
    for t in range(2):
        xt = x * (1 + 0.5 * t)
        expected = ref_blur(xt, d, n) if blur else xt
        expected = ref_temporal(expected) if temporal else expected
        assert torch.equal(denoiser(xt, d, n), expected)
    if not passes:
        assert denoiser(x, d, n) is x  # identity: no copy, no work
    assert f"passes={passes}" in repr(denoiser)


def test_identity_still_checks_its_inputs():
    x, d, n = make_gbuffer(B=1, H=17, W=33)
    identity = SSGIDenoiser(enable_blur=False, enable_temporal=False)
    with pytest.raises(ValueError, match=r"depth: expected shape \(1, 1, 17, 33\) to match radiance"):
        identity(x, d[..., :-1], n)
    with pytest.raises(TypeError, match=r"enable_blur: expected a bool, got 1"):
        SSGIDenoiser(enable_blur=1)


def test_time_passes_reports_ms_of_the_last_call_per_enabled_pass():
    x, d, n = make_gbuffer(B=1, H=17, W=33)
    denoiser = SSGIDenoiser(time_passes=True)
    denoiser(x, d, n)
    assert set(denoiser.timings) == {"blur", "temporal"}
    assert all(ms > 0 for ms in denoiser.timings.values())
    denoiser.enable_temporal = False
    denoiser(x, d, n)
    assert set(denoiser.timings) == {"blur"}


def test_for_scene_enables_only_the_needed_passes():
    assert SSGIDenoiser.for_scene(builtin_scene("cornell")).passes == ("blur", "temporal")
    assert SSGIDenoiser.for_scene(builtin_scene("hard-cases")).passes == ("blur", "temporal")
    assert SSGIDenoiser.for_scene(builtin_scene("moving-camera")).passes == ("blur", "temporal")
    clean = dataclasses.replace(builtin_scene("cornell"), effects=Effects())
    assert SSGIDenoiser.for_scene(clean).passes == ()
    tuned = SSGIDenoiser.for_scene(
        builtin_scene("cornell"), blend_factor=0.25, kernel_size=7, time_passes=True
    )
    assert tuned.temporal.blend_factor == 0.25 and tuned.blur.kernel_size == 7 and tuned.time_passes
    with pytest.raises(TypeError, match=r"for_scene: enable_temporal is decided by the scene"):
        SSGIDenoiser.for_scene(builtin_scene("cornell"), enable_temporal=True)
    with pytest.raises(TypeError, match=r"scene: expected a torch_ssgi.scenes.Scene, got str"):
        SSGIDenoiser.for_scene("cornell")


def test_noise_free_scene_is_passed_through_untouched():
    scene = dataclasses.replace(small("cornell", frames=2), effects=Effects())
    denoiser = SSGIDenoiser.for_scene(scene)
    for frame in simulate(scene):
        assert denoiser(frame.noisy, frame.depth, frame.normal) is frame.clean


def _mse(a, b):
    return float(((a - b) ** 2).mean())


def test_for_scene_denoiser_beats_the_noisy_input_on_cornell():
    scene = small("cornell")
    denoiser = SSGIDenoiser.for_scene(scene)
    for frame in simulate(scene):
        out = denoiser(frame.noisy, frame.depth, frame.normal)
    exposure = exposure_for(frame.clean)
    truth = display(frame.clean, exposure)
    psnr_noisy = float(kornia.metrics.psnr(display(frame.noisy, exposure), truth, 1.0))
    psnr_out = float(kornia.metrics.psnr(display(out, exposure), truth, 1.0))
    assert psnr_out > psnr_noisy + 6.0
    # In radiance the emitter's edge (same depth and normal as the ceiling) bleeds, so the gain is smaller.
    assert _mse(out, frame.clean) < 0.5 * _mse(frame.noisy, frame.clean)


def test_moving_scene_reprojects_and_the_seed_blend_would_smear():
    # Why for_scene's temporal pass needs motion for a moving camera: without reprojection, history
    # pixels belong to other surfaces; with it, accumulation beats the blur alone.
    scene = small("moving-camera")
    moving = SSGIDenoiser.for_scene(scene)
    blur_only, seed = SSGIDenoiser(enable_temporal=False), SSGIDenoiser()
    assert moving.passes == ("blur", "temporal")
    for frame in simulate(scene):
        a = blur_only(frame.noisy, frame.depth, frame.normal)
        b = seed(frame.noisy, frame.depth, frame.normal)
        c = moving(frame.noisy, frame.depth, frame.normal, frame.motion)
    assert _mse(a, frame.clean) < 0.5 * _mse(b, frame.clean)
    assert _mse(c, frame.clean) < _mse(a, frame.clean)
    assert _mse(a, frame.clean) < 0.5 * _mse(frame.noisy, frame.clean)
