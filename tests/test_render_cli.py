"""``torch-ssgi render``: the simulate layout from real renders, its warning and its one-line errors."""

from __future__ import annotations

import re

import numpy as np
import pytest
from typer.testing import CliRunner

from torch_ssgi.cli import app

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_render_writes_the_simulate_layout_and_denoise_reads_it(mitsuba, tmp_path):
    rendered, simulated = tmp_path / "r.npz", tmp_path / "s.npz"
    common = ("--scene", "moving-camera", "--frames", "3", "--size", "20x14")
    result = invoke("render", *common, "--spp", "2", "--reference-spp", "8", "--no-cache", "--out", rendered)
    assert result.exit_code == 0, result.stderr
    assert re.search(r"warning: reference_spp=8 < 4096", result.stderr)
    assert invoke("simulate", *common, "--out", simulated).exit_code == 0
    with np.load(rendered) as r, np.load(simulated) as s:
        assert sorted(r.files) == sorted(s.files)
        for key in s.files:
            assert r[key].shape == s[key].shape and r[key].dtype == s[key].dtype, key
        assert (r["radiance"] != r["clean"]).any()
    result = invoke("denoise", rendered, "--out", tmp_path / "den")
    assert result.exit_code == 0, result.stderr
    assert (tmp_path / "den" / "denoised.npz").is_file()
    assert not list(tmp_path.glob(".*tmp*"))


def test_render_static_scene_has_no_motion_key(mitsuba, tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_SSGI_RENDER_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "c"  # the suffix is added
    args = (
        "render",
        "--scene",
        "cornell",
        "--frames",
        "2",
        "--size",
        "16x12",
        "--reference-spp",
        "4",
        "--out",
    )
    result = invoke(*args, out)
    assert result.exit_code == 0, result.stderr
    assert list((tmp_path / "cache").glob("*.npz"))  # the cache was used
    with np.load(tmp_path / "c.npz") as data:
        assert "motion" not in data.files and data["radiance"].shape == (2, 3, 12, 16)


def _one_line_error(result, pattern: str) -> None:
    assert result.exit_code == 2, (result.exit_code, result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("torch-ssgi: error: "), result.stderr
    assert re.search(pattern, lines[0]), lines[0]


@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        (("--renderer", "cycles"), r"--renderer: expected one of mitsuba, got 'cycles'"),
        (("--spp", "0"), r"--spp: expected an int in \[1, 1048576\], got 0"),
        (("--reference-spp", "-3"), r"--reference-spp: expected an int"),
        (("--seed", "-1"), r"--seed: expected an int"),
        (("--size", "big"), r"--size: expected WIDTHxHEIGHT"),
        (("--scene", "kitchen"), r"unknown scene 'kitchen'"),
    ],
)
def test_render_bad_options_are_one_line_errors(tmp_path, args, pattern):
    _one_line_error(invoke("render", *args, "--out", tmp_path / "x.npz"), pattern)
    assert not (tmp_path / "x.npz").exists()


def test_render_without_mitsuba_says_how_to_install(tmp_path, monkeypatch):
    import sys

    from torch_ssgi.render import _mitsuba

    monkeypatch.setattr(_mitsuba, "_loaded", None)
    monkeypatch.setitem(sys.modules, "mitsuba", None)
    result = invoke("render", "--size", "16x12", "--frames", "1", "--out", tmp_path / "x.npz")
    _one_line_error(result, r"pip install 'torch-ssgi\[render\]'")


def test_render_emission_key_on_request(mitsuba, tmp_path):
    out = tmp_path / "e.npz"
    args = ("--scene", "emitter", "--frames", "1", "--size", "16x12", "--reference-spp", "4", "--no-cache")
    result = invoke("render", *args, "--emission", "--out", out)
    assert result.exit_code == 0, result.stderr
    with np.load(out) as data:
        assert data["emission"].shape == data["radiance"].shape == (1, 3, 12, 16)
        assert (data["emission"] <= data["radiance"] + 1e-4).all()
