"""Streaming ``denoise_sequence``: peak memory against sequence length, and where a frame's time goes.

Simulates the moving-camera scene once (``--size``, default 256x192), as EXR frames (Blender layout,
``simulate --format exr``) and as one ``.npz``, then denoises the first 10 and all 30 frames, each run in
a fresh process that reads its resident size after every frame (/proc/self/statm; the growth after the
first frame is what streaming keeps flat) and its peak (``ru_maxrss``); lengths and formats taken
round-robin for ``--rounds`` rounds (medians reported). Per frame: the wall time of a frame (read,
denoise, write) and the denoiser's own passes.

Writes benchmarks/results/sequence_streaming.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, machine_header, write_result  # noqa: E402

CHILD = r"""
import json, os, resource, sys, torch
torch.set_num_threads(int(sys.argv[3]))
from torch_ssgi.sequence import DenoiseSettings, denoise_sequence
page = os.sysconf("SC_PAGE_SIZE")
def rss_mib():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * page / 2**20
times, rss = [], []
def on_frame(p):
    times.append(p.seconds)
    rss.append(rss_mib())
r = denoise_sequence(sys.argv[1], sys.argv[2], DenoiseSettings(), on_frame=on_frame)
print(json.dumps({"frames": r.frames, "frame_ms": [t * 1e3 for t in times], "pass_ms": r.ms_per_pass,
                  "rss_first": rss[0], "rss_growth": max(rss) - rss[0],
                  "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def _prepare(root: Path, frames: int, width: int, height: int) -> dict[str, dict[int, Path]]:
    """Simulates once into EXR frames; the npz inputs hold the same frames as read back from them."""
    import numpy as np
    import torch

    from torch_ssgi.io.exr_sequence import ExrSource
    from torch_ssgi.scenes import builtin_scene
    from torch_ssgi.scenes.exr_export import write_exr_frames

    scene = dataclasses.replace(builtin_scene("moving-camera"), width=width, height=height, frames=frames)
    write_exr_frames(scene, root / "all")
    read = list(ExrSource(root / "all"))
    inputs: dict[str, dict[int, Path]] = {"exr": {}, "npz": {}}
    for n in (10, frames):
        folder = root / f"exr_{n}"
        folder.mkdir()
        for i in range(1, n + 1):
            shutil.copy(root / "all" / f"frame_{i:04d}.exr", folder)
        inputs["exr"][n] = folder
        keys = ("radiance", "depth", "normal", "motion")
        arrays = {k: torch.cat([getattr(f, k) for f in read[:n]]).numpy() for k in keys}
        path = root / f"frames_{n}.npz"
        np.savez(path, **arrays)
        inputs["npz"][n] = path
    return inputs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--size", default="256x192", help="WIDTHxHEIGHT")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    frames = 30
    root = Path(tempfile.mkdtemp(prefix="bench_sequence_"))
    try:
        inputs = _prepare(root, frames, width, height)
        runs: dict[tuple[str, int], list[dict]] = {}
        for r in range(args.rounds):
            for kind in ("exr", "npz"):
                for n in (10, frames):
                    out = root / f"out_{kind}_{n}_{r}"
                    proc = subprocess.run(
                        [sys.executable, "-c", CHILD, str(inputs[kind][n]), str(out), str(args.threads)],
                        capture_output=True,
                        text=True,
                        check=True,
                    )
                    runs.setdefault((kind, n), []).append(json.loads(proc.stdout.strip().splitlines()[-1]))
                    shutil.rmtree(out)
    finally:
        shutil.rmtree(root, ignore_errors=True)

    frame_mib = width * height * (3 + 1 + 3 + 2) * 4 / 2**20
    lines = [
        "# Streaming denoise_sequence: memory against sequence length, time per frame",
        "",
        machine_header(
            {"load average (1, 5, 15 min) at the end": ", ".join(f"{v:.1f}" for v in os.getloadavg())}
        ),
        "",
        f"Command: `.venv/bin/python benchmarks/bench_sequence.py --rounds {args.rounds} --threads "
        f"{args.threads} --size {args.size}`. Input: the moving-camera scene, {width}x{height}, as EXR "
        "frames (Blender layout, "
        "`simulate --format exr`) and as one `.npz` (radiance, depth, normal, motion); default settings "
        "(seed preset, fused blur, reprojecting temporal pass). Each run is a fresh process. RSS at frame 1 "
        "and its growth over the sequence (the largest resident size seen after any later frame, minus the "
        "size after frame 1) are read from /proc/self/statm after each frame; peak RSS is the process's "
        "`ru_maxrss` (torch's import included). Lengths and formats are run round-robin; "
        f"medians over {args.rounds} rounds. One input frame's float32 G-buffer is {frame_mib:.1f} MiB.",
        "",
        "| input | frames | RSS at frame 1 (MiB) | RSS growth over the sequence (MiB) | peak RSS (MiB) "
        "| ms per frame (read + denoise + write) | denoiser passes (ms) |",
        "|---|---|---|---|---|---|---|",
    ]
    for (kind, n), rs in sorted(runs.items()):
        first = statistics.median(r["rss_first"] for r in rs)
        grow = statistics.median(r["rss_growth"] for r in rs)
        peak = statistics.median(r["peak_mib"] for r in rs)
        per_frame = statistics.median(t for r in rs for t in r["frame_ms"][1:])
        passes = {k: statistics.median(r["pass_ms"][k] for r in rs) for k in rs[0]["pass_ms"]}
        shown = ", ".join(f"{k} {v:.1f}" for k, v in passes.items())
        lines.append(f"| {kind} | {n} | {first:.1f} | {grow:+.1f} | {peak:.0f} | {per_frame:.1f} | {shown} |")
    growth = {
        kind: statistics.median(r["rss_growth"] for r in runs[(kind, frames)]) for kind in ("exr", "npz")
    }
    load = statistics.median(r["rss_first"] for r in runs[("npz", frames)]) - statistics.median(
        r["rss_first"] for r in runs[("npz", 10)]
    )
    lines += [
        "",
        f"Over {frames} frames the resident size grows by {growth['exr']:+.1f} MiB (EXR) and "
        f"{growth['npz']:+.1f} MiB (npz) after the first frame; holding the {frames - 10} extra frames' "
        f"inputs would take {(frames - 10) * frame_mib:.0f} MiB. The npz input is loaded whole by design "
        f"(RSS at frame 1: {load:+.1f} MiB from 10 to {frames} frames); its output is streamed into "
        "denoised.npz, so the denoised sequence is never held. Times are wall clock on a shared 2-core "
        "machine (load average in the header) and only show where a frame's time goes.",
        "",
    ]
    path = write_result(RESULTS / "sequence_streaming.md", "\n".join(lines))
    print("\n".join(lines))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
