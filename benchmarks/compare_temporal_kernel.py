"""A/B of the native temporal kernels and module calls: a git revision vs the working tree.

Kernels: ``native/temporal.cpp`` of both trees (with their headers) built with the flags of
``torch_ssgi/native/build.py`` into a temporary folder and called directly (ctypes) on one thread, the two
taking turns (the order flipped every round), each call timed with ``time.process_time`` (CPU time of this
process: what stays honest on a loaded machine). Cases: the moving mode as the presets run it, clamped
(``TemporalAccumulation()``, the seed preset: YCoCg clip box, no moments) and unclamped with the fused
luminance moments (``clamp=False, moments=True``, the quality preset), each on the camera pan with jitter of
``bench_pipeline.py``, the jittered field of ``bench_temporal.py`` and a uniform sub-pixel pan; and the seed
blend. Prints the medians, their ratio and whether the two kernels' outputs and histories are bitwise equal.

Module calls (``--calls``): the per-call cost of ``TemporalAccumulation`` at a small frame (256x256 by
default: the fixed cost of validation, dispatch and allocation), each tree's package imported in its own
child process (the revision's from ``git archive``), the children taking turns, each reporting its median
CPU time per call on one thread.

Writes no results file (a developer's comparison, not a target).

Run: ``.venv/bin/python benchmarks/compare_temporal_kernel.py --base main`` (``--height/--width`` for the
frame, e.g. 128x256 to time it in cache; ``--calls`` for the module calls).
"""

from __future__ import annotations

import ctypes
import io
import json
import os
import statistics
import subprocess
import sys
import tarfile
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
ROOT = SOURCE_DIR.parents[1]


def build(folder: Path, rev: str | None):
    """The f32 entry points (moving, seed) of ``native/temporal.cpp`` at ``rev`` (None: the working tree)."""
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
    so = ctypes.CDLL(str(lib))
    ptr, size = ctypes.c_void_p, ctypes.c_int64
    moving = so.ssgi_temporal_moving_f32
    moving.argtypes = [ptr] * 7 + [size] * 4 + [ptr, ctypes.c_int, ctypes.c_int]
    seed = so.ssgi_temporal_seed_f32
    seed.argtypes = [ptr] * 4 + [size] * 4 + [ctypes.c_float, ctypes.c_int]
    for fn in (moving, seed):
        fn.restype = ctypes.c_int
    return {"moving": moving, "seed": seed}


def interleaved(calls: dict, repeats: int) -> dict:
    """Median CPU ms per call of each of ``calls`` (name -> fn), in turns, the order flipped every round."""
    times = {k: [] for k in calls}
    for fn in calls.values():
        fn()
    for r in range(repeats):
        for k in list(calls)[:: 1 if r % 2 == 0 else -1]:
            t0 = time.process_time()
            calls[k]()
            times[k].append((time.process_time() - t0) * 1e3)
    return {k: statistics.median(v) for k, v in times.items()}


def kernel_rows(base: str, H: int, W: int, repeats: int):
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
        cases = {"clamp (seed preset)": 1 | 2 | 4, "moments, no clamp (quality)": 1 | 8}
        for case, flags in cases.items():
            G = 3 + (2 if flags & 8 else 0)
            prev = torch.rand(1, G + 5, H, W, generator=g)
            prev[:, G] = 5.0  # history length
            prev[:, G + 1 : G + 2] = d
            prev[:, G + 2 :] = n
            for label, motion in motions.items():
                bufs = {k: (torch.empty(1, 3, H, W), torch.empty(1, G + 5, H, W)) for k in kernels}
                ptrs = [t.data_ptr() for t in (prev, x, motion, d, n)]

                def call(k, flags=flags, bufs=bufs, ptrs=ptrs):
                    out, slot = bufs[k]
                    args = (*ptrs, out.data_ptr(), slot.data_ptr(), 1, 3, H, W, params.data_ptr(), flags, 1)
                    if kernels[k]["moving"](*args) != 0:
                        raise RuntimeError(f"kernel {k} failed")

                ms = interleaved({k: (lambda k=k: call(k)) for k in kernels}, repeats)
                same = all(torch.equal(bufs[base][i], bufs["working tree"][i]) for i in range(2))
                yield case, label, ms[base], ms["working tree"], same
        hist = torch.rand(1, 3, H, W, generator=g)
        hist[:, :, :, : W // 8] = float("nan")  # empty pixels
        bufs = {k: (torch.empty(1, 3, H, W), torch.empty(1, 3, H, W)) for k in kernels}

        def blend(k):
            out, nxt = bufs[k]
            args = (hist.data_ptr(), x.data_ptr(), out.data_ptr(), nxt.data_ptr(), 1, 3, H, W, 0.1, 1)
            if kernels[k]["seed"](*args) != 0:
                raise RuntimeError(f"kernel {k} failed")

        ms = interleaved({k: (lambda k=k: blend(k)) for k in kernels}, repeats)
        same = all(torch.equal(*(bufs[k][i].nan_to_num(-7.0) for k in kernels)) for i in range(2))
        yield "seed blend", "no motion", ms[base], ms["working tree"], same


CHILD = r"""
import json, statistics, sys, time
import torch
sys.path.insert(0, sys.argv[1])
from bench_pipeline import gbuffer
from torch_ssgi import TemporalAccumulation
torch.set_num_threads(1)
H, W, calls = int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
x, d, n, m = gbuffer(H, W)
mods = {"seed blend": TemporalAccumulation(), "moving, clamp": TemporalAccumulation(),
        "moving, moments": TemporalAccumulation(clamp=False, moments=True)}
fns = {"seed blend": lambda: mods["seed blend"](x),
       "moving, clamp": lambda: mods["moving, clamp"](x, motion=m, depth=d, normal=n),
       "moving, moments": lambda: mods["moving, moments"](x, motion=m, depth=d, normal=n)}
res = {}
with torch.no_grad():
    for k, f in fns.items():
        f(); f()
        ts = []
        for _ in range(calls):
            t0 = time.process_time(); f(); ts.append(time.process_time() - t0)
        res[k] = statistics.median(ts) * 1e3
print(json.dumps(res))
"""


def call_rows(base: str, size: int, rounds: int, calls: int):
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.check_output(["git", "-C", str(ROOT), "archive", base, "torch_ssgi"])
        tarfile.open(fileobj=io.BytesIO(archive)).extractall(Path(tmp) / "base")
        trees = {base: str(Path(tmp) / "base"), "working tree": str(ROOT)}
        results = {k: [] for k in trees}
        env = {**os.environ, "PYTHONPATH": str(Path(__file__).parent)}
        for r in range(rounds):
            for k in list(trees)[:: 1 if r % 2 == 0 else -1]:
                cmd = [sys.executable, "-c", CHILD, trees[k], str(size), str(size), str(calls)]
                results[k].append(json.loads(subprocess.check_output(cmd, env=env, text=True)))
        for stage in results[base][0]:
            a, b = (statistics.median(run[stage] for run in results[k]) for k in trees)
            yield stage, a, b


@app.command()
def main(
    base: str = "main",
    height: int = 1080,
    width: int = 1920,
    repeats: int = 9,
    calls: bool = typer.Option(False, "--calls", help="time the module calls instead of the kernels"),
    call_size: int = 256,
    call_rounds: int = 4,
):
    console = Console(width=150)
    if calls:
        table = Table(title=f"TemporalAccumulation calls, 1 thread, {call_size}x{call_size}, median CPU ms")
        for col in ("call", base, "working tree", "ratio"):
            table.add_column(col)
        for stage, a, b in call_rows(base, call_size, call_rounds, 200):
            table.add_row(stage, f"{a:.3f}", f"{b:.3f}", f"{b / a:.3f}")
        console.print(table)
        return
    table = Table(title=f"temporal kernels, 1 thread, {width}x{height}, median CPU ms of {repeats}")
    for col in ("case", "motion", base, "working tree", "ratio", "bitwise equal"):
        table.add_column(col)
    for case, label, a, b, same in kernel_rows(base, height, width, repeats):
        table.add_row(case, label, f"{a:.2f}", f"{b:.2f}", f"{b / a:.3f}", str(same))
    console.print(table)


if __name__ == "__main__":
    app()
