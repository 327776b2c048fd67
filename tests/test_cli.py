"""End-to-end tests of the torch-ssgi console script (typer's CliRunner, tiny scenes in tmp_path)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from torch_ssgi.cli import app

runner = CliRunner()

MOVING_TOML = """
name = "tiny-moving"
width = 48
height = 36
frames = 3
[camera]
position = [-0.3, 1, 3]
look_at = [0, 1, 0]
path = [{ position = [-0.3, 1, 3], look_at = [0, 1, 0] }, { position = [0.3, 1, 3], look_at = [0, 1, 0] }]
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
[[objects]]
type = "plane"
point = [0, 2, 0]
normal = [0, -1, 0]
[[objects]]
type = "sphere"
center = [0, 0.6, 0.5]
radius = 0.4
[effects.noise]
spp = 2
[effects.motion]
"""


def invoke(*args: str):
    return runner.invoke(app, [str(a) for a in args])


def assert_one_line_error(result, pattern: str) -> None:
    assert result.exit_code == 2, (result.exit_code, result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("torch-ssgi: error: ")
    assert "Traceback" not in result.stderr + result.stdout
    import re

    assert re.search(pattern, lines[0]), lines[0]


@pytest.mark.parametrize("command", [[], ["demo"], ["denoise"], ["simulate"], ["scenes"]])
def test_help_on_every_command(command):
    result = invoke(*command, "--help")
    assert result.exit_code == 0, result.stderr
    assert "Usage:" in result.stdout


def test_demo_on_tiny_cornell_writes_grid_and_metrics(tmp_path):
    out = tmp_path / "demo"
    result = invoke("demo", "--scene", "cornell", "--frames", "4", "--size", "64x48", "--out", out)
    assert result.exit_code == 0, result.stderr
    assert {p.name for p in out.iterdir()} == {"grid.png", "metrics.json", "metrics.txt"}
    report = json.loads((out / "metrics.json").read_text())
    assert report["scene"] == "cornell" and report["frames"] == 4 and report["passes"] == ["blur", "temporal"]
    noisy, den = report["metrics"]["noisy"], report["metrics"]["denoised"]
    assert den["psnr"] > noisy["psnr"] + 3.0
    assert den["ssim"] > noisy["ssim"]
    assert den["flicker"] < noisy["flicker"]
    assert set(report["ms_per_pass"]) == {"blur", "temporal"} and all(
        v > 0 for v in report["ms_per_pass"].values()
    )
    assert set(report["ms_per_simulated_stage"]) == {"geometry", "shading", "noise"}
    text = (out / "metrics.txt").read_text()
    assert "PSNR" in text and "SSIM" in text and "flicker" in text and "denoise: blur" in text
    assert "PSNR" in result.stdout
    grid = Image.open(out / "grid.png")
    assert grid.width == 5 * 192 and grid.height > 144  # 5 panels, small frames upscaled x3


def test_demo_with_a_moving_scene_file(tmp_path):
    scene = tmp_path / "moving.toml"
    scene.write_text(MOVING_TOML)
    result = invoke("demo", "--scene", scene, "--out", tmp_path / "out")
    assert result.exit_code == 0, result.stderr
    report = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert report["passes"] == ["blur", "temporal"] and report["effects"] == ["noise", "motion"]
    assert "motion" in report["ms_per_simulated_stage"]
    assert Image.open(tmp_path / "out" / "grid.png").width == 6 * 192  # + the disocclusion mask


def test_demo_noise_free_scene_is_identity(tmp_path):
    scene = tmp_path / "clean.toml"
    scene.write_text(MOVING_TOML.replace("[effects.noise]\nspp = 2\n", ""))
    result = invoke("demo", "--scene", scene, "--out", tmp_path / "out")
    assert result.exit_code == 0, result.stderr
    report = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert report["passes"] == [] and report["metrics"]["denoised"]["psnr"] == "inf"


@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        (["demo", "--scene", "kitchen"], r"unknown scene 'kitchen'; expected a built-in name"),
        (["demo", "--scene", "missing.toml"], r"missing\.toml: scene file not found"),
        (["demo", "--frames", "0"], r"--frames: frames: expected an int in \[1, 10000\], got 0"),
        (["demo", "--size", "big"], r"--size: expected WIDTHxHEIGHT"),
        (["demo", "--size", "4x4"], r"--size: width: expected an int in \[8, 8192\], got 4"),
        (
            ["demo", "--strategy", "magic"],
            r"--strategy: expected one of auto, fused, unfold, compiled, native",
        ),
        (["denoise", "nothing.npz", "--out", "o"], r"nothing\.npz: file not found"),
    ],
)
def test_user_errors_are_one_line(tmp_path, monkeypatch, args, pattern):
    monkeypatch.chdir(tmp_path)
    assert_one_line_error(invoke(*args), pattern)


def test_bad_scene_files_are_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("width = [\n")
    assert_one_line_error(invoke("demo", "--scene", bad, "--out", tmp_path), r"bad\.toml: invalid TOML")
    unknown = tmp_path / "fx.toml"
    unknown.write_text(MOVING_TOML + "[effects.fog]\n")
    assert_one_line_error(
        invoke("demo", "--scene", unknown, "--out", tmp_path), r"effects\.fog: unknown effect"
    )
    keyless = tmp_path / "keyless.json"
    keyless.write_text(json.dumps({"width": 32, "height": 32, "frames": 1}))
    assert_one_line_error(
        invoke("demo", "--scene", keyless, "--out", tmp_path), r"camera: missing required key"
    )


def test_simulate_then_denoise_round_trip(tmp_path):
    npz = tmp_path / "frames.npz"
    result = invoke("simulate", "--scene", "cornell", "--frames", "3", "--size", "40x30", "--out", npz)
    assert result.exit_code == 0, result.stderr
    with np.load(npz) as data:
        assert data["radiance"].shape == (3, 3, 30, 40) and data["depth"].shape == (3, 1, 30, 40)
        assert "motion" not in data.files
        noisy, clean = data["radiance"], data["clean"]
    result = invoke("denoise", npz, "--out", tmp_path / "den")
    assert result.exit_code == 0, result.stderr
    with np.load(tmp_path / "den" / "denoised.npz") as data:
        denoised = data["denoised"]
    assert denoised.shape == noisy.shape and denoised.dtype == np.float32
    assert ((denoised[-1] - clean[-1]) ** 2).mean() < ((noisy[-1] - clean[-1]) ** 2).mean()
    assert (tmp_path / "den" / "preview.png").is_file()


def test_denoise_single_frame_keeps_its_layout(tmp_path):
    rng = np.random.default_rng(0)
    path = tmp_path / "one.npz"
    normal = np.zeros((3, 20, 30), np.float32)
    normal[2] = 1
    np.savez(path, radiance=rng.random((3, 20, 30)), depth=np.ones((20, 30)), normal=normal)
    result = invoke("denoise", path, "--out", tmp_path / "o", "--no-temporal")
    assert result.exit_code == 0, result.stderr
    with np.load(tmp_path / "o" / "denoised.npz") as data:
        assert data["denoised"].shape == (3, 20, 30)
        assert data["denoised"].std() < rng.random((3, 20, 30)).std()  # flat G-buffer: blurred


def test_denoise_with_motion_reprojects(tmp_path):
    scene = tmp_path / "moving.toml"
    scene.write_text(MOVING_TOML)
    npz = tmp_path / "moving.npz"
    assert invoke("simulate", "--scene", scene, "--out", npz).exit_code == 0
    result = invoke("denoise", npz, "--out", tmp_path / "o")
    assert result.exit_code == 0, result.stderr
    assert "blur" in result.stdout and "temporal" in result.stdout
    data = np.load(tmp_path / "o" / "denoised.npz")
    clean = np.load(npz)["clean"]
    noisy = np.load(npz)["radiance"]
    # The reprojecting temporal pass under motion: better than the noisy input on the last frame.
    assert ((data["denoised"][-1] - clean[-1]) ** 2).mean() < 0.5 * ((noisy[-1] - clean[-1]) ** 2).mean()


def test_denoise_bad_npz_files_are_one_line(tmp_path):
    ok = {"radiance": np.ones((2, 3, 8, 10)), "depth": np.ones((2, 8, 10)), "normal": np.ones((2, 3, 8, 10))}
    cases = {
        "nokey": (
            {k: v for k, v in ok.items() if k != "normal"},
            r"missing key 'normal'; expected radiance, depth",
        ),
        "shape": (
            {**ok, "depth": np.ones((2, 8, 11))},
            r"depth: expected shape \(T, 1, H, W\).*got \(2, 8, 11\)",
        ),
        "frames": (
            {**ok, "normal": np.ones((3, 3, 8, 10))},
            r"normal: expected shape .*\(2, 3, 8, 10\).*got \(3, 3",
        ),
        "motion": ({**ok, "motion": np.ones((2, 3, 8, 10))}, r"motion: expected shape"),
        "ndim": (
            {**ok, "radiance": np.ones((8, 10))},
            r"radiance: expected shape \(C, H, W\) or \(T, C, H, W\)",
        ),
        "dtype": (
            {**ok, "depth": np.array([["a"] * 10] * 8 * 2).reshape(2, 8, 10)},
            r"depth: expected a real",
        ),
    }
    for name, (arrays, pattern) in cases.items():
        path = tmp_path / f"{name}.npz"
        np.savez(path, **arrays)
        assert_one_line_error(invoke("denoise", path, "--out", tmp_path / "o"), pattern)
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    assert_one_line_error(
        invoke("denoise", junk, "--out", tmp_path / "o"), r"junk\.npz: cannot read as \.npz"
    )
    good = tmp_path / "good.npz"
    np.savez(good, **ok)
    assert_one_line_error(
        invoke("denoise", good, "--out", tmp_path / "o", "--kernel-size", "4"),
        r"--kernel-size: expected an odd int >= 1, got 4",
    )


def test_scenes_lists_the_builtins():
    result = invoke("scenes")
    assert result.exit_code == 0
    for name in ("cornell", "moving-camera", "hard-cases"):
        assert name in result.stdout


def test_console_script_runs_and_import_stays_light():
    # The installed entry point, in a real process: one line on stderr, exit code 2, no traceback.
    proc = subprocess.run(
        [sys.executable, "-m", "torch_ssgi.cli", "demo", "--scene", "kitchen"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    check = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys, torch_ssgi; "
            "print('torch_ssgi.cli' in sys.modules, 'typer' in sys.modules, 'wgpu' in sys.modules)",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert check.stdout.split() == ["False", "False", "False"]


def test_simulate_exr_then_denoise_exr_round_trip(tmp_path):
    scene = tmp_path / "moving.toml"
    scene.write_text(MOVING_TOML)
    sim = tmp_path / "sim"
    result = invoke("simulate", "--scene", scene, "--format", "exr", "--out", sim)
    assert result.exit_code == 0, result.stderr
    names = ["frame_0001.exr", "frame_0002.exr", "frame_0003.exr"]
    assert sorted(p.name for p in sim.iterdir()) == names
    result = invoke("denoise", sim, "--out", tmp_path / "den", "--albedo", "DiffCol", "--preset", "quality")
    assert result.exit_code == 0, result.stderr
    assert "denoised 3 frame(s)" in result.stdout and "3 files in" in result.stdout
    assert "ms/frame" in result.stderr and "ETA" in result.stderr  # the progress bar
    assert sorted(p.name for p in (tmp_path / "den").iterdir()) == [*names, "preview.png"]
    from torch_ssgi.io.exr import read_exr

    def rgb(path, layer):
        image = read_exr(path)
        return np.stack([image.channel(f"ViewLayer.{layer}.{c}").pixels.astype(np.float32) for c in "RGB"])

    clean = rgb(sim / names[-1], "Reference")
    noisy, denoised = rgb(sim / names[-1], "Combined"), rgb(tmp_path / "den" / names[-1], "Combined")
    assert ((denoised - clean) ** 2).mean() < 0.5 * ((noisy - clean) ** 2).mean()


@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        (["--preset", "best"], r"--preset: expected one of 'seed', 'quality', got 'best'"),
        (["--cuts", "a"], r"--cuts: expected comma-separated frame numbers"),
        (["--map", "radiance"], r"--map: expected ROLE=LAYER"),
        (["--map", "colour=X"], r"--map: unknown role 'colour'"),
        (["--fov", "200"], r"--fov: expected degrees in \(0, 180\), got 200.0"),
        (["--fov", "60"], r"f\.npz: --map and --fov apply to EXR input only"),
        (["--albedo", "DiffCol"], r"f\.npz: missing albedo key 'DiffCol' \(--albedo\)"),
        (["--half"], r"f\.npz: --half applies to EXR output only"),
    ],
)
def test_denoise_option_errors_are_one_line(tmp_path, args, pattern):
    normal = np.zeros((2, 3, 8, 10), np.float32)
    normal[:, 2] = 1
    np.savez(tmp_path / "f.npz", radiance=np.ones((2, 3, 8, 10)), depth=np.ones((2, 8, 10)), normal=normal)
    assert_one_line_error(invoke("denoise", tmp_path / "f.npz", "--out", tmp_path / "o", *args), pattern)
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_denoise_exr_errors_are_one_line(tmp_path):
    import OpenEXR

    folder = tmp_path / "frames"
    folder.mkdir()
    ones = np.ones((6, 8), np.float32)
    OpenEXR.File({}, {"R": ones, "G": ones, "B": ones, "Z": ones}).write(str(folder / "frame_0001.exr"))
    result = invoke("denoise", folder / "frame_####.exr", "--out", tmp_path / "o")
    assert_one_line_error(result, r"frame_0001\.exr: missing the normal layer \(plain naming")
    result = invoke("denoise", folder, "--out", tmp_path / "o", "--map", "normal=R")
    assert_one_line_error(
        result, r"frame_0001\.exr: normal: layer \(root\)|normal: .*expected X,Y,Z or R,G,B"
    )
    assert_one_line_error(
        invoke("simulate", "--format", "tiff", "--out", tmp_path / "s"), r"--format: expected npz or exr"
    )
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())
