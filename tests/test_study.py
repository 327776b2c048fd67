"""The accuracy-vs-time study still runs: its smallest configuration, in-process, with sane outputs.

No timing assertions (CI machines vary); this proves the study, its tables and its plots work end to end.
"""

from __future__ import annotations

import importlib.util
import json
import math

import pytest
from typer.testing import CliRunner

from torch_ssgi import study
from torch_ssgi.cli import app


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    return study.run_study(study.smoke_options(), out), out


def test_files_written(smoke):
    results, out = smoke
    md = out / "accuracy_vs_time_smoke.md"
    assert md.is_file() and (out / "accuracy_vs_time_smoke.json").is_file()
    text = md.read_text()
    for heading in (
        "## Floors",
        "## Blur settings",
        "## Temporal settings",
        "## Whole denoisers",
        "## Quality",
        "## Scaling with pixel",
    ):
        assert heading in text
    assert "| setting | size | median ms |" in text and "x mem" in text and "x cmp" in text
    assert "- torch:" in text and "- date:" in text  # machine_header
    if importlib.util.find_spec("matplotlib") is not None:
        for name in results["plots"]:
            png = out / name
            assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert len(results["plots"]) == 3


def test_rows_are_sane(smoke):
    results, out = smoke
    data = json.loads((out / "accuracy_vs_time_smoke.json").read_text())
    floors = data["floors"]
    assert floors["bandwidth_gbs"] > 0 and floors["gflops"] > 0
    blur = {r["config"]: r for r in data["blur"]}
    for name in (
        "auto k5",
        "fused k3",
        "fused k5",
        "unfold k5",
        "native k5",
        "fused k5 float16",
        "fused k5 bfloat16",
        "kornia joint_bilateral k5",
    ):
        assert name in blur, name
    for r in data["blur"] + data["temporal"]:
        assert r["median_ms"] > 0 and r["min_ms"] <= r["median_ms"] <= r["max_ms"]
        assert r["x_mem_floor"] > 0 and r["x_compute_floor"] > 0
        if r["backend"] != "opencv":
            assert math.isfinite(r["rel_l2_err"]) and r["rel_l2_err"] >= 0
    # float32 strategies agree with the float64 formula to float32 rounding; half precision does not
    assert blur["auto k5"]["path"] in ("native", "fused") and blur["fused k5"]["path"] == "fused"
    for name in ("fused k5", "unfold k5", "native k5"):
        assert blur[name]["rel_l2_err"] < 1e-5, name
    assert blur["fused k5 bfloat16"]["rel_l2_err"] > blur["fused k5"]["rel_l2_err"]
    modes = {r["mode"] for r in data["temporal"]}
    assert modes == set(study.TEMPORAL_MODES)
    scenes = {r["scene"] for r in data["quality"]}
    assert scenes == set(study.smoke_options().scenes)
    for r in data["quality"]:
        assert 0 < r["psnr"] < 100 and -1 <= r["ssim"] <= 1
    assert set(data["fits"]["pixels"]) == {"fused", "temporal"}
    denoisers = {r["config"]: r for r in data["denoisers"]}
    assert 'SSGIDenoiser(preset="quality") + motion' in denoisers and "SSGIDenoiser() spatial" in denoisers
    assert all(r["median_ms"] > 0 and r["x_peer"] > 0 for r in denoisers.values())
    if any(name.startswith("OIDN") for name in denoisers):
        assert {"OIDN fast", "OIDN fast + albedo, normal"} <= set(denoisers)
    # every whole denoiser also stands in the quality table, on every scene
    quality = {(r["config"], r["scene"]) for r in data["quality"]}
    assert {(c, s) for c in denoisers for s in scenes} <= quality
    assert any("simulator's only" in n for n in data["notes"])


def test_findings_are_in_the_report(smoke):
    results, out = smoke
    text = (out / "accuracy_vs_time_smoke.md").read_text()
    for line in study.findings(results):
        assert f"- {line}" in text
    assert "Pareto front of PSNR vs time, hard-cases" in text


@pytest.mark.parametrize("options", [study.quick_options, study.smoke_options])
def test_fast_options_use_the_simulator_only(options):
    assert options().real_scenes == ()


def test_full_options_measure_the_defaults_and_the_renders():
    opts = study.full_options()
    assert "auto" in opts.strategies and "quality" in opts.denoiser_presets
    assert set(opts.real_scenes) == {"emitter", "cornell", "hard-cases"}
    assert set(opts.oidn_qualities) == {"fast", "balanced", "high"}


def test_bench_command_is_registered():
    result = CliRunner().invoke(app, ["bench", "--help"])
    assert result.exit_code == 0
    assert "--quick" in result.output and "--out" in result.output


def test_render_rewrites_from_json(smoke, tmp_path):
    results, out = smoke
    files = study.render(out / "accuracy_vs_time_smoke.json", tmp_path)
    assert files[0].read_text().startswith("# Accuracy vs time")
    assert all(f.is_file() for f in files)


@pytest.mark.parametrize("options", [study.full_options, study.quick_options])
def test_study_measures_the_quality_preset(options):
    # The README picks the quality preset from the study, so the study must time the preset's own filter.
    from torch_ssgi.pipeline import PRESETS

    q = PRESETS["quality"]
    assert (q["kernel_size"], q["passes"], q["sigma_luminance"]) in options().atrous
