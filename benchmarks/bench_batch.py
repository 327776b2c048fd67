"""denoise-many throughput: frames per second on the local engine and on Ray with 1 and 2 workers, and
Ray's overhead per task against the local engine.

Throughput job: SEQUENCES sequences of FRAMES frames (random G-buffers with depth and normal edges, ``.npz``
inputs, streamed ``denoised.npz`` outputs), default settings, one torch thread per task. Every mode runs
the same job into a fresh folder. For each Ray worker count (1, 2) one local Ray instance is started, and
in it the local engine and Ray run the job alternately (the idle Ray processes and a slow phase of this
shared machine load both alike); per-round ratios and medians over rounds are reported. Ray's start
(``ray.init``) and its workers' first import of torch (one untimed warm-up job) are timed apart from the
jobs: they are paid once per job, not per sequence. Overhead per task: a job of TINY one-frame 8x8
sequences, whose denoising costs next to nothing, on Ray with one worker minus on the local engine, divided
by the number of tasks (submission, scheduling, argument and result transfer, reading the done markers).

Run: ``.venv/bin/python benchmarks/bench_batch.py`` (``--quick``: fewer rounds, smaller job). Writes
``benchmarks/results/batch.md``.
"""

from __future__ import annotations

import logging
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from _common import RESULTS, machine_header, write_result

from torch_ssgi.batch import BatchOptions, run_job
from torch_ssgi.sequence import DenoiseSettings

app = typer.Typer(add_completion=False)


def make_inputs(folder: Path, sequences: int, frames: int, width: int, height: int) -> Path:
    """``sequences`` ``.npz`` inputs and their manifest in ``folder``; returns the manifest."""
    rng = np.random.default_rng(0)
    folder.mkdir(parents=True, exist_ok=True)
    xs = np.arange(width)[None, :]
    names = []
    for i in range(sequences):
        radiance = rng.random((frames, 3, height, width), dtype=np.float32) * 2
        depth = np.broadcast_to(1.0 + 0.5 * (xs >= width // 2), (frames, height, width)).astype(np.float32)
        depth = depth + 0.02 * rng.random((frames, height, width), dtype=np.float32)
        normal = np.zeros((frames, 3, height, width), np.float32)
        normal[:, 2] = 1
        normal[:, 0, height // 2 :] = 0.75
        np.savez(folder / f"seq{i:03d}.npz", radiance=radiance, depth=depth, normal=normal)
        names.append(f"seq{i:03d}.npz")
    manifest = folder / "jobs.txt"
    manifest.write_text("\n".join(names) + "\n", encoding="utf-8")
    return manifest


def _empty_task() -> None:
    return None


def ray_round_trip_ms(ray, calls: int) -> tuple[float, float]:
    """(ms per empty task called one at a time, ms per empty task when ``calls`` are submitted at once)."""
    task = ray.remote(_empty_task)
    ray.get(task.remote())
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        ray.get(task.remote())
        times.append((time.perf_counter() - t0) * 1e3)
    t0 = time.perf_counter()
    ray.get([task.remote() for _ in range(calls)])
    return statistics.median(times), (time.perf_counter() - t0) * 1e3 / calls


def timed_job(manifest: Path, out: Path, options: BatchOptions) -> tuple[float, int]:
    """Seconds and frames of one job into a fresh ``out`` (Ray already started where it is used)."""
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    summary = run_job(manifest, out, DenoiseSettings(), options)
    seconds = time.perf_counter() - start
    if summary.exit_code:
        raise RuntimeError(f"benchmark job failed: {summary.to_dict()['failed']}")
    return seconds, summary.to_dict()["frames"]["denoised"]


@app.command()
def main(
    quick: Annotated[bool, typer.Option("--quick", help="2 rounds, a smaller job.")] = False,
    out: Annotated[Path, typer.Option("--out", help="The results file.")] = RESULTS / "batch.md",
) -> None:
    import ray

    rounds = 2 if quick else 5
    sequences, frames, width, height = (4, 6, 96, 72) if quick else (8, 12, 160, 120)
    tiny = 16 if quick else 48
    work = Path(tempfile.mkdtemp(prefix="bench_batch_"))
    try:
        manifest = make_inputs(work / "in", sequences, frames, width, height)
        tiny_manifest = make_inputs(work / "tiny", tiny, 1, 8, 8)
        warm_manifest = make_inputs(work / "warm", 2, 1, 8, 8)
        total_frames = sequences * frames
        job_s: dict[int, dict[str, list[float]]] = {}  # workers -> engine -> seconds per round
        tiny_s: dict[str, list[float]] = {"local": [], "ray": []}
        start_s: dict[int, float] = {}
        warm_s: dict[int, float] = {}
        round_trip: list[tuple[float, float]] = []
        load_before = os.getloadavg()[0]
        for workers in (1, 2):
            t0 = time.perf_counter()
            ray.init(num_cpus=workers, include_dashboard=False, logging_level=logging.WARNING)
            start_s[workers] = time.perf_counter() - t0
            try:
                engines = {"local": BatchOptions(), "ray": BatchOptions(engine="ray")}
                warm_s[workers] = timed_job(warm_manifest, work / "out_warm", engines["ray"])[0]
                timed_job(warm_manifest, work / "out_warm", engines["local"])  # this process's first calls
                job_s[workers] = {"local": [], "ray": []}
                for r in range(rounds):
                    for name in ("local", "ray") if r % 2 == 0 else ("ray", "local"):
                        seconds, done = timed_job(manifest, work / "out", engines[name])
                        assert done == total_frames
                        job_s[workers][name].append(seconds)
                        if workers == 1:
                            tiny_s[name].append(timed_job(tiny_manifest, work / "out_tiny", engines[name])[0])
                    if workers == 1:
                        round_trip.append(ray_round_trip_ms(ray, 50))
                    runs = job_s[workers]
                    print(
                        f"{workers} worker(s), round {r + 1}/{rounds}: local {runs['local'][-1]:.2f} s, "
                        f"ray {runs['ray'][-1]:.2f} s",
                        flush=True,
                    )
            finally:
                ray.shutdown()
        load_after = os.getloadavg()[0]
    finally:
        shutil.rmtree(work, ignore_errors=True)

    def ratio(workers: int) -> float:  # ray / local, paired within a round
        runs = job_s[workers]
        return statistics.median(a / b for a, b in zip(runs["ray"], runs["local"], strict=True))

    def fps(seconds: list[float]) -> float:
        return total_frames / statistics.median(seconds)

    overhead_ms = statistics.median(
        (a - b) / tiny * 1e3 for a, b in zip(tiny_s["ray"], tiny_s["local"], strict=True)
    )
    local_task_ms = statistics.median(tiny_s["local"]) / tiny * 1e3
    lines = [
        "# denoise-many: local engine vs Ray",
        "",
        machine_header(
            {
                "ray": ray.__version__,
                "torch threads per task": "1",
                "load average (1 min) before / after": f"{load_before:.1f} / {load_after:.1f}",
            }
        ),
        "",
        f"Command: `.venv/bin/python benchmarks/bench_batch.py{' --quick' if quick else ''}`. "
        f"Job: {sequences} sequences x {frames} frames of {width}x{height} (.npz in, streamed denoised.npz "
        "out, default settings: seed preset, fused strategy), one torch thread per task. For each Ray "
        "worker count one local Ray instance is started; in it the local engine and Ray run the job "
        f"alternately, {rounds} rounds (the idle Ray processes load both alike); medians. Ray times exclude "
        "its start and its workers' first import of torch (timed separately below).",
        "",
        "| Ray workers | local engine frames/s | Ray frames/s | Ray time / local time (median of rounds) |",
        "|---|---|---|---|",
    ]
    for workers in (1, 2):
        runs = job_s[workers]
        lines.append(
            f"| {workers} | {fps(runs['local']):.1f} | {fps(runs['ray']):.1f} | {ratio(workers):.2f} |"
        )
    lines += [
        "",
        f"- 2 Ray workers vs 1: {fps(job_s[2]['ray']) / fps(job_s[1]['ray']):.2f}x the frames per second "
        "(this machine has 2 logical CPUs, shared with other jobs: the ideal is 2x on an idle machine).",
        f"- Ray overhead per task: {overhead_ms:.1f} ms (a job of {tiny} one-frame 8x8 sequences, whose "
        "denoising costs next to nothing, on Ray with one worker minus the local engine, paired within a "
        f"round, per task; the local engine spends {local_task_ms:.1f} ms on such a sequence: reading, "
        "denoising, writing denoised.npz, preview.png and the marker).",
        *(
            [
                "  Negative here: the difference is below this machine's noise (the local engine does all in "
                "one process, Ray in a driver and a worker process, which on a machine loaded far beyond its "
                "CPUs likely get a larger share between them); Ray's own cost is the next line."
            ]
            if overhead_ms < 0
            else []
        ),
        f"- Ray's own cost per task (an empty `ray.remote` function, 1 worker): "
        f"{statistics.median(r[0] for r in round_trip):.1f} ms called one at a time (submit, schedule, "
        f"run, fetch the result), {statistics.median(r[1] for r in round_trip):.2f} ms each when 50 are "
        "submitted at once (what denoise-many does); medians over rounds.",
        f"- Paid once per job: Ray's start (`ray.init`, a local instance) "
        f"{statistics.median(start_s.values()):.1f} s, and the first job on fresh workers "
        "(2 one-frame sequences: each worker imports torch) "
        f"{statistics.median(warm_s.values()):.1f} s.",
        "",
    ]
    write_result(out, "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    app()
