"""torch_ssgi.batch: denoise-many on the local engine and on Ray (a local Ray instance with 2 CPUs).

The Ray tests share one ``ray.init`` for the module (starting Ray costs seconds); they skip where ``ray``
is missing, except under ``CI=true`` where they must run (the ``test`` extra installs it).
"""

from __future__ import annotations

import importlib.util
import json
import logging
import os
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import make_gbuffer, num_threads
from typer.testing import CliRunner

from torch_ssgi.batch import (
    DONE_MARKER,
    SUMMARY_FILE,
    BatchOptions,
    BatchReporter,
    CrashAfter,
    EngineError,
    ManifestError,
    run_job,
)
from torch_ssgi.cli import app
from torch_ssgi.sequence import DenoiseSettings, denoise_sequence

runner = CliRunner()
FRAMES = 4
RAY_HELP = "needs Ray: pip install 'torch-ssgi[distributed]'"


def write_sequence(path: Path, seed: int, frames: int = FRAMES, H: int = 19, W: int = 23) -> Path:
    radiance, depth, normal = make_gbuffer(B=frames, H=H, W=W, seed=seed)
    np.savez(path, radiance=radiance.numpy(), depth=depth.numpy(), normal=normal.numpy())
    return path


def write_exr_sequence(folder: Path, seed: int, frames: int = FRAMES, H: int = 19, W: int = 23) -> Path:
    """One Blender-style multi-layer EXR per frame, ``folder/frame_0001.exr`` ... (as ``simulate`` writes)."""
    from torch_ssgi.io.exr_blender import write_blender_frame

    radiance, depth, normal = make_gbuffer(B=frames, H=H, W=W, seed=seed)
    folder.mkdir(parents=True)
    for t in range(frames):
        one = slice(t, t + 1)
        write_blender_frame(
            folder / f"frame_{t + 1:04d}.exr", radiance[one], depth[one], normal[one], frame=t + 1
        )
    return folder


def exr_pixels(path: Path) -> dict[str, np.ndarray]:
    from torch_ssgi.io.exr import read_exr

    image = read_exr(path)
    return {name: image.channel(name).pixels for name in image.channel_names}


@pytest.fixture
def job(tmp_path):
    """Three good sequences (a, b, c), a manifest of them, and an out folder."""
    for i, name in enumerate("abc"):
        write_sequence(tmp_path / f"{name}.npz", seed=i)
    manifest = tmp_path / "jobs.txt"
    manifest.write_text("# three shots\na.npz\nb.npz\n\nc.npz\n", encoding="utf-8")
    return manifest, tmp_path / "out"


def denoised(out: Path, name: str) -> np.ndarray:
    with np.load(out / name / "denoised.npz") as data:
        return data["denoised"]


def summary_of(out: Path) -> dict:
    return json.loads((out / SUMMARY_FILE).read_text(encoding="utf-8"))


# ---- the local engine ----


def test_local_job_writes_what_denoise_writes_and_a_summary(job, tmp_path):
    manifest, out = job
    settings = DenoiseSettings(kernel_size=3)
    summary = run_job(manifest, out, settings)
    assert summary.exit_code == 0
    data = summary_of(out)
    assert data == summary.to_dict()
    assert [d["name"] for d in data["done"]] == ["a", "b", "c"]
    assert data["skipped"] == [] and data["failed"] == []
    assert data["frames"] == {"denoised": 3 * FRAMES, "skipped": 0}
    assert data["engine"] == "local" and data["manifest"] == str(manifest.resolve())
    assert DenoiseSettings.from_dict(data["settings"]) == settings
    for name in "abc":  # DIR/NAME/ holds what `denoise --out DIR/NAME` writes, plus the marker
        assert sorted(p.name for p in (out / name).iterdir()) == ["denoised.npz", DONE_MARKER, "preview.png"]
        with num_threads(1):
            denoise_sequence(tmp_path / f"{name}.npz", tmp_path / "direct" / name, settings)
        np.testing.assert_array_equal(denoised(out, name), denoised(tmp_path / "direct", name))
        marker = json.loads((out / name / DONE_MARKER).read_text())
        assert marker["frames"] == FRAMES and marker["input"] == str(tmp_path / f"{name}.npz")
        assert DenoiseSettings.from_dict(marker["settings"]) == settings
        assert sorted(marker["outputs"]) == ["denoised.npz", "preview.png"]


def test_marker_is_written_only_after_the_last_frame(job):
    manifest, out = job
    seen = []

    class Watch(BatchReporter):
        def frame(self, spec, written):
            seen.append((spec.name, written, (out / spec.name / DONE_MARKER).exists()))

    run_job(manifest, out, DenoiseSettings(), reporter=Watch())
    assert [w for _, w, _ in seen] == list(range(1, FRAMES + 1)) * 3
    assert not any(marked for _, _, marked in seen)
    assert all((out / name / DONE_MARKER).is_file() for name in "abc")


def test_local_engine_keeps_the_callers_thread_count(job):
    manifest, out = job
    with num_threads(2):
        run_job(manifest, out, DenoiseSettings(), BatchOptions(threads_per_task=1))
        assert torch.get_num_threads() == 2


def test_rerun_does_no_work(job):
    manifest, out = job
    run_job(manifest, out, DenoiseSettings())
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != SUMMARY_FILE}
    summary = run_job(manifest, out, DenoiseSettings()).to_dict()
    assert summary["done"] == [] and summary["failed"] == []
    assert [s["name"] for s in summary["skipped"]] == ["a", "b", "c"]
    assert summary["frames"] == {"denoised": 0, "skipped": 3 * FRAMES}
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # not a file rewritten


def test_other_settings_redo_every_sequence(job):
    manifest, out = job
    run_job(manifest, out, DenoiseSettings())
    before = denoised(out, "a")
    summary = run_job(manifest, out, DenoiseSettings(kernel_size=7, sigma_spatial=3.0)).to_dict()
    assert [d["name"] for d in summary["done"]] == ["a", "b", "c"] and summary["skipped"] == []
    assert not np.array_equal(before, denoised(out, "a"))
    marker = json.loads((out / "a" / DONE_MARKER).read_text())
    assert marker["settings"]["kernel_size"] == 7


def test_a_sequence_without_marker_is_redone_from_its_first_frame(job):
    """As a task killed part-way leaves it: no marker, a stale temporary file, older outputs."""
    manifest, out = job
    run_job(manifest, out, DenoiseSettings())
    good = denoised(out, "b")
    (out / "b" / DONE_MARKER).unlink()
    stale = out / "b" / ".denoised.ab12cd34.tmp.npz"
    stale.write_bytes(b"half a file")
    np.savez(out / "b" / "denoised.npz", denoised=np.zeros(1))  # not the real output
    summary = run_job(manifest, out, DenoiseSettings()).to_dict()
    assert [d["name"] for d in summary["done"]] == ["b"]
    assert [s["name"] for s in summary["skipped"]] == ["a", "c"]
    assert summary["done"][0]["frames"] == FRAMES
    np.testing.assert_array_equal(denoised(out, "b"), good)
    assert not stale.exists()


def test_a_marker_for_another_input_is_redone(job, tmp_path):
    manifest, out = job
    run_job(manifest, out, DenoiseSettings())
    (tmp_path / "other").mkdir()
    write_sequence(tmp_path / "other" / "a.npz", seed=9)
    manifest.write_text("other/a.npz\nb.npz\nc.npz\n", encoding="utf-8")
    summary = run_job(manifest, out, DenoiseSettings()).to_dict()
    assert [d["name"] for d in summary["done"]] == ["a"]


def test_a_redo_removes_the_frames_the_new_run_does_not_write(tmp_path):
    """An EXR sequence that lost its last frame, redone with other settings: the old last frame goes."""
    write_exr_sequence(tmp_path / "shot", seed=3)
    manifest = tmp_path / "jobs.txt"
    manifest.write_text("shot/\n", encoding="utf-8")
    run_job(manifest, tmp_path / "out", DenoiseSettings())
    (tmp_path / "shot" / f"frame_{FRAMES:04d}.exr").unlink()
    summary = run_job(manifest, tmp_path / "out", DenoiseSettings(kernel_size=3)).to_dict()
    assert summary["done"][0]["frames"] == FRAMES - 1
    frames = [f"frame_{t + 1:04d}.exr" for t in range(FRAMES - 1)]
    assert sorted(p.name for p in (tmp_path / "out" / "shot").iterdir()) == [
        DONE_MARKER,
        *frames,
        "preview.png",
    ]


def test_bad_and_missing_inputs_fail_alone(job, tmp_path):
    manifest, out = job
    (tmp_path / "bad.npz").write_bytes(b"not an npz file")
    manifest.write_text("a.npz\nbad.npz\nmissing.npz\nc.npz\n", encoding="utf-8")
    summary = run_job(manifest, out, DenoiseSettings())
    assert summary.exit_code == 1
    data = summary_of(out)
    assert [d["name"] for d in data["done"]] == ["a", "c"]
    failed = {f["name"]: f for f in data["failed"]}
    assert set(failed) == {"bad", "missing"}
    assert failed["bad"]["input"] == str(tmp_path / "bad.npz")
    assert failed["bad"]["error"].startswith("FramesError: ") and "bad.npz" in failed["bad"]["error"]
    assert failed["missing"]["error"] == f"FileNotFoundError: {tmp_path / 'missing.npz'}: input not found"
    assert not (out / "bad" / DONE_MARKER).exists()


def test_duplicate_names_stop_the_job_before_any_work(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "y").mkdir()
    write_sequence(tmp_path / "x" / "shot.npz", seed=0)
    write_sequence(tmp_path / "y" / "shot.npz", seed=1)
    manifest = tmp_path / "jobs.txt"
    manifest.write_text("x/shot.npz\ny/shot.npz\n", encoding="utf-8")
    with pytest.raises(ManifestError, match=r"x/shot\.npz.*y/shot\.npz"):
        run_job(manifest, tmp_path / "out", DenoiseSettings())
    assert not (tmp_path / "out").exists()
    result = runner.invoke(app, ["denoise-many", str(manifest), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert result.stderr.startswith("torch-ssgi: error: two inputs have the name 'shot'")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"engine": "spark"}, "--engine: expected one of local, ray, got 'spark'"),
        ({"workers": 2}, "--workers: only with --engine ray"),
        ({"address": "auto"}, "--address: only with --engine ray"),
        ({"gpus_per_task": 1}, "--gpus-per-task: only with --engine ray"),
        ({"engine": "ray", "workers": 0}, "--workers: expected an integer >= 1, got 0"),
        ({"engine": "ray", "threads_per_task": 0}, "--threads-per-task: expected an integer >= 1"),
        ({"engine": "ray", "gpus_per_task": -1}, "--gpus-per-task: expected a number >= 0"),
        ({"engine": "ray", "max_retries": -1}, "--max-retries: expected an integer >= 0"),
        ({"engine": "ray", "address": "auto", "workers": 2}, "--workers: sets the CPUs of a Ray instance"),
    ],
)
def test_bad_engine_options(kwargs, match):
    with pytest.raises(EngineError, match=match):
        BatchOptions(**kwargs)


def test_cli_local_exit_codes_and_summary(job, tmp_path):
    manifest, out = job
    result = runner.invoke(app, ["denoise-many", str(manifest), "--out", str(out), "--kernel-size", "3"])
    assert result.exit_code == 0, result.output
    assert "3 done (12 frames), 0 skipped, 0 failed" in result.stdout
    assert summary_of(out)["settings"]["kernel_size"] == 3
    result = runner.invoke(app, ["denoise-many", str(manifest), "--out", str(out), "--kernel-size", "3"])
    assert result.exit_code == 0 and "0 done (0 frames), 3 skipped, 0 failed" in result.stdout
    (tmp_path / "bad.npz").write_bytes(b"junk")
    manifest.write_text("a.npz\nbad.npz\n", encoding="utf-8")
    result = runner.invoke(app, ["denoise-many", str(manifest), "--out", str(out), "--kernel-size", "3"])
    assert result.exit_code == 1 and "0 done (0 frames), 1 skipped, 1 failed" in result.stdout
    assert "failed bad" in result.stderr


@pytest.mark.parametrize(
    "args, match",
    [
        (["--kernel-size", "4"], "--kernel-size: "),
        (["--workers", "2"], "--workers: only with --engine ray"),
        (["--gpus-per-task", "1", "--engine", "ray"], "--gpus-per-task: 1 GPU"),
        (["--device", "cuda", "--engine", "ray"], "--device cuda on Ray needs --gpus-per-task"),
    ],
)
def test_cli_bad_options_are_one_line_errors(job, args, match):
    manifest, out = job
    result = runner.invoke(app, ["denoise-many", str(manifest), "--out", str(out), *args])
    assert result.exit_code == 2, result.output
    assert result.stderr.startswith("torch-ssgi: error: ") and match in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_ray_engine_without_ray_says_how_to_install_it(job, monkeypatch):
    manifest, out = job
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    result = runner.invoke(app, ["denoise-many", str(manifest), "--out", str(out), "--engine", "ray"])
    assert result.exit_code == 2, result.output
    assert (
        result.stderr.strip()
        == "torch-ssgi: error: --engine ray needs Ray: pip install 'torch-ssgi[distributed]'"
    )
    assert not out.exists()


def test_cli_missing_manifest(tmp_path):
    result = runner.invoke(app, ["denoise-many", str(tmp_path / "nope.txt"), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "nope.txt: manifest not found" in result.stderr


def test_local_engine_reports_a_transient_error_as_the_original(job, tmp_path):
    manifest, out = job
    fault = CrashAfter("b", frame=0, marker=tmp_path / "eio-once", io_error=True)
    summary = run_job(manifest, out, DenoiseSettings(), fault=fault).to_dict()
    assert [f["name"] for f in summary["failed"]] == ["b"]  # no retries on the local engine
    assert summary["failed"][0]["error"].startswith("OSError: [Errno 5] injected I/O error")
    assert not (out / "b" / DONE_MARKER).exists()
    assert [d["name"] for d in run_job(manifest, out, DenoiseSettings()).to_dict()["done"]] == ["b"]


# ---- Ray: one local instance with 2 CPUs for the module ----


@pytest.fixture(scope="module")
def ray_cluster():
    if importlib.util.find_spec("ray") is None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but ray is missing; {RAY_HELP}")
        pytest.skip(RAY_HELP)
    import ray

    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING)
    yield ray
    ray.shutdown()


def test_ray_matches_local_and_a_bad_input_fails_alone(ray_cluster, job, tmp_path):
    manifest, out = job
    (tmp_path / "bad.npz").write_bytes(b"not an npz file")
    manifest.write_text("a.npz\nbad.npz\nb.npz\nc.npz\n", encoding="utf-8")
    args = ["denoise-many", str(manifest), "--kernel-size", "3"]
    local = runner.invoke(app, [*args, "--out", str(tmp_path / "local")])
    result = runner.invoke(app, [*args, "--out", str(out), "--engine", "ray"])
    assert local.exit_code == 1 and result.exit_code == 1, result.output
    data = summary_of(out)
    assert data["engine"] == "ray"
    assert sorted(d["name"] for d in data["done"]) == ["a", "b", "c"]
    assert [f["name"] for f in data["failed"]] == ["bad"]
    assert data["failed"][0]["input"] == str(tmp_path / "bad.npz")
    assert data["failed"][0]["error"].startswith("FramesError: ") and "bad.npz" in data["failed"][0]["error"]
    for name in "abc":  # the same torch thread count per task: bitwise the same arrays
        np.testing.assert_array_equal(denoised(out, name), denoised(tmp_path / "local", name))


def test_ray_worker_killed_mid_sequence_loses_no_frame(ray_cluster, job, tmp_path):
    manifest, out = job
    write_exr_sequence(tmp_path / "shot_b", seed=5)
    manifest.write_text("a.npz\nshot_b/\nc.npz\n", encoding="utf-8")
    crashed = tmp_path / "crashed-once"
    fault = CrashAfter("shot_b", frame=1, marker=crashed)  # its first attempt dies after writing frame 2
    summary = run_job(manifest, out, DenoiseSettings(), BatchOptions(engine="ray"), fault=fault)
    assert crashed.is_file(), "the fault did not fire"
    assert summary.exit_code == 0, summary.to_dict()["failed"]
    assert sorted(d.name for d in summary.result.done) == ["a", "c", "shot_b"]
    assert {d.name: d.frames for d in summary.result.done}["shot_b"] == FRAMES
    run_job(manifest, tmp_path / "local", DenoiseSettings())
    frames = [f"frame_{t + 1:04d}.exr" for t in range(FRAMES)]
    # every frame present once under its input name, no temporary file left by the killed attempt
    assert sorted(p.name for p in (out / "shot_b").iterdir()) == [DONE_MARKER, *frames, "preview.png"]
    for name in frames:
        ray_px, local_px = exr_pixels(out / "shot_b" / name), exr_pixels(tmp_path / "local" / "shot_b" / name)
        assert ray_px.keys() == local_px.keys()
        for channel in ray_px:
            np.testing.assert_array_equal(ray_px[channel], local_px[channel], err_msg=f"{name} {channel}")
    for name in "ac":
        assert sorted(p.name for p in (out / name).iterdir()) == ["denoised.npz", DONE_MARKER, "preview.png"]
        assert denoised(out, name).shape[0] == FRAMES
        np.testing.assert_array_equal(denoised(out, name), denoised(tmp_path / "local", name))


def test_ray_task_that_cannot_fit_is_an_error_before_any_work(ray_cluster, job):
    manifest, out = job
    args = ["denoise-many", str(manifest), "--out", str(out), "--engine", "ray", "--threads-per-task", "3"]
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert result.stderr.strip() == (
        "torch-ssgi: error: --threads-per-task: each task asks for 3 CPU(s) but the Ray cluster has 2; "
        "a task could never start"
    )
    assert not out.exists()


def test_ray_retries_a_transient_io_error(ray_cluster, job, tmp_path):
    manifest, out = job
    fault = CrashAfter("b", frame=0, marker=tmp_path / "eio-once", io_error=True)
    summary = run_job(manifest, out, DenoiseSettings(), BatchOptions(engine="ray"), fault=fault)
    assert (tmp_path / "eio-once").is_file(), "the fault did not fire"
    assert summary.exit_code == 0, summary.to_dict()["failed"]
    assert sorted(d.name for d in summary.result.done) == ["a", "b", "c"]
