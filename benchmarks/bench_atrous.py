"""CPU benchmark of the quality preset's spatial filter: the native a-trous kernel against the torch path and
kornia's joint bilateral blur, same inputs, same rounds.

The filter is ``atrous_filter`` with the quality preset's settings (``PRESETS["quality"]``: 4 passes of 3x3,
steps 1, 2, 4, 8, ``sigma_luminance`` 6, ``sigma_depth`` its ``sigma_depth_scale`` of the denoiser's, with
its ``depth_step_power`` and ``prefilter_luminance``, the 3x3 spatial variance estimate computed by the
filter), on a 1920x1080 float32 G-buffer, ``torch.get_num_threads()`` threads (2 on the project's machine).
Cases, timed round-robin (each round runs every case as a block of one untimed and 3 timed calls):
``native`` (one C++ call), ``native`` with temporal moments (``moments=``, ``history_length=``: the quality
pipeline's call, histories of 1-19 frames so that a sixth of the pixels, in every row, take the spatial
estimate), ``fused`` (the torch path), the native seed blur 5x5 and ``kornia.filters.joint_bilateral_blur``
5x5 (the issue's yardstick). Ratios are paired per round (median over rounds of the two block medians' ratio),
since this shared VM's speed drifts between phases. Then the native kernel alone at 512x512 to 3840x2160 for
the scaling exponent (log-log slope of time against pixels).

Run: ``.venv/bin/python benchmarks/bench_atrous.py`` (``--repeats``; ``--quick``: 1920x1080 only, fewer
repeats, no file; ``--baseline OTHER.cpp``: instead, this checkout's kernel against another version of
``atrous.cpp`` built with the same flags, e.g. ``git show main:torch_ssgi/native/atrous.cpp > /tmp/a.cpp``,
single thread, ``time.process_time``, interleaved per round (the order flipped every round), median of the
per-round ratios, no file: the quality preset's call with temporal moments whose history is long but for
0.05% of the pixels (as the pipeline's) or a sixth of them (``--short 0.17``), both options off in both
kernels (with their bits compared), then this checkout's with ``depth_step_power`` 2, with
``prefilter_luminance`` and with both, against its own options-off call; the other version must have this
checkout's C signature or the one before the two options: ``benchmarks/compare_quality_frame.py`` compares
whole revisions).
Writes ``benchmarks/results/atrous_cpu.md``. Targets (issue 14, 1920x1080 float32, 2 threads): the quality
preset's spatial filter <= 45 ms, i.e. >= 4.8x kornia at the ~215 ms the issue assumes for it; time linear
in pixels (exponent 0.9-1.1).
"""

from __future__ import annotations

import ctypes
import inspect
import math
import statistics
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Annotated

import kornia
import torch
import typer
from _common import RESULTS, machine_header, write_result
from bench_blur import gbuffer

from torch_ssgi import SSGIDenoiser, bilateral_blur
from torch_ssgi.atrous import atrous_filter
from torch_ssgi.benchtools import interleaved_rounds, paired_ratio
from torch_ssgi.pipeline import PRESETS

app = typer.Typer(add_completion=False)
#: The issue's kornia figure (ms, 1920x1080 5x5: the middle of its 180-250 ms) the 45 ms target assumes.
KORNIA_ASSUMED_MS, TARGET_MS = 215.0, 45.0
KORNIA = "kornia joint_bilateral_blur 5x5"


def _quality_kwargs() -> dict:
    q = PRESETS["quality"]
    kw = {
        k: q[k] for k in ("passes", "kernel_size", "sigma_spatial", "sigma_luminance", "variance_kernel_size")
    }
    kw.update({k: q[k] for k in ("depth_step_power", "prefilter_luminance") if k in q})
    if "sigma_depth_scale" in q:  # of the denoiser's sigma_depth (its default)
        sigma_depth = inspect.signature(SSGIDenoiser).parameters["sigma_depth"].default
        kw["sigma_depth"] = sigma_depth * q["sigma_depth_scale"]
    return kw


def _temporal_moments(x, short: float | None = None):
    """Moments ``(1, 2, H, W)`` like a temporal accumulator's and a history length of 1-19 frames per pixel
    (random: the pixels below ``MIN_TEMPORAL_FRAMES`` sit in every row, as under a jittered camera); with
    ``short``, 19 frames but for that fraction of the pixels, at random, which hold 1."""
    g = torch.Generator().manual_seed(0)
    lum = x.mean(1, keepdim=True)
    moments = torch.cat([lum, lum.square() + 0.05 * torch.rand(lum.shape, generator=g)], dim=1)
    if short is not None:
        return moments, torch.where(torch.rand(lum.shape, generator=g) < short, 1.0, 19.0)
    return moments, torch.randint(1, 20, lum.shape, generator=g).float()


def _flat(rounds, name):
    return [t for r in rounds[name] for t in r]


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def _baseline_entry(source: Path, folder: Path):
    """``ssgi_atrous_f32`` of ``source`` built as build.py builds the kernel (this checkout's common.h), with
    this checkout's arguments; a kernel from before the two options (no ``depth_scales`` argument) takes
    them off only."""
    from torch_ssgi.native import atrous_op, build

    compiler = build.find_compiler()
    if compiler is None:
        raise typer.BadParameter("no C++ compiler on PATH", param_hint="--baseline")
    target = folder / "baseline.so"
    flags = (*build.BASE_FLAGS, *build.HOST_FLAGS, f"-I{build.SOURCE_DIR}")
    subprocess.run([compiler, *flags, str(source), "-o", str(target)], check=True)
    fn = ctypes.CDLL(str(target)).ssgi_atrous_f32
    ours = atrous_op._entry()
    fn.restype = ours.restype
    if "depth_scales" in source.read_text():
        fn.argtypes = ours.argtypes
        return fn
    fn.argtypes = [*ours.argtypes[:-3], ours.argtypes[-1]]  # (..., luma, threads)

    def before_the_options(*args):
        *rest, scales, prefilter, threads = args
        if scales is not None or prefilter:
            raise ValueError("--baseline: this kernel has no depth_step_power / prefilter_luminance")
        return fn(*rest, threads)

    return before_the_options


def _against_baseline(source: Path, repeats: int, short: float) -> None:
    """This checkout's kernel against ``source``'s (options off), and with the options on against off:
    single thread, process time, same inputs, interleaved."""
    from torch_ssgi.native import atrous_op
    from torch_ssgi.native.atrous_op import atrous_native

    if not source.is_file():
        raise typer.BadParameter(f"{source} is not a file", param_hint="--baseline")
    kw = _quality_kwargs()
    sd = kw.pop("sigma_depth", 0.1)
    kw.pop("depth_step_power", None), kw.pop("prefilter_luminance", None)
    x, d, n = gbuffer(1080, 1920)
    moments, history = _temporal_moments(x, short)
    torch.set_num_threads(1)
    original = atrous_op._entry
    ours, theirs = original(), None

    def call(p: float, prefilter: bool):
        args = (x, d, n, None, moments, history, 19.0, kw["passes"], kw["kernel_size"], kw["sigma_spatial"])
        args += (sd, 16.0, kw["sigma_luminance"], kw["variance_kernel_size"], False, None, p, prefilter)
        return atrous_native(*args)[0]

    cases = {  # name: (kernel, depth_step_power, prefilter_luminance)
        "baseline": ("baseline", 0.0, False),
        "this checkout": ("ours", 0.0, False),
        "depth_step_power 2": ("ours", 2.0, False),
        "prefilter_luminance": ("ours", 0.0, True),
        "both": ("ours", 2.0, True),
    }
    with tempfile.TemporaryDirectory() as folder:
        theirs = _baseline_entry(source, Path(folder))
        entries = {"baseline": theirs, "ours": ours}
        times: dict[str, list[float]] = {k: [] for k in cases}
        outs = {}
        try:
            with torch.no_grad():
                for r in range(repeats + 1):
                    order = list(cases.items()) if r % 2 else list(cases.items())[::-1]
                    for name, (kernel, p, prefilter) in order:
                        atrous_op._entry = lambda fn=entries[kernel]: fn
                        t0 = time.process_time()
                        outs[name] = call(p, prefilter)
                        if r:  # round 0 warms up
                            times[name].append(time.process_time() - t0)
        finally:
            atrous_op._entry = original
    short_share = float((history < 4).float().mean())
    print(
        f"native a-trous, 1920x1080 fp32 C = 3, {kw}, sigma_depth {sd}, temporal moments "
        f"({short_share:.2%} short histories), 1 thread, process time, {repeats} rounds:"
    )
    for name, t in times.items():
        print(f"  {name}: median {1000 * statistics.median(t):.1f} ms")

    def ratio(a: str, b: str) -> float:
        return statistics.median(u / v for u, v in zip(times[a], times[b], strict=True))

    print(
        f"  this checkout / baseline (options off), median of per-round ratios: "
        f"{ratio('this checkout', 'baseline'):.3f}"
    )
    same = torch.equal(outs["this checkout"], outs["baseline"])
    diff = float((outs["this checkout"] - outs["baseline"]).abs().max())
    print(f"  options off: bitwise equal to the baseline: {same} (max |difference| {diff:.1e})")
    for name in ("depth_step_power 2", "prefilter_luminance", "both"):
        print(f"  {name} / options off, median of per-round ratios: {ratio(name, 'this checkout'):.3f}")


@app.command()
def main(
    repeats: int = 7,
    quick: bool = typer.Option(False, help="1920x1080 only, 3 rounds, no file"),
    baseline: Annotated[
        Path | None, typer.Option(help="another atrous.cpp to time this checkout's against")
    ] = None,
    short: float = typer.Option(0.0005, help="with --baseline: the share of short histories"),
) -> None:
    if baseline is not None:
        _against_baseline(baseline, repeats, short)
        return
    kw = _quality_kwargs()
    x, d, n = gbuffer(1080, 1920)
    guide = torch.cat([d, n], dim=1)
    moments, history = _temporal_moments(x)
    cases = {
        "native (one C++ call)": lambda: atrous_filter(x, d, n, strategy="native", **kw),
        "native, temporal moments": lambda: atrous_filter(
            x, d, n, moments=moments, history_length=history, max_frames=19.0, strategy="native", **kw
        ),
        "fused (torch path)": lambda: atrous_filter(x, d, n, strategy="fused", **kw),
        "native seed blur 5x5": lambda: bilateral_blur(x, d, n, strategy="native"),
        KORNIA: lambda: kornia.filters.joint_bilateral_blur(
            x, guide, 5, 0.1, (2.0, 2.0), border_type="replicate"
        ),
    }
    with torch.no_grad():
        a = atrous_filter(x, d, n, strategy="native", **kw)
        b = atrous_filter(x, d, n, strategy="fused", **kw)
        max_diff = float((a - b).abs().max())
        rounds = interleaved_rounds(cases, repeats=3 if quick else repeats, warmup=1, block=3)
    rows = []
    for name in cases:
        t = _flat(rounds, name)
        vs_native = paired_ratio(rounds, name, "native (one C++ call)")
        rows.append(
            (name, statistics.median(t), min(t), max(t), paired_ratio(rounds, KORNIA, name), vs_native)
        )
    lines = [
        "| path (1920x1080, fp32, C = 3) | median ms | min-max ms | speed-up vs kornia | time / native |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {name} | {med:.1f} | {lo:.1f}-{hi:.1f} | {vk:.2f}x | {vn:.2f}x |"
        for name, med, lo, hi, vk, vn in rows
    ]
    native = rows[0]
    fused = next(row for row in rows if row[0].startswith("fused"))
    ratio_target = KORNIA_ASSUMED_MS / TARGET_MS
    targets = [
        f"- <= {TARGET_MS:.0f} ms: median {native[1]:.1f} ms ({_verdict(native[1] <= TARGET_MS)}), fastest "
        f"{native[2]:.1f} ms ({_verdict(native[2] <= TARGET_MS)})",
        f"- >= {ratio_target:.1f}x kornia (the same target at the issue's {KORNIA_ASSUMED_MS:.0f} ms for "
        f"kornia), paired: {native[4]:.2f}x ({_verdict(native[4] >= ratio_target)})",
        f"- native vs the torch path: {fused[5]:.1f}x faster (paired); outputs differ by at most "
        f"{max_diff:.1e}",
    ]
    scaling = []
    if not quick:
        sizes = [(512, 512), (1080, 1920), (2160, 3840)]
        timings = {}
        for H, W in sizes:
            xs, ds, ns = gbuffer(H, W)
            with torch.no_grad():
                r = interleaved_rounds(
                    {"n": lambda xs=xs, ds=ds, ns=ns: atrous_filter(xs, ds, ns, strategy="native", **kw)},
                    repeats=3,
                    warmup=1,
                    block=3,
                )
            timings[(H, W)] = statistics.median(_flat(r, "n"))
        (h0, w0), (h1, w1) = sizes[0], sizes[-1]
        slope = math.log(timings[sizes[-1]] / timings[sizes[0]]) / math.log((h1 * w1) / (h0 * w0))
        scaling = ["| size | native median ms | ns / pixel |", "|---|---|---|"]
        scaling += [f"| {W}x{H} | {t:.1f} | {t * 1e6 / (H * W):.1f} |" for (H, W), t in timings.items()]
        targets.append(
            f"- time linear in pixels (log-log exponent 0.9-1.1, {w0}x{h0} to {w1}x{h1}): {slope:.2f} "
            f"({_verdict(0.9 <= slope <= 1.1)}; timed after the rounds above, so its milliseconds are of "
            "another phase)"
        )
    print("\n".join(lines + [""] + scaling + [""] + targets))
    if quick:
        return
    text = (
        "# The quality preset's spatial filter on the CPU (native a-trous kernel)\n\n"
        + machine_header(
            {"filter": f"atrous_filter(**PRESETS['quality'] settings) = {kw}", "kornia peer": KORNIA}
        )
        + "\n\nCommand: `.venv/bin/python benchmarks/bench_atrous.py`. One call of the native kernel runs "
        "the whole spatial stage (the 3x3 spatial variance estimate, 4 a-trous passes with the variance "
        "propagated). The paths are timed round-robin: each round runs every path as a block of one untimed "
        "and 3 timed calls, medians over all rounds; the ratios are paired per round (this VM is shared by "
        "several jobs and its speed drifts by 2-7x between phases, so milliseconds of different runs do not "
        "compare; the ratios to the peers of the same round do). Time / native: how many times the native "
        "call's time each path takes.\n\n"
        + "\n".join(lines)
        + "\n\n"
        + ("## Scaling (native)\n\n" + "\n".join(scaling) + "\n\n" if scaling else "")
        + "## Targets (1920x1080)\n\n"
        + "\n".join(targets)
        + "\n"
    )
    write_result(RESULTS / "atrous_cpu.md", text)
    print(f"wrote {RESULTS / 'atrous_cpu.md'}")


if __name__ == "__main__":
    app()
