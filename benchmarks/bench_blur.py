"""CPU benchmark of the bilateral blur strategies against kornia's joint bilateral blur, same inputs and run.

Run: ``.venv/bin/python benchmarks/bench_blur.py`` (``--quick`` for 512x512 only). Prints a table and writes
``benchmarks/results/blur_cpu.md``. ``--baseline OTHER.cpp``: instead, this checkout's kernel against another
version of ``bilateral_blur.cpp`` built with the same flags (e.g. ``git show
main:torch_ssgi/native/bilateral_blur.cpp > /tmp/b.cpp``): the C entry points called directly into
preallocated outputs, 1920x1080, C = 3, the defaults, single thread, ``time.process_time``, interleaved per
round, median of the per-round ratios, whether the outputs are bitwise equal; no file. Targets (issue 2,
1920x1080 fp32, 2 cores): fused <= 150 ms eager, the compiled fast path <= 60 ms and >= 5x faster than kornia
(checked for both compiled kernels: the ``torch.compile`` graph and the C++ ``native`` kernel), unfold peak
extra memory <= 256 MiB.
"""

from __future__ import annotations

import ctypes
import statistics
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Annotated

import kornia
import torch
import typer
from _common import RESULTS, machine_header, peak_extra_bytes, write_result
from rich.console import Console
from rich.table import Table

from torch_ssgi import bilateral_blur
from torch_ssgi.benchtools import interleaved_rounds, paired_ratio
from torch_ssgi.native import build

app = typer.Typer(add_completion=False)


def gbuffer(H: int, W: int):
    g = torch.Generator().manual_seed(0)
    x = torch.rand(1, 3, H, W, generator=g)
    xs = torch.arange(W).view(1, 1, 1, W).float()
    d = 1.0 + 0.5 * (xs > W / 2) + 0.02 * torch.rand(1, 1, H, W, generator=g)
    n = torch.nn.functional.normalize(
        torch.randn(1, 3, H, W, generator=g) * 0.1 + torch.tensor([0, 0, 1.0]).view(1, 3, 1, 1), dim=1
    )
    return x, d, n


def _targets(results: dict) -> list[str]:
    """Issue 2's 1920x1080 targets, checked on the median and on the fastest run."""
    fused = results["fused (eager)"]
    unfold_mib = results["unfold (tiled)"][3] / 2**20

    def verdict(ok: bool) -> str:
        return "met" if ok else "NOT met"

    lines = [
        f"- fused (eager) <= 150 ms: median {fused[0]:.1f} ms ({verdict(fused[0] <= 150)}), fastest "
        f"{fused[1]:.1f} ms ({verdict(fused[1] <= 150)})",
    ]
    for name in ("native (C++ kernel)", "compiled"):
        med, lo, ratio = results[name][0], results[name][1], results[name][4]
        lines += [
            f"- {name} <= 60 ms: median {med:.1f} ms ({verdict(med <= 60)}), fastest {lo:.1f} ms "
            f"({verdict(lo <= 60)})",
            f"- {name} >= 5x faster than kornia (paired per round): {ratio:.1f}x ({verdict(ratio >= 5)})",
        ]
    lines.append(
        f"- unfold peak extra memory <= 256 MiB: {unfold_mib:.0f} MiB ({verdict(unfold_mib <= 256)})"
    )
    return lines


def native_build_seconds() -> float:
    """Time to build the native kernel from scratch (into a throw-away cache; the real cache is kept)."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        build.load_kernel("bilateral_blur.cpp", cache=Path(tmp))
        return time.perf_counter() - t0


def _baseline_entry(source: Path, folder: Path):
    """``ssgi_bilateral_blur_f32`` of ``source``, built with build.py's flags (this checkout's headers)."""
    from torch_ssgi.native import bilateral_op

    compiler = build.find_compiler()
    if compiler is None:
        raise typer.BadParameter("no C++ compiler on PATH", param_hint="--baseline")
    target = folder / "baseline.so"
    flags = (*build.BASE_FLAGS, *build.openmp_flags(), *build.HOST_FLAGS, f"-I{build.SOURCE_DIR}")
    subprocess.run([compiler, *flags, str(source), "-o", str(target)], check=True)
    fn = ctypes.CDLL(str(target)).ssgi_bilateral_blur_f32
    ours = bilateral_op._entry(torch.float32)
    fn.argtypes, fn.restype = ours.argtypes, ours.restype
    return fn


def _against_baseline(source: Path, repeats: int) -> None:
    """This checkout's kernel against ``source``'s: single thread, process time, same inputs, interleaved."""
    from torch_ssgi.bilateral import gaussian_weights
    from torch_ssgi.native import bilateral_op

    if not source.is_file():
        raise typer.BadParameter(f"{source} is not a file", param_hint="--baseline")
    H, W = 1080, 1920
    x, d, n = gbuffer(H, W)
    spatial = torch.tensor(gaussian_weights(5, 2.0), dtype=torch.float32)
    with tempfile.TemporaryDirectory() as folder:
        entries = {
            "baseline": _baseline_entry(source, Path(folder)),
            "this checkout": bilateral_op._entry(torch.float32),
        }
        outs = {name: torch.empty_like(x) for name in entries}

        def call(fn, out, threads):
            args = (x, d, n, out)
            rc = fn(*(t.data_ptr() for t in args), 1, 3, H, W, 2, spatial.data_ptr(), 1 / 0.1, 16.0, threads)
            if rc != 0:
                raise RuntimeError(f"kernel failed with code {rc}")

        times: dict[str, list[float]] = {k: [] for k in entries}
        for r in range(repeats + 1):
            for name, fn in entries.items():
                t0 = time.process_time()
                call(fn, outs[name], 1)
                if r:  # round 0 warms up
                    times[name].append(time.process_time() - t0)
        threaded = torch.empty_like(x)
        call(entries["this checkout"], threaded, 2)
    ratio = statistics.median(a / b for a, b in zip(times["this checkout"], times["baseline"], strict=True))
    for name, t in times.items():
        print(f"{name}: median {1000 * statistics.median(t):.2f} ms process time (1 thread)")
    print(f"this checkout / baseline, median of {repeats} per-round ratios: {ratio:.3f}")
    print(f"outputs bitwise equal: {torch.equal(outs['this checkout'], outs['baseline'])}")
    print(f"this checkout, 1 vs 2 threads bitwise equal: {torch.equal(outs['this checkout'], threaded)}")


@app.command()
def main(
    quick: bool = typer.Option(False, help="512x512 only, fewer repeats"),
    repeats: int = 7,
    baseline: Annotated[
        Path | None, typer.Option(help="another bilateral_blur.cpp to time this checkout's against")
    ] = None,
) -> None:
    if baseline is not None:
        _against_baseline(baseline, repeats)
        return
    console = Console()
    sizes = [(512, 512)] if quick else [(512, 512), (1080, 1920)]
    rows = []
    targets: list[str] = []
    build_s = native_build_seconds()
    for H, W in sizes:
        x, d, n = gbuffer(H, W)
        guide = torch.cat([d, n], dim=1)
        t0 = time.perf_counter()
        with torch.no_grad():
            bilateral_blur(x, d, n, strategy="compiled")
        compile_s = time.perf_counter() - t0

        def blur(strategy, x=x, d=d, n=n):
            return lambda: bilateral_blur(x, d, n, strategy=strategy)

        cases = {
            "fused (eager)": blur("fused"),
            "compiled": blur("compiled"),
            "native (C++ kernel)": blur("native"),
            "unfold (tiled)": blur("unfold"),
            "kornia joint_bilateral_blur": lambda x=x, guide=guide: kornia.filters.joint_bilateral_blur(
                x, guide, 5, 0.1, (2.0, 2.0), border_type="replicate"
            ),
        }
        with torch.no_grad():
            rounds = interleaved_rounds(cases, repeats=repeats, warmup=1, block=3)
            results = {}
            for name, fn in cases.items():
                flat = [t for r in rounds[name] for t in r]
                mem = peak_extra_bytes(fn) if name != "compiled" else float("nan")
                ratio = paired_ratio(rounds, "kornia joint_bilateral_blur", name)
                results[name] = (statistics.median(flat), min(flat), max(flat), mem, ratio)
        for name, (med, lo, hi, mem, ratio) in results.items():
            rows.append((f"{W}x{H}", name, med, lo, hi, mem, ratio))
        rows.append(
            (f"{W}x{H}", "compile time of 'compiled' (one-off)", compile_s * 1e3, None, None, None, None)
        )
        rows.append(
            (f"{W}x{H}", "build time of 'native' (one-off, any size)", build_s * 1e3, None, None, None, None)
        )
        if (H, W) == (1080, 1920):
            targets = _targets(results)

    table = Table(title="bilateral blur, fp32, 5x5, B=1, C=3 (median of runs)")
    for col in ("size", "path", "median ms", "min-max ms", "peak extra MiB", "speed-up vs kornia"):
        table.add_column(col)
    md = [
        "| size | path | median ms | min-max ms | peak extra MiB | speed-up vs kornia |",
        "|---|---|---|---|---|---|",
    ]
    for size, name, med, lo, hi, mem, ratio in rows:
        cells = [
            size,
            name,
            f"{med:.1f}",
            f"{lo:.1f}-{hi:.1f}" if lo is not None else "",
            "" if mem is None or mem != mem else f"{mem / 2**20:.0f}",
            f"{ratio:.1f}x" if ratio is not None else "",
        ]
        table.add_row(*cells)
        md.append("| " + " | ".join(cells) + " |")
    console.print(table)
    for line in targets:
        console.print(line)
    if not quick:
        text = (
            "# Bilateral blur on the CPU\n\n"
            + machine_header(
                {"kornia peer": "joint_bilateral_blur(x, cat(depth, normal), 5, 0.1, (2, 2), replicate)"}
            )
            + "\n\nCommand: `.venv/bin/python benchmarks/bench_blur.py`. The paths are timed round-robin, "
            "so load changes on this shared machine hit all alike: each round runs every path as a block of "
            "one untimed and 3 timed calls (medians over all rounds), so each is timed in its own steady "
            "state, as in a render loop, not in the allocator state the previous path left. Speed-up vs "
            "kornia: the median over rounds of kornia's block median / the path's block median in the same "
            "round (this VM has phases of tens of seconds at half CPU speed, which whole-run medians mix; "
            "the fastest run is the uncontended estimate). Peak extra memory: torch CPU allocations "
            "during one call (output included), from the profiler; not measured for the compiled path, whose "
            "buffers inductor allocates outside the profiler's view, and for the native kernel only its "
            "output: its C++ work buffers, (k (2C + 8) + (k^2 - 1) (r + 1) / 2) S floats per thread for "
            "column strips of S (<= 4096 at k = 3, 2048 at 5, 1024 above; 0.9 MiB at the defaults; see "
            "torch_ssgi/bilateral.py), are outside torch's allocator.\n\n"
            + "\n".join(md)
            + "\n\n## Targets (1920x1080)\n\n"
            + "\n".join(targets)
            + "\n"
        )
        write_result(RESULTS / "blur_cpu.md", text)
        console.print(f"wrote {RESULTS / 'blur_cpu.md'}")


if __name__ == "__main__":
    app()
