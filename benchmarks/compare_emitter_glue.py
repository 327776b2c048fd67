"""A/B of the quality preset's emitter glue: ``SSGIDenoiser(preset="quality")`` + motion, one frame, with the
emitter search, segment and its filter of a git revision vs the working tree's.

The revision's side: its ``native/emitters.cpp`` (with its headers) built with the flags of
``torch_ssgi/native/build.py`` and called directly (ctypes), its ``emitter_rim.py`` loaded beside the working
tree's modules, and its glue (the emitters, then the segment of their mask, then the filter among the segment
with its box found again); everything else (temporal, variance, a-trous) is the working tree's, so the
difference is the glue's. The two denoisers take turns on the same frames (the order flipped every round),
each frame timed with ``time.process_time`` (CPU time of this process: what stays honest on a loaded
machine), and their outputs are checked bitwise equal every frame. Frames: ``bench_pipeline.gbuffer``
without lights (nothing found: the benchmark's frame) and with two lights whose edges hold 2-spp coverage
(a segment to find and filter). Prints medians and the median of the paired ratios; writes no results file
(a developer's comparison, not a target).

Run: ``.venv/bin/python benchmarks/compare_emitter_glue.py --base main`` (one thread: the CPU time of more
counts the OpenMP team's spin-waits; ``--threads 2`` only on a quiet machine).
"""

from __future__ import annotations

import ctypes
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
import typer
from bench_pipeline import gbuffer
from rich.console import Console
from rich.table import Table

from torch_ssgi import SSGIDenoiser
from torch_ssgi.emitters import _stride
from torch_ssgi.native.build import BASE_FLAGS, HOST_FLAGS, SOURCE_DIR, find_compiler, openmp_flags
from torch_ssgi.native.emitters_op import torch_add_fuses
from torch_ssgi.pipeline import ALBEDO_EPS
from torch_ssgi.variance import LUMA_WEIGHTS

app = typer.Typer(add_completion=False)
SIZES = ((256, 256), (720, 1280), (1080, 1920))


def _show(rev: str, path: str) -> bytes:
    return subprocess.check_output(["git", "-C", str(SOURCE_DIR), "show", f"{rev}:{path}"])


def build_kernel(folder: Path, rev: str):
    """The revision's ``ssgi_emitters_f32`` (its 14-argument mask-only entry point)."""
    listed = subprocess.check_output(
        ["git", "-C", str(SOURCE_DIR), "ls-tree", "--full-name", "--name-only", rev, "."], text=True
    ).split()
    for name in [Path(p).name for p in listed if p.endswith((".h", "/emitters.cpp"))]:
        (folder / name).write_bytes(_show(rev, f"torch_ssgi/native/{name}"))
    lib = folder / "emitters.so"
    flags = (*BASE_FLAGS, *HOST_FLAGS, *openmp_flags())
    cmd = [find_compiler(), *flags, str(folder / "emitters.cpp"), "-o", str(lib)]
    subprocess.run(cmd, check=True)
    fn = ctypes.CDLL(str(lib)).ssgi_emitters_f32
    P, N, F, C = ctypes.c_void_p, ctypes.c_int64, ctypes.c_float, ctypes.c_int
    fn.argtypes = [P, P, P, P, N, N, N, N, F, C, F, P, C, C]
    fn.restype = ctypes.c_int
    return fn


def load_rim(folder: Path, rev: str):
    """The revision's ``emitter_rim`` module, loaded as ``torch_ssgi._base_emitter_rim``."""
    path = folder / "emitter_rim.py"
    path.write_bytes(_show(rev, "torch_ssgi/emitter_rim.py"))
    spec = importlib.util.spec_from_file_location("torch_ssgi._base_emitter_rim", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def base_denoiser(kernel, rim):
    """``SSGIDenoiser(preset="quality")`` with the revision's emitter glue."""

    class Base(SSGIDenoiser):
        def _find(self, x, depth, normal):
            H, W = x.shape[2], x.shape[3]
            f = self.emitters
            out = torch.empty((x.shape[0], 1, H, W), dtype=torch.bool)
            luma = torch.tensor(LUMA_WEIGHTS)
            args = (x.data_ptr(), depth.data_ptr(), normal.data_ptr(), out.data_ptr(), x.shape[0], H, W)
            rest = (_stride(H, W), f.ratio, f.min_neighbours, f.tolerance, luma.data_ptr())
            assert kernel(*args, *rest, int(torch_add_fuses()), torch.get_num_threads()) == 0
            return out

        def _demodulate(self, x, depth, normal, albedo, emission):
            exclude = None
            if emission is not None:
                x = x - emission
            elif self.emitters is not None:
                exclude = self._find(x, depth, normal)
                if self.emitter_rim is not None:
                    exclude = self.base_rim.segment(exclude, x, depth, normal, self.emitters.ratio)
            factor = None
            if albedo is not None:
                factor = torch.where(albedo > ALBEDO_EPS, albedo, 1.0)
                x = x / factor

            def restore(out):
                out = out * factor if factor is not None else out
                return out + emission if emission is not None else out

            return x, exclude, None, restore

        def _among(self, out, depth, normal, segment, box):
            if self.emitter_rim is None or segment is None:
                return out
            return self.base_rim(out, depth, normal, segment, inplace=True)

    den = Base(preset="quality")
    f = den.emitter_rim
    den.base_rim = rim.FilterAmong(f.rim, f.kernel_size, f.sigma_spatial, f.sigma_depth, f.sigma_normal)
    return den


def frames(H: int, W: int, lights: bool):
    x, d, n, motion = gbuffer(H, W)
    if lights:  # two lights with 2-spp coverage along an edge: a segment to find and filter
        for y0, x0 in ((H // 4, W // 3), (H // 2, W // 8)):
            x[:, :, y0 : y0 + H // 20, x0 : x0 + W // 10] = 300.0
            x[:, :, y0 + H // 20, x0 : x0 + W // 10 : 2] = 150.0
    return x, d, n, motion


@app.command()
def main(
    base: str = typer.Option("main", help="git revision to compare the working tree against"),
    threads: int = typer.Option(1, help="torch.set_num_threads (the kernels' threads)"),
    rounds: int = typer.Option(15, help="timed frames per denoiser and case"),
) -> None:
    torch.set_num_threads(threads)
    table = Table(title=f"quality + motion, one frame: {base} vs working tree ({threads} thread(s))")
    for col in ("frame", "size", f"{base} ms", "tree ms", "saved ms", "tree / base"):
        table.add_column(col)
    with tempfile.TemporaryDirectory() as tmp, torch.no_grad():
        kernel, rim = build_kernel(Path(tmp), base), load_rim(Path(tmp), base)
        for lights in (False, True):
            for H, W in SIZES:
                x, d, n, motion = frames(H, W, lights)
                dens = {"base": base_denoiser(kernel, rim), "tree": SSGIDenoiser(preset="quality")}
                times = {k: [] for k in dens}
                for i in range(rounds + 2):
                    outs = {}
                    for k in dens if i % 2 else reversed(dens):
                        start = time.process_time()
                        outs[k] = dens[k](x, d, n, motion)
                        if i >= 2:
                            times[k].append((time.process_time() - start) * 1e3)
                    if not torch.equal(outs["base"], outs["tree"]):
                        raise SystemExit(f"outputs differ at {W}x{H}, lights={lights}, frame {i}")
                b, t = statistics.median(times["base"]), statistics.median(times["tree"])
                ratio = statistics.median(a / c for a, c in zip(times["tree"], times["base"], strict=True))
                name = "2 lights" if lights else "no light"
                table.add_row(name, f"{W}x{H}", f"{b:.2f}", f"{t:.2f}", f"{b - t:.2f}", f"{ratio:.3f}")
    Console().print(table)


if __name__ == "__main__":
    app()
