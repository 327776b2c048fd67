"""Tests for torch_ssgi.scenes: description + validation, TOML/JSON loading, the simulator and its effects."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
import torch
from kornia.geometry.depth import depth_to_normals
from kornia.geometry.transform import remap

from torch_ssgi.scenes import (
    BUILTIN_SCENES,
    DEFAULT_SCENE,
    FLOAT16_MAX,
    Box,
    Camera,
    Effects,
    Keyframe,
    Light,
    MotionEffect,
    NoiseEffect,
    Plane,
    Scene,
    SceneError,
    SceneSimulator,
    SkyEffect,
    Sphere,
    ThinEffect,
    Wire,
    builtin_scene,
    load_scene,
    read_scene_file,
    scene_from_dict,
    simulate,
)
from torch_ssgi.scenes import hdr as hdr_module
from torch_ssgi.scenes import motion as motion_module
from torch_ssgi.scenes import noise as noise_module
from torch_ssgi.scenes import sky as sky_module
from torch_ssgi.scenes import thin as thin_module
from torch_ssgi.scenes.camera import frame_camera
from torch_ssgi.scenes.noise import frame_generator, sample_multiplier


def small(name: str, width: int = 64, height: int = 48, frames: int = 2, **changes) -> Scene:
    return dataclasses.replace(builtin_scene(name), width=width, height=height, frames=frames, **changes)


def minimal_dict(**overrides) -> dict:
    data = {
        "name": "mini",
        "width": 40,
        "height": 30,
        "frames": 2,
        "camera": {"position": [0, 1, 3], "look_at": [0, 1, 0]},
        "light": {"position": [0, 1.8, 1], "intensity": 2.0},
        "objects": [
            {"type": "plane", "point": [0, 0, -1], "normal": [0, 0, 1]},
            {"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0], "albedo": [0.5, 0.6, 0.7]},
            {"type": "sphere", "center": [0, 0.5, 0], "radius": 0.5},
            {"type": "box", "center": [0.8, 0.3, 0], "size": [0.4, 0.6, 0.4], "rotation_y": 30},
        ],
        "effects": {"noise": {"spp": 2}},
    }
    data.update(overrides)
    return data


MINIMAL_TOML = """
name = "mini"
width = 40
height = 30
frames = 2
[camera]
position = [0, 1, 3]
look_at = [0, 1, 0]
[light]
position = [0, 1.8, 1]
intensity = 2.0
[[objects]]
type = "plane"
point = [0, 0, -1]
normal = [0, 0, 1]
[[objects]]
type = "plane"
point = [0, 0, 0]
normal = [0, 1, 0]
albedo = [0.5, 0.6, 0.7]
[[objects]]
type = "sphere"
center = [0, 0.5, 0]
radius = 0.5
[[objects]]
type = "box"
center = [0.8, 0.3, 0]
size = [0.4, 0.6, 0.4]
rotation_y = 30
[effects.noise]
spp = 2
"""


# --- description, loading, validation -----------------------------------------------------------------


def test_builtin_scenes_load_with_their_documented_effects():
    assert DEFAULT_SCENE == "cornell"
    effects = {name: builtin_scene(name).effects.names for name in BUILTIN_SCENES}
    assert effects == {
        "cornell": ("noise",),
        "moving-camera": ("noise", "motion"),
        "hard-cases": ("noise", "sky", "hdr", "thin"),
        "emitter": ("noise",),
        "textured": ("noise",),
        "glossy": ("noise",),
    }
    assert builtin_scene("moving-camera").is_moving and not builtin_scene("cornell").is_moving
    assert builtin_scene("hard-cases").effects.noise.has_fireflies
    assert (
        builtin_scene("emitter").effects.noise.has_fireflies
        and builtin_scene("emitter").effects.noise.spp == 2
    )
    for name in BUILTIN_SCENES:  # small enough for the 60 s demo budget
        s = builtin_scene(name)
        assert s.width * s.height * s.frames <= 256 * 192 * 16


def test_toml_and_json_files_give_the_same_scene(tmp_path):
    toml_path, json_path = tmp_path / "s.toml", tmp_path / "s.json"
    toml_path.write_text(MINIMAL_TOML)
    json_path.write_text(json.dumps(minimal_dict()))
    from_toml, from_json = read_scene_file(toml_path), load_scene(str(json_path))
    assert from_toml == from_json == scene_from_dict(minimal_dict())
    assert isinstance(from_toml.objects[2], Sphere) and from_toml.objects[3].rotation_y == 30.0
    assert from_toml.effects.noise == NoiseEffect(spp=2)


def test_python_construction_matches_dict():
    scene = Scene(
        width=40,
        height=30,
        frames=2,
        name="mini",
        camera=Camera(position=(0, 1, 3), look_at=(0, 1, 0)),
        light=Light(position=(0, 1.8, 1), intensity=2.0),
        objects=(
            Plane((0, 0, -1), (0, 0, 1)),
            Plane((0, 0, 0), (0, 1, 0), albedo=(0.5, 0.6, 0.7)),
            Sphere((0, 0.5, 0), 0.5),
            Box((0.8, 0.3, 0), (0.4, 0.6, 0.4), rotation_y=30),
        ),
        effects=Effects(noise=NoiseEffect(spp=2)),
    )
    assert scene == scene_from_dict(minimal_dict())


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {"effects": {"blur": {}}},
            r"effects\.blur: unknown effect; expected one of noise, motion, sky, hdr, thin",
        ),
        ({"width": 3}, r"width: expected an int in \[8, 8192\], got 3"),
        ({"height": 12.5}, r"height: expected an int in \[8, 8192\], got 12\.5"),
        ({"frames": 0}, r"frames: expected an int in \[1, 10000\], got 0"),
        ({"effects": {"noise": {"spp": -1}}}, r"effects\.noise\.spp: expected an int in \[1, 4096\], got -1"),
        ({"effects": {"noise": {"samples": 4}}}, r"effects\.noise\.samples: unknown key"),
        (
            {"effects": {"sky": {"depth": "far"}}},
            r"effects\.sky\.depth: expected one of 'inf', 'zero', got 'far'",
        ),
        ({"effects": {"hdr": {"peak": 100.0}}}, r"effects\.hdr\.peak: expected a number in \(65504"),
        ({"camera": {"position": [0, 1, 3]}}, r"camera\.look_at: missing required key"),
        (
            {"camera": {"position": [0, 1], "look_at": [0, 0, 0]}},
            r"camera\.position: expected a list of 3 numbers",
        ),
        (
            {"camera": {"position": [0, 1, 3], "look_at": [0, 1, 3]}},
            r"camera\.look_at: expected a point different",
        ),
        ({"camera": {"position": [0, 1, 3], "look_at": [0, 1, 0], "fov_y": 0}}, r"camera\.fov_y: expected"),
        ({"light": {"intensity": 1.0}}, r"light\.position: missing required key"),
        ({"objects": []}, r"objects: expected at least 1 primitive"),
        (
            {"objects": [{"type": "cone"}]},
            r"objects\[0\]\.type: expected one of 'plane', 'box', 'sphere', got 'cone'",
        ),
        (
            {"objects": [{"type": "sphere", "center": [0, 0, 0], "radius": -1}]},
            r"objects\[0\]\.radius: expected a number in \(0, inf\], got -1",
        ),
        (
            {"objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 1, "radious": 2}]},
            r"objects\[0\]\.radious: unknown key",
        ),
        (
            {"objects": [{"type": "box", "center": [0, 0, 0], "size": [1, 0, 1]}]},
            r"objects\[0\]\.size: expected 3",
        ),
        (
            {"objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "albedo": [1, 2, 0]}]},
            r"objects\[0\]\.albedo\[1\]: expected a number in \[0, 1\], got 2",
        ),
        ({"colour": 1}, r"colour: unknown key"),
        ({"effects": {"motion": {}}}, r"effects\.motion: expected a moving camera"),
        (
            {
                "camera": {
                    "position": [0, 1, 3],
                    "look_at": [0, 1, 0],
                    "path": [
                        {"position": [0, 1, 3], "look_at": [0, 1, 0]},
                        {"position": [1, 1, 3], "look_at": [0, 1, 0]},
                    ],
                }
            },
            r"camera\.path: a camera path moves the camera, which needs the 'motion' effect",
        ),
        ({"effects": {"hdr": {}}}, r"effects\.hdr: expected at least one object with emission > 0"),
        (
            {
                "objects": [
                    {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "emission": [1e5, 0, 0]}
                ]
            },
            r"emission 100000 exceeds float16 range.*add the 'hdr' effect",
        ),
        ({"effects": {"thin": {"wires": []}}}, r"effects\.thin\.wires: expected at least 1 wire"),
    ],
)
def test_bad_scene_fields_name_the_field(change, message):
    with pytest.raises(SceneError, match=message):
        scene_from_dict(minimal_dict(**change))


def test_bad_scene_files(tmp_path):
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("width = [\n")
    with pytest.raises(SceneError, match=r"bad\.toml: invalid TOML"):
        load_scene(bad_toml)
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{")
    with pytest.raises(SceneError, match=r"bad\.json: invalid JSON"):
        load_scene(bad_json)
    unknown = tmp_path / "fx.toml"
    unknown.write_text(MINIMAL_TOML + "\n[effects.rain]\n")
    with pytest.raises(SceneError, match=r"fx\.toml: effects\.rain: unknown effect"):
        load_scene(unknown)
    missing = tmp_path / "missing.toml"
    missing.write_text(MINIMAL_TOML.replace("[light]\nposition = [0, 1.8, 1]\nintensity = 2.0\n", ""))
    with pytest.raises(SceneError, match=r"missing\.toml: light: missing required key"):
        load_scene(missing)
    with pytest.raises(SceneError, match=r"nowhere\.toml: scene file not found"):
        load_scene(tmp_path / "nowhere.toml")
    with pytest.raises(SceneError, match=r"unknown scene 'kitchen'; expected a built-in name \(cornell"):
        load_scene("kitchen")
    with pytest.raises(SceneError, match=r"unknown built-in scene 'kitchen'"):
        builtin_scene("kitchen")
    (tmp_path / "scene.yaml").write_text("a: 1")
    with pytest.raises(SceneError, match=r"expected a \.toml or \.json scene file, got suffix '\.yaml'"):
        read_scene_file(tmp_path / "scene.yaml")


def test_python_constructors_validate_too():
    with pytest.raises(SceneError, match=r"radius: expected a number in \(0, inf\], got -1"):
        Sphere(center=(0, 0, 0), radius=-1)
    with pytest.raises(SceneError, match=r"spp: expected an int in \[1, 4096\], got 0"):
        NoiseEffect(spp=0)
    with pytest.raises(SceneError, match=r"path: expected no keyframes \(static\) or at least 2, got 1"):
        Camera((0, 1, 3), (0, 1, 0), path=(Keyframe((0, 1, 3), (0, 1, 0)),))
    with pytest.raises(SceneError, match=r"width: expected an int"):
        dataclasses.replace(builtin_scene(), width=4)  # replace re-validates


# --- simulator: G-buffers ------------------------------------------------------------------------------


def test_frame_shapes_dtypes_and_gbuffer_invariants():
    frame = SceneSimulator(small("cornell"), dtype=torch.float64).render(0)
    H, W = 48, 64
    assert frame.depth.shape == (1, 1, H, W) and frame.normal.shape == (1, 3, H, W)
    assert frame.albedo.shape == frame.noisy.shape == frame.clean.shape == (1, 3, H, W)
    assert frame.clean.dtype == torch.float64 and frame.motion is None and frame.valid is None
    assert bool(frame.geometry.all())  # a closed room
    assert bool((frame.depth > 0).all()) and bool(torch.isfinite(frame.depth).all())
    assert torch.allclose(frame.normal.norm(dim=1), torch.ones(1, H, W, dtype=torch.float64))
    assert bool((frame.clean >= 0).all()) and float(frame.clean.max()) <= FLOAT16_MAX


def test_depth_and_normals_agree_with_kornia_depth_to_normals():
    scene = small("cornell", width=128, height=96, frames=1)
    frame = SceneSimulator(scene, dtype=torch.float64).render(0)
    cam = frame_camera(scene.camera, 0, 1, 128, 96, dtype=torch.float64)
    from_depth = depth_to_normals(frame.depth, cam.K)  # view space, from depth gradients
    view_normals = torch.einsum("ij,bjhw->bihw", cam.world_from_view[0, :3, :3].T, frame.normal)
    # Only where the 3x3 neighbourhood is one flat surface (normals equal), away from the border.
    n = frame.normal
    same = torch.ones_like(frame.depth, dtype=torch.bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            same &= (torch.roll(n, (dy, dx), (2, 3)) - n).abs().amax(1, keepdim=True) < 1e-9
    same[..., :2, :] = same[..., -2:, :] = same[..., :, :2] = same[..., :, -2:] = False
    cos = (from_depth * view_normals).sum(1, keepdim=True).abs()[same]
    assert same.float().mean() > 0.5
    # Flat patches that share a normal but not a surface (box top beside the floor) see a depth jump.
    assert float(torch.quantile(cos, 0.02)) > 0.999
    assert float(cos.median()) > 0.99999


# --- noise ---------------------------------------------------------------------------------------------


def _relative_noise(scene: Scene) -> tuple[torch.Tensor, torch.Tensor]:
    frame = SceneSimulator(scene, dtype=torch.float64).render(0)
    lit = frame.clean[:, 0] > 1e-3
    return frame.noisy[:, 0][lit] / frame.clean[:, 0][lit], frame.clean


@pytest.mark.parametrize("spp", [1, 4, 16])
def test_noise_variance_falls_as_one_over_spp(spp):
    base = small("cornell", width=128, height=96, frames=1)
    scene = dataclasses.replace(base, effects=Effects(noise=NoiseEffect(spp=spp, seed=3)))
    ratio, _ = _relative_noise(scene)
    # Var[noisy / clean] = 1 / spp; ~12k pixels: the estimate's relative error is ~3-6 %.
    assert float(ratio.var()) * spp == pytest.approx(1.0, rel=0.12)
    assert float(ratio.mean()) == pytest.approx(1.0, abs=4 / math.sqrt(spp * ratio.numel()))


def test_firefly_variance_matches_its_formula_and_is_heavy_tailed():
    config = NoiseEffect(spp=4, firefly_probability=0.02, firefly_energy=0.3)
    m = sample_multiplier((1, 1, 512, 512), config, torch.Generator().manual_seed(0), dtype=torch.float64)
    assert float(m.mean()) == pytest.approx(1.0, abs=0.01)
    assert float(m.var()) == pytest.approx(config.variance_factor, rel=0.05)
    plain = sample_multiplier((1, 1, 512, 512), NoiseEffect(spp=4), torch.Generator().manual_seed(0))
    # A spike (e / p = 15 per sample) lifts a pixel above 3x its mean: ~8 % of pixels, vs ~0.2 % without.
    assert float((m > 3).double().mean()) > 10 * float((plain > 3).double().mean())
    assert float((m > 3).double().mean()) == pytest.approx(1 - (1 - 0.02) ** 4, rel=0.1)


def test_noise_is_unbiased_over_seeds():
    base = small("cornell", width=32, height=24, frames=1)
    seeds = 64
    total = None
    for seed in range(seeds):
        scene = dataclasses.replace(base, effects=Effects(noise=NoiseEffect(spp=1, seed=seed)))
        frame = SceneSimulator(scene, dtype=torch.float64).render(0)
        total = frame.noisy if total is None else total + frame.noisy
    mean, clean = total / seeds, frame.clean
    lit = clean > 1e-3
    z = (mean - clean)[lit] / (clean[lit] / math.sqrt(seeds))  # per-pixel z-score, std clean / sqrt(n)
    assert abs(float(z.mean())) < 4 / math.sqrt(z.numel())  # global mean: unbiased
    assert float((z.abs() > 4).float().mean()) < 0.005  # per pixel: no systematic outliers


def test_noise_is_reproducible_and_independent():
    scene = small("cornell", width=96, height=72, frames=2)
    a0, a1 = SceneSimulator(scene).render(0), SceneSimulator(scene).render(1)
    assert torch.equal(a0.noisy, SceneSimulator(scene).render(0).noisy)
    assert not torch.equal(a0.noisy, a1.noisy)  # each frame its own draw
    other = dataclasses.replace(scene, effects=Effects(noise=NoiseEffect(spp=4, seed=99)))
    assert not torch.equal(a0.noisy, SceneSimulator(other).render(0).noisy)
    m = sample_multiplier((1, 1, 256, 256), NoiseEffect(spp=2), frame_generator(0, 0), dtype=torch.float64)
    e = (m - m.mean())[0, 0]
    for shift in ((0, 1), (1, 0)):
        corr = float((e * torch.roll(e, shift, (0, 1))).mean() / e.var())
        assert abs(corr) < 0.02


def test_no_noise_returns_the_clean_signal_and_never_draws(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("noise code ran for a noise-free scene")

    monkeypatch.setattr(noise_module, "noisy_estimate", boom)
    monkeypatch.setattr(noise_module, "sample_multiplier", boom)
    scene = dataclasses.replace(small("cornell"), effects=Effects())
    sim = SceneSimulator(scene)
    frame = sim.render(0)
    assert frame.noisy is frame.clean
    assert set(frame.timings_ms) == {"geometry", "shading"}


# --- effects absent means not computed ------------------------------------------------------------------


def _raise(*args, **kwargs):
    raise AssertionError("an absent effect's code ran")


@pytest.mark.parametrize(
    ("module", "functions"),
    [
        (motion_module, ("motion_vectors", "first_frame_motion")),
        (sky_module, ("sky_radiance", "sky_depth_value")),
        (hdr_module, ("scale_emission", "emission_scale")),
        (thin_module, ("rasterize_wires",)),
    ],
)
def test_static_cornell_never_calls_absent_effects(monkeypatch, module, functions):
    for name in functions:
        monkeypatch.setattr(module, name, _raise)
    sim = SceneSimulator(small("cornell", frames=3))
    frames = list(sim)
    assert all(f.motion is None and f.valid is None for f in frames)
    assert set(sim.timings_ms) == {"geometry", "shading", "noise"}


def test_cost_is_reported_per_effect_present():
    sim = SceneSimulator(small("hard-cases"))
    frame = sim.render(0)
    assert set(frame.timings_ms) == {"geometry", "thin", "sky", "shading", "hdr", "noise"}
    assert all(ms >= 0 for ms in frame.timings_ms.values())
    sim.render(1)
    assert sim.timings_ms["geometry"] >= frame.timings_ms["geometry"]
    moving = SceneSimulator(small("moving-camera"))
    moving.render(0)
    assert "motion" in moving.timings_ms


# --- motion ----------------------------------------------------------------------------------------------


def _warp(image: torch.Tensor, motion: torch.Tensor) -> torch.Tensor:
    """Samples ``image`` (previous frame) at ``pixel + motion``; kornia's index coordinates (centre = x)."""
    _, _, H, W = image.shape
    ys, xs = torch.meshgrid(
        torch.arange(H, dtype=image.dtype), torch.arange(W, dtype=image.dtype), indexing="ij"
    )
    return remap(image, xs + motion[:, 0], ys + motion[:, 1], mode="bilinear", align_corners=True)


def test_motion_vectors_reproject_the_previous_clean_frame():
    scene = small("moving-camera", width=128, height=96, frames=6)
    frames = simulate(scene, dtype=torch.float64)
    for prev, cur in zip(frames[2:], frames[3:], strict=False):
        valid = cur.valid.expand_as(cur.clean)
        assert 0.75 < float(cur.valid.float().mean()) < 0.995  # mostly valid, with disocclusions
        warped = _warp(prev.clean, cur.motion)
        error = ((warped - cur.clean).abs() / (cur.clean + 0.05))[valid]
        still = ((prev.clean - cur.clean).abs() / (cur.clean + 0.05))[valid]
        assert float(error.median()) < 0.01
        assert float(error.mean()) < 0.03
        assert float(still.mean()) > 5 * float(error.mean())  # the vectors do the work: zero motion fails
        assert float(cur.motion.abs().max()) > 1.0


def test_motion_matches_a_hand_computed_translation():
    # A wall at z = -2 seen from z = 3: every pixel has depth 5; moving the camera by +0.1 in x moves
    # the wall by -fx * 0.1 / 5 on screen, so prev_pixel = pixel + fx * 0.02 (x), 0 (y).
    scene = Scene(
        width=40,
        height=30,
        frames=2,
        camera=Camera(
            (0, 0, 3),
            (0, 0, -2),
            fov_y=40.0,
            path=(Keyframe((0, 0, 3), (0, 0, -2)), Keyframe((0.1, 0, 3), (0.1, 0, -2))),
        ),
        light=Light((0, 0, 2)),
        objects=(Plane((0, 0, -2), (0, 0, 1)),),
        effects=Effects(motion=MotionEffect()),
    )
    first, second = simulate(scene, dtype=torch.float64)
    fx = 0.5 * 30 / math.tan(math.radians(20))
    assert torch.allclose(second.motion[:, 0], torch.full((1, 30, 40), fx * 0.02, dtype=torch.float64))
    assert torch.allclose(second.motion[:, 1], torch.zeros(1, 30, 40, dtype=torch.float64), atol=1e-9)
    expected_valid = torch.zeros(1, 1, 30, 40, dtype=torch.bool)
    expected_valid[..., : 40 - math.ceil(fx * 0.02 - 0.5)] = True  # the right edge came from off screen
    assert torch.equal(second.valid, expected_valid)
    assert not bool(first.valid.any()) and not bool(first.motion.any())  # no previous frame


def test_random_access_equals_sequential_rendering():
    scene = small("moving-camera", width=48, height=36, frames=4)
    sequential = simulate(scene)
    alone = SceneSimulator(scene).render(2)
    for key in ("depth", "normal", "noisy", "clean", "motion", "valid"):
        assert torch.equal(getattr(alone, key), getattr(sequential[2], key)), key
    with pytest.raises(IndexError, match=r"index: expected an int in \[0, 4\), got 4"):
        SceneSimulator(scene).render(4)


# --- sky, hdr, thin --------------------------------------------------------------------------------------


@pytest.mark.parametrize("depth_mode", ["inf", "zero"])
def test_sky_pixels_have_no_geometry(depth_mode):
    base = small("hard-cases", frames=1)
    scene = dataclasses.replace(
        base, effects=dataclasses.replace(base.effects, sky=SkyEffect(depth=depth_mode))
    )
    frame = SceneSimulator(scene).render(0)
    sky = ~frame.geometry
    assert 0.1 < float(sky.float().mean()) < 0.9
    expected = math.inf if depth_mode == "inf" else 0.0
    assert bool((frame.depth[sky] == expected).all())
    assert bool((frame.normal.abs().sum(1, keepdim=True)[sky] == 0).all())
    assert torch.equal(frame.noisy * sky, frame.clean * sky)  # sky radiance is not noisy
    assert bool((frame.clean.amin(1, keepdim=True)[sky] > 0).all())


def test_open_scene_without_sky_is_an_error():
    base = small("hard-cases", frames=1)
    scene = dataclasses.replace(base, effects=dataclasses.replace(base.effects, sky=None))
    with pytest.raises(SceneError, match=r"frame 0: \d+ pixels hit no geometry; add the 'sky' effect"):
        SceneSimulator(scene).render(0)


def test_hdr_goes_beyond_float16_only_with_the_effect():
    with_hdr = SceneSimulator(small("hard-cases", frames=1)).render(0)
    assert float(with_hdr.clean.max()) == pytest.approx(2.0e5, rel=1e-3)
    assert bool(torch.isinf(with_hdr.clean.half()).any())
    base = small("hard-cases", frames=1)
    without = SceneSimulator(dataclasses.replace(base, effects=dataclasses.replace(base.effects, hdr=None)))
    assert float(without.render(0).clean.max()) < FLOAT16_MAX


def _emitter_and_ceiling_ring(frame):
    """Masks (H, W) of the visible emitter pixels and of the ceiling pixels within 3 pixels of them."""
    emitter = (frame.albedo.sum(1) == 0)[0] & (frame.clean.sum(1) > 0)[0]
    near = torch.nn.functional.max_pool2d(emitter[None, None].double(), 7, 1, 3)[0, 0] > 0
    ceiling = (frame.normal[0, 1] < -0.999) & ~emitter
    return emitter, near & ceiling


def test_emitter_scene_has_a_visible_light_coplanar_with_a_much_darker_ceiling():
    # What the real renders have and cornell does not: the panel is lit by nothing but itself, so the
    # ceiling beside it (coplanar: the same normal, the same depth to within the seed's sigma_depth) gets
    # only indirect light; cornell's point light under the ceiling lights it to ~60% of the panel.
    frame = SceneSimulator(small("emitter", width=256, height=192, frames=1), dtype=torch.float64).render(0)
    emitter, ring = _emitter_and_ceiling_ring(frame)
    share = float(emitter.double().mean())
    assert 0.003 < share < 0.02  # ~1% of the pixels, like the light
    assert int(ring.sum()) > 100
    lum = frame.clean.mean(1)[0]
    assert float(lum[emitter].min()) > 40 * float(lum[ring].max())
    assert float(lum[emitter].min()) > 100 * float(lum[ring].mean())
    ys, xs = torch.nonzero(emitter, as_tuple=True)
    row = int(ys.float().median())  # a row through the panel: the ceiling on both sides of it
    left, right = int(xs[ys == row].min()) - 2, int(xs[ys == row].max()) + 2
    for col in (left, right):
        assert ring[row, col]
        assert abs(float(frame.depth[0, 0, row, col] - frame.depth[0, 0, row, (left + right) // 2])) < 0.1
        assert torch.allclose(frame.normal[0, :, row, col], frame.normal[0, :, row, (left + right) // 2])
    cornell = SceneSimulator(small("cornell", width=256, height=192, frames=1), dtype=torch.float64).render(0)
    c_emitter, c_ring = _emitter_and_ceiling_ring(cornell)
    c_lum = cornell.clean.mean(1)[0]
    assert float(c_lum[c_ring].max()) > 0.3 * float(c_lum[c_emitter].min())  # why the new scene exists


def test_emitter_scene_noise_is_on_the_surfaces_not_on_the_light():
    frame = SceneSimulator(small("emitter", width=128, height=96, frames=1), dtype=torch.float64).render(0)
    emitter, ring = _emitter_and_ceiling_ring(frame)
    assert torch.equal(frame.noisy[..., emitter], frame.clean[..., emitter])  # a camera ray hits the light
    ratio = (frame.noisy / frame.clean)[:, 0][0][ring]
    assert float(ratio.std()) > 0.4  # 2 spp with fireflies: noisy right next to the light
    surfaces = (frame.albedo.sum(1) > 0)[0]
    rel = (frame.noisy / frame.clean)[:, 0][0][surfaces]
    assert float(rel.mean()) == pytest.approx(1.0, abs=0.05)
    config = builtin_scene("emitter").effects.noise
    assert float(rel.var()) == pytest.approx(config.variance_factor, rel=0.25)


def test_thin_wires_are_exactly_one_pixel_wide():
    wire_albedo = (0.123, 0.456, 0.789)
    scene = Scene(
        width=64,
        height=48,
        frames=1,
        camera=Camera((0, 1, 4), (0, 1, 0)),
        light=Light((0, 3, 3), intensity=5.0),
        objects=(Plane((0, 0, -1), (0, 0, 1)),),
        effects=Effects(
            thin=ThinEffect(
                (
                    Wire((-0.3, -2, 1), (0.2, 4, 1), albedo=wire_albedo),
                    Wire((-4, 1.3, 0), (4, 1.0, 0), albedo=wire_albedo),
                )
            )
        ),
    )
    frame = SceneSimulator(scene, dtype=torch.float64).render(0)
    is_wire = (frame.albedo - torch.tensor(wire_albedo, dtype=torch.float64).view(1, 3, 1, 1)).abs().amax(
        1
    ) < 1e-9
    assert int(is_wire.sum()) > 48
    # The mostly-vertical wire: exactly one pixel per row in its own column band; the horizontal one: one per
    # column. Where they cross, the nearer (z = 1) wins; each row/column still has its pixel.
    rows = is_wire[0].sum(1)
    cols = is_wire[0].sum(0)
    assert bool((rows >= 1).all()) and bool((cols >= 1).all())
    band = is_wire[0, :, 20:44]  # away from the crossing, the vertical wire alone
    top = band[:5].sum(1)
    assert bool((top == 1).all())
    wire_depth = frame.depth[0, 0][is_wire[0]]
    assert float(wire_depth.max()) < 5.0  # in front of the back wall at depth 5
    assert torch.allclose(frame.normal.norm(dim=1)[is_wire], torch.ones(1, dtype=torch.float64))


# --- textures, materials and proxy lights (what the renderer reads; the simulator approximates some) -------


def test_checkered_plane_albedo_follows_the_plane_frame():
    from torch_ssgi.scenes.geometry import checker_albedo, plane_frame

    plane = Plane(
        (0, 0, 0), (0, 1, 0), albedo=(0.9, 0.9, 0.9), checker_size=0.5, checker_albedo=(0.1, 0.2, 0.3)
    )
    t, b = plane_frame(plane.normal)
    assert (
        abs(sum(x * y for x, y in zip(t, b, strict=True))) < 1e-12
        and abs(sum(x * y for x, y in zip(t, plane.normal, strict=True))) < 1e-12
    )
    uv = torch.tensor(
        [[0.25, 0.25], [0.75, 0.25], [0.75, 0.75], [-0.25, 0.25], [1.25, -0.25]], dtype=torch.float64
    )
    points = uv[:, :1] * torch.tensor(t, dtype=torch.float64) + uv[:, 1:] * torch.tensor(
        b, dtype=torch.float64
    )
    got = checker_albedo(plane, points)
    odd = [False, True, False, True, True]
    for row, is_odd in zip(got.tolist(), odd, strict=True):
        assert row == pytest.approx([0.1, 0.2, 0.3] if is_odd else [0.9, 0.9, 0.9])


def test_simulated_textured_scene_shows_both_checker_colours():
    frame = simulate(small("textured", 64, 48, 1))[0]
    floor_dark = (
        (frame.albedo - torch.tensor([0.12, 0.12, 0.12]).view(1, 3, 1, 1)).abs().amax(1) < 1e-6
    ).sum()
    floor_light = (
        (frame.albedo - torch.tensor([0.8, 0.8, 0.78]).view(1, 3, 1, 1)).abs().amax(1) < 1e-6
    ).sum()
    assert floor_dark > 50 and floor_light > 50


def test_plastic_is_shaded_as_diffuse_by_the_simulator():
    scene = small("glossy", 32, 24, 1)
    matte = dataclasses.replace(
        scene, objects=tuple(dataclasses.replace(o, material="diffuse") for o in scene.objects)
    )
    assert torch.equal(simulate(scene)[0].clean, simulate(matte)[0].clean)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Sphere((0, 0, 0), 1.0, material="metal"), r"material: expected one of 'diffuse', 'plastic'"),
        (
            lambda: Box((0, 0, 0), (1, 1, 1), material="plastic", roughness=0.0),
            r"roughness: expected a number in \[0.01, 1\]",
        ),
        (
            lambda: Plane((0, 0, 0), (0, 1, 0), checker_size=-1.0),
            r"checker_size: expected a number in \[0, 1000\]",
        ),
        (
            lambda: Plane((0, 0, 0), (0, 1, 0), checker_albedo=(2, 0, 0)),
            r"checker_albedo\[0\]: expected a number in \[0, 1\]",
        ),
    ],
)
def test_bad_material_and_texture_fields(make, match):
    with pytest.raises(SceneError, match=match):
        make()


def test_proxy_light_must_name_an_emitter():
    scene = builtin_scene("emitter")
    assert scene.light.proxy_for == "light panel"
    with pytest.raises(
        SceneError,
        match=r"light.proxy_for: expected the name of an emitting object \(emitters: 'light panel'\), "
        r"got 'lamp'",
    ):
        dataclasses.replace(scene, light=dataclasses.replace(scene.light, proxy_for="lamp"))


def test_loader_reads_material_checker_and_proxy_keys():
    data = minimal_dict()
    data["objects"][1].update(
        {"checker_size": 0.25, "checker_albedo": [0.1, 0.1, 0.1], "material": "plastic"}
    )
    data["objects"][2].update({"material": "plastic", "roughness": 0.3})
    scene = scene_from_dict(data)
    assert scene.objects[1].checker_size == 0.25 and scene.objects[2].roughness == 0.3
    data["objects"][2]["checker_size"] = 0.5  # a sphere has no checker
    with pytest.raises(SceneError, match=r"objects\[2\].checker_size: unknown key"):
        scene_from_dict(data)
