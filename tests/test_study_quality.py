"""torch_ssgi.study.quality: the scenes (simulated; rendered where the renderer is) and their rows."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from test_study_denoisers import needs_oidn

from torch_ssgi import render as render_pkg
from torch_ssgi.study import (
    blur_cases,
    denoiser_cases,
    load_scenes,
    run_quality,
    smoke_options,
    temporal_cases,
)
from torch_ssgi.study.quality import RENDER_SUFFIX, temporal_base


def _opts(**kw):
    return dataclasses.replace(
        smoke_options(), scenes=("cornell",), scene_frames=2, scene_size=(24, 16), **kw
    )


def test_quick_and_smoke_use_the_simulator_with_a_note():
    notes = []
    scenes = load_scenes(_opts(), notes)
    assert list(scenes) == ["cornell"] and len(scenes["cornell"][1]) == 2
    assert any("simulator's only (smoke options)" in n for n in notes)


def test_renders_join_the_scenes_when_the_renderer_answers(monkeypatch):
    calls = []

    def fake_render(scene, **kw):
        calls.append((scene.name, kw))
        from torch_ssgi.scenes import simulate

        return simulate(dataclasses.replace(scene, frames=1, width=24, height=16))

    monkeypatch.setattr(render_pkg, "render_scene", fake_render)
    notes = []
    scenes = load_scenes(_opts(real_scenes=("emitter",), real_spp=3, real_reference_spp=64), notes)
    assert list(scenes) == ["cornell", "emitter" + RENDER_SUFFIX]
    assert calls == [("emitter", {"spp": 3, "reference_spp": 64, "frames": 1})]
    assert any("path-traced by Mitsuba 3" in n and "3 spp, reference 64 spp" in n for n in notes)


def test_without_the_renderer_the_simulator_scenes_stay(monkeypatch):
    def unavailable(scene, **kw):
        raise render_pkg.RendererUnavailable("Mitsuba is not installed: pip install 'torch-ssgi[render]'")

    monkeypatch.setattr(render_pkg, "render_scene", unavailable)
    notes = []
    scenes = load_scenes(_opts(real_scenes=("emitter", "cornell")), notes)
    assert list(scenes) == ["cornell"]
    assert any("renderer is not installed" in n and "pip install" in n for n in notes)


def test_rows_per_setting_and_scene():
    opts = _opts()
    scenes = load_scenes(opts)
    blur = [c for c in blur_cases(opts, False, False) if c.kernel == 5 and c.group in ("kernel", "strategy")]
    dcases = [c for c in denoiser_cases(opts, False)]
    with torch.no_grad():
        rows = run_quality(opts, scenes, blur, [], None, None, dcases)
    names = [r["config"] for r in rows]
    assert names[0] == "noisy input" and "fused k5" in names and "auto k5" not in names  # same formula
    assert set(c.name for c in dcases) <= set(names)
    for r in rows:
        assert r["scene"] == "cornell" and r["frames"] == 2 and 0 < r["psnr"] < 100
    assert temporal_base(blur).name == "auto k5"
    assert temporal_base([]).name == "fused k5"


@pytest.mark.parametrize("frames", [1, 2])
def test_settings_without_history_run_on_the_first_frames(frames):
    needs_oidn()
    opts = _opts(spatial_frames=frames)
    blur = [c for c in blur_cases(opts, False, False) if c.name == "fused k3"]
    temporal = [c for c in temporal_cases(opts, False) if c.mode == "seed"]
    rows = run_quality(opts, load_scenes(opts), blur, temporal, None, None, denoiser_cases(opts, True))
    per_frame = [r for r in rows if r["kind"] in ("input", "blur", "oidn") or r["config"].endswith("spatial")]
    with_history = [r for r in rows if r not in per_frame]
    assert len(per_frame) == 1 + 1 + 2 + 2 and all(r["frames"] == frames for r in per_frame)
    assert len(with_history) == 1 + 2 and all(r["frames"] == 2 for r in with_history)
