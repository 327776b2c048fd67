"""Every built-in scene renders; the effects the simulator approximates (texture, gloss) are rendered."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from render_support import quiet_render, tiny

from torch_ssgi.render import translate
from torch_ssgi.scenes import BUILTIN_SCENES, builtin_scene, simulate


@pytest.mark.parametrize("name", BUILTIN_SCENES)
def test_every_builtin_scene_renders(mitsuba, name):
    frames = quiet_render(
        tiny(name, frames=2 if builtin_scene(name).is_moving else 1), spp=1, reference_spp=4
    )
    for f in frames:
        assert torch.isfinite(f.noisy).all() and (f.noisy >= 0).all() and f.noisy.amax() > 0
        assert (f.motion is None) == (not builtin_scene(name).is_moving)


def test_textured_albedo_is_the_simulators_checkerboard(mitsuba):
    scene = tiny("textured", 64, 48)
    f, s = quiet_render(scene)[0], simulate(scene)[0]
    both = f.geometry & s.geometry
    off = ((f.albedo - s.albedo).abs().amax(1, keepdim=True) > 1e-3) & both
    assert off.sum() <= 0.02 * both.sum()  # only where two walls meet at a pixel centre
    floor = s.depth.new_tensor([0.8, 0.8, 0.78]).view(1, 3, 1, 1)
    dark = s.depth.new_tensor([0.12, 0.12, 0.12]).view(1, 3, 1, 1)
    is_floor = ((f.albedo - floor).abs().amax(1) < 1e-4).sum()
    is_dark = ((f.albedo - dark).abs().amax(1) < 1e-4).sum()
    assert is_floor > 50 and is_dark > 50  # both squares are seen


def test_glossy_objects_reflect_the_panel(mitsuba):
    scene = tiny("glossy", 48, 36)
    matte = dataclasses.replace(
        scene, objects=tuple(dataclasses.replace(o, material="diffuse") for o in scene.objects)
    )
    shiny_f, matte_f = quiet_render(scene, reference_spp=64)[0], quiet_render(matte, reference_spp=64)[0]
    assert torch.equal(shiny_f.albedo, matte_f.albedo) and torch.equal(shiny_f.depth, matte_f.depth)
    ball = (shiny_f.albedo - shiny_f.albedo.new_tensor([0.15, 0.3, 0.75]).view(1, 3, 1, 1)).abs().amax(
        1
    ) < 1e-4
    assert ball.sum() > 20
    shiny, dull = shiny_f.clean.amax(1)[ball], matte_f.clean.amax(1)[ball]
    assert (
        shiny.max() > 1.3 * dull.max()
    )  # a highlight of the panel on the ball (Fresnel ~4% at normal incidence)


def test_translation_drops_a_proxy_light_and_keeps_a_point_light(mitsuba):
    assert "light" not in translate.scene_dict(builtin_scene("emitter"))
    light = translate.scene_dict(builtin_scene("cornell"))["light"]
    intensity = builtin_scene("cornell").light.intensity
    assert light["radius"] == translate.LIGHT_RADIUS
    assert light["emitter"]["radiance"]["value"][0] == pytest.approx(intensity / translate.LIGHT_RADIUS**2)


def test_hard_cases_has_sky_and_wires(mitsuba):
    d = translate.scene_dict(builtin_scene("hard-cases"))
    assert d["sky"]["type"] == "envmap"
    assert sum(k.startswith("wire_") for k in d) == len(builtin_scene("hard-cases").effects.thin.wires)
