"""torch_ssgi.render.render_scene: the simulator's frame conventions on tiny real renders."""

from __future__ import annotations

import math

import pytest
import torch
from render_support import quiet_render, tiny

from torch_ssgi.render import LowReferenceWarning, render_scene
from torch_ssgi.scenes import SceneFrame, simulate


def _agree(rendered: SceneFrame, simulated: SceneFrame, *, outliers: float):
    """Fraction of geometry pixels whose depth/normal/albedo differ is at most ``outliers``."""
    both = rendered.geometry & simulated.geometry
    depth_off = ((rendered.depth - simulated.depth).abs() > 1e-3 * simulated.depth.abs()) & both
    normal_off = ((rendered.normal - simulated.normal).norm(dim=1, keepdim=True) > 1e-2) & both
    albedo_off = ((rendered.albedo - simulated.albedo).abs().amax(1, keepdim=True) > 1e-3) & both
    n = both.sum().item()
    assert n > 0.5 * both.numel()
    for name, off in (("depth", depth_off), ("normal", normal_off), ("albedo", albedo_off)):
        assert off.sum().item() <= outliers * n, f"{name}: {off.sum().item()} of {n} pixels differ"


def test_gbuffer_and_motion_match_the_simulators_ray_caster(mitsuba):
    # moving-camera has no visible light: the pixel-centre G-buffer is the same ray cast as the simulator's.
    scene = tiny("moving-camera", 24, 18, frames=3)
    rendered, simulated = quiet_render(scene), simulate(scene)
    for r, s in zip(rendered, simulated, strict=True):
        assert torch.equal(r.geometry, s.geometry)
        _agree(r, s, outliers=0.0)
        assert torch.allclose(r.motion, s.motion, atol=5e-3), (r.motion - s.motion).abs().max()
        assert torch.equal(r.valid, s.valid)
    assert not rendered[0].valid.any() and rendered[2].valid.float().mean() > 0.5
    assert rendered[2].motion.abs().amax() > 0.2  # the camera does move


def test_static_scene_frames_have_the_simulators_shapes_and_no_motion(mitsuba):
    scene = tiny("cornell", 19, 13, frames=2)
    frames = quiet_render(scene)
    sim = simulate(scene)
    for f, s in zip(frames, sim, strict=True):
        for key in ("depth", "normal", "albedo", "noisy", "clean", "geometry"):
            got, want = getattr(f, key), getattr(s, key)
            assert got.shape == want.shape and got.dtype == want.dtype, key
        assert f.motion is None and f.valid is None
        assert sorted(f.timings_ms) == ["gbuffer", "noisy", "reference"]
        assert torch.isfinite(f.noisy).all() and (f.noisy >= 0).all()
    assert torch.equal(frames[0].clean, frames[1].clean)  # one reference for a static camera
    assert not torch.equal(frames[0].noisy, frames[1].noisy)  # a new noise draw per frame
    # The normals face the camera; the light sphere (the point light's stand-in) is the only disagreement.
    _agree(frames[0], sim[0], outliers=0.03)


def test_cornell_point_light_becomes_a_visible_bright_sphere(mitsuba):
    scene = tiny("cornell", 64, 48)
    f = quiet_render(scene, spp=4)[0]
    assert f.clean.amax() > 100  # the sphere's radiance intensity / r^2 = 880 at its centre


def test_emitter_panel_is_the_light(mitsuba):
    scene = tiny("emitter", 64, 48)
    f = quiet_render(scene, reference_spp=64)[0]
    panel = f.clean.amax(1, keepdim=True) > 5
    assert panel.any()  # the panel is seen, at its radiance (14, 13, 11.5)
    assert f.clean[:, 0][panel[:, 0]].max() == pytest.approx(14.0, rel=1e-3)
    lit = f.clean[~panel.expand_as(f.clean)]
    assert 0.0 < lit.mean() < 2.0  # the room is lit by the panel alone (no point light, no ambient)


def test_same_seed_same_frames_other_seed_other_noise(mitsuba):
    scene = tiny("cornell")
    a, b, c = (quiet_render(scene, seed=s)[0] for s in (7, 7, 8))
    assert torch.equal(a.noisy, b.noisy) and torch.equal(a.clean, b.clean)
    assert not torch.equal(a.noisy, c.noisy) and not torch.equal(a.clean, c.clean)


def test_noise_is_unbiased_and_falls_with_spp(mitsuba):
    scene = tiny(
        "moving-camera", 32, 24, frames=1, camera=tiny("cornell").camera, effects=tiny("cornell").effects
    )
    low = quiet_render(scene, spp=2, reference_spp=256)[0]
    high = quiet_render(scene, spp=32, reference_spp=256)[0]
    ref = low.clean
    assert low.noisy.mean().item() == pytest.approx(ref.mean().item(), rel=0.1)
    err_low = (low.noisy - ref).pow(2).mean()
    err_high = (high.noisy - ref).pow(2).mean()
    assert err_high < 0.5 * err_low  # 16x the samples: far less noise


def test_sky_pixels_follow_the_sky_effect(mitsuba):
    scene = tiny("hard-cases", 32, 24)
    f = quiet_render(scene, reference_spp=32)[0]
    s = simulate(scene)[0]
    sky = ~f.geometry
    assert sky.any()
    assert (sky != ~s.geometry).float().mean() < 0.05  # wires: cylinders here, one-pixel lines there
    assert (
        torch.isinf(f.depth[sky]).all() and (f.normal * sky).abs().sum() == 0 and (f.albedo * sky).sum() == 0
    )
    # Deep inside the sky (no partial coverage), the reference sees the sky radiance of the simulator.
    inner = sky & ~torch.nn.functional.max_pool2d((~sky).float(), 3, 1, 1).bool()
    assert inner.any()
    ratio = f.clean[inner.expand_as(f.clean)] / s.clean[inner.expand_as(s.clean)]
    assert (ratio - 1).abs().max().item() < 0.05  # per pixel and channel: the gradient's orientation too


def test_sky_zero_depth(mitsuba):
    import dataclasses

    scene = tiny("hard-cases", 16, 12)
    fx = dataclasses.replace(scene.effects, sky=dataclasses.replace(scene.effects.sky, depth="zero"))
    f = quiet_render(dataclasses.replace(scene, effects=fx))[0]
    assert (f.depth[~f.geometry] == 0).all() and (f.depth[f.geometry] > 0).all()


def test_hdr_emission_beyond_float16(mitsuba):
    f = quiet_render(tiny("hard-cases", 48, 36), reference_spp=16)[0]
    assert f.clean.amax() > 65504 and torch.isfinite(f.clean).all()


def test_open_scene_without_sky_is_an_error(mitsuba):
    import dataclasses

    from torch_ssgi.scenes import SceneError

    scene = tiny("hard-cases")
    scene = dataclasses.replace(scene, effects=dataclasses.replace(scene.effects, sky=None))
    with pytest.raises(SceneError, match="hit no geometry.*'sky' effect"):
        quiet_render(scene)


def test_low_reference_spp_warns(mitsuba):
    with pytest.warns(LowReferenceWarning, match="reference_spp=8 < 4096"):
        render_scene(tiny("cornell"), spp=1, reference_spp=8, cache=False)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"spp": 0}, r"spp: expected an int in \[1, 1048576\], got 0"),
        ({"spp": 2.5}, "spp: expected an int"),
        ({"reference_spp": True}, "reference_spp: expected an int"),
        ({"frames": 0}, "frames: expected an int"),
        ({"size": (4, 12)}, "size: width: expected an int in"),
        ({"size": 16}, r"size: expected \(width, height\)"),
        ({"seed": -1}, "seed: expected an int"),
    ],
)
def test_bad_arguments_name_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        render_scene(tiny("cornell"), **kwargs)


def test_bad_scene_and_cache_types():
    with pytest.raises(TypeError, match="scene: expected a torch_ssgi.scenes.Scene, got str"):
        render_scene("cornell")
    with pytest.raises(TypeError, match="cache: expected a bool or a folder path, got int"):
        render_scene(tiny("cornell"), cache=3)


def test_missing_mitsuba_says_how_to_install(monkeypatch):
    import sys

    from torch_ssgi.render import RendererUnavailable, _mitsuba

    monkeypatch.setattr(_mitsuba, "_loaded", None)
    monkeypatch.setitem(sys.modules, "mitsuba", None)  # import mitsuba -> ImportError
    with pytest.raises(RendererUnavailable, match=r"pip install 'torch-ssgi\[render\]'") as info:
        render_scene(tiny("cornell"), cache=False)
    assert isinstance(info.value, ImportError)


def test_odd_sizes_and_a_single_frame(mitsuba):
    f = quiet_render(tiny("emitter", 9, 17))[0]
    assert f.noisy.shape == (1, 3, 17, 9) and f.depth.shape == (1, 1, 17, 9)
    assert math.isfinite(f.depth.max().item())


def test_box_filter_keeps_the_noise_of_neighbouring_pixels_independent(mitsuba):
    scene = tiny("cornell", 48, 36)
    a, b = (quiet_render(scene, spp=1, seed=s)[0].noisy for s in (1, 2))
    err = (a - b).mean(1)[0]  # two independent renders: their difference is noise only
    err = (err - err.mean()) / err.std()
    right = (err[:, 1:] * err[:, :-1]).mean().item()
    down = (err[1:] * err[:-1]).mean().item()
    assert abs(right) < 0.1 and abs(down) < 0.1  # a wider (e.g. Gaussian) filter correlates neighbours


def test_emission_is_the_directly_seen_part_of_the_noisy_frame(mitsuba):
    scene = tiny("emitter", 48, 36)
    plain = quiet_render(scene)[0]
    f = quiet_render(scene, emission=True)[0]
    assert plain.emission is None and torch.equal(plain.noisy, f.noisy)  # asking for it changes nothing
    assert f.emission.shape == f.noisy.shape and "emission" in f.timings_ms
    reflected = f.noisy - f.emission
    assert (reflected >= -1e-4 * f.noisy.amax()).all()  # the same samples: never more than the frame
    panel = f.emission.amax(1) > 0
    assert 0 < panel.sum() < 0.05 * panel.numel()  # only the ceiling panel emits
    inner = f.emission.amax(1) > 13.9  # every sample of the pixel hit the panel: (14, 13, 11.5)
    assert inner.any() and (reflected.amax(1)[inner] < 1.0).all()  # the panel's black surface reflects none


def test_emission_must_be_a_bool():
    with pytest.raises(TypeError, match="emission: expected a bool, got str"):
        render_scene(tiny("cornell"), emission="yes")
