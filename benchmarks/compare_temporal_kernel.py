"""A/B of the native moving-mode kernel: ``native/temporal.cpp`` at a git revision vs the working tree.

Both sources (with their headers) are built with the flags of ``torch_ssgi/native/build.py`` into a
temporary folder and called directly (ctypes) on one thread, the two taking turns (the order flipped every
round), each call timed with ``time.process_time`` (CPU time of this process: what stays honest on a loaded
machine). Motions: the camera pan with jitter of ``bench_pipeline.py``, the jittered field of
``bench_temporal.py`` and a uniform sub-pixel pan; with and without the fused luminance moments. Prints the
medians, their ratio and whether the two kernels' outputs and slots are bitwise equal; writes no results file
(a developer's comparison, not a target).

Run: ``.venv/bin/python benchmarks/compare_temporal_kernel.py --base main`` (``--height/--width`` for the
frame, e.g. 128x256 to time it in cache).
"""

from __future__ import annotations

import ctypes
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import torch
import typer
from bench_pipeline import gbuffer
from rich.console import Console
from rich.table import Table

from torch_ssgi.native.build import BASE_FLAGS, HOST_FLAGS, SOURCE_DIR, find_compiler

app = typer.Typer(add_completion=False)


def build(folder: Path, rev: str | None):
    """The moving kernel's f32 entry point built from ``rev`` (None: the working tree) in ``folder``."""
    folder.mkdir(parents=True)
    git = ["git", "-C", str(SOURCE_DIR)]
    if rev is None:
        names = ["temporal.cpp", *(h.name for h in SOURCE_DIR.glob("*.h"))]
    else:
        listed = subprocess.check_output([*git, "ls-tree", "--full-name", "--name-only", rev, "."], text=True)
        names = [Path(line).name for line in listed.split() if line.endswith((".h", "/temporal.cpp"))]
    for name in names:
        if rev is None:
            text = (SOURCE_DIR / name).read_bytes()
        else:
            text = subprocess.check_output([*git, "show", f"{rev}:torch_ssgi/native/{name}"])
        (folder / name).write_bytes(text)
    lib = folder / "temporal.so"
    cmd = [find_compiler(), *BASE_FLAGS, *HOST_FLAGS, str(folder / "temporal.cpp"), "-o", str(lib)]
    subprocess.run(cmd, check=True)
    fn = ctypes.CDLL(str(lib)).ssgi_temporal_moving_f32
    P, I = ctypes.c_void_p, ctypes.c_int64
    fn.argtypes = [P] * 7 + [I] * 4 + [P, ctypes.c_int, ctypes.c_int]
    fn.restype = ctypes.c_int
    return fn


@app.command()
def main(base: str = "main", height: int = 1080, width: int = 1920, repeats: int = 9):
    H, W = height, width
    with tempfile.TemporaryDirectory() as tmp:
        kernels = {base: build(Path(tmp) / "base", base), "working tree": build(Path(tmp) / "tree", None)}
        x, d, n, pan = gbuffer(H, W)
        g = torch.Generator().manual_seed(1)
        motions = {
            "pan + jitter (bench_pipeline)": pan,
            "jittered (bench_temporal)": torch.randn(1, 2, H, W, generator=g),
            "uniform pan (0.5, 0.5)": torch.full((1, 2, H, W), 0.5),
        }
        params = torch.tensor([0.1, 0.1, 0.9, 2.0, 32.0])  # blend, depth/normal thresholds, gamma, max
        table = Table(title=f"moving kernel, 1 thread, {W}x{H}, median CPU ms of {repeats}")
        for col in ("moments", "motion", base, "working tree", "ratio", "bitwise equal"):
            table.add_column(col)
        for moments in (False, True):
            G = 3 + (2 if moments else 0)
            prev = torch.rand(1, G + 5, H, W, generator=g)
            prev[:, G] = 5.0  # history length
            prev[:, G + 1 : G + 2] = d
            prev[:, G + 2 :] = n
            flags = 1 | 2 | 4 | (8 if moments else 0)  # history length, clamp, YCoCg, moments
            for label, motion in motions.items():
                bufs = {k: (torch.empty(1, 3, H, W), torch.empty(1, G + 5, H, W)) for k in kernels}
                ptrs = [t.data_ptr() for t in (prev, x, motion, d, n)]

                def call(k):
                    out, slot = bufs[k]
                    args = (*ptrs, out.data_ptr(), slot.data_ptr(), 1, 3, H, W, params.data_ptr(), flags, 1)
                    if kernels[k](*args) != 0:
                        raise RuntimeError(f"kernel {k} failed")

                times = {k: [] for k in kernels}
                for k in kernels:
                    call(k)
                for r in range(repeats):
                    for k in list(kernels)[:: 1 if r % 2 == 0 else -1]:
                        t0 = time.process_time()
                        call(k)
                        times[k].append((time.process_time() - t0) * 1e3)
                a, b = (statistics.median(times[k]) for k in kernels)
                same = all(torch.equal(bufs[base][i], bufs["working tree"][i]) for i in range(2))
                table.add_row(str(moments), label, f"{a:.2f}", f"{b:.2f}", f"{b / a:.3f}", str(same))
    Console().print(table)


if __name__ == "__main__":
    app()
