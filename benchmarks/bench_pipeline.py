"""The whole pipeline at its default strategies: each stage against kornia, its memory floor, its scaling,
and the first ``torch.compile`` call of every public function and module.

Stages (1920x1080 float32, ``torch.set_num_threads(2)``, default arguments, steady state: histories full):

* seed blur: ``bilateral_blur`` (``strategy="auto"``: native on the CPU);
* seed temporal blend: ``TemporalAccumulation()`` without motion;
* moving temporal mode incl. the moments history: ``TemporalAccumulation(clamp=False, moments=True)`` with
  motion, the radiance and its luminance moments in one pass, as ``SSGIDenoiser(preset="quality")`` runs it;
* quality spatial filter: the quality preset's ``ATrousFilter`` (4 passes of 3x3, its own variance estimate);
* ``SSGIDenoiser(preset="quality")`` and ``SSGIDenoiser()`` with motion, one frame.

Stages without a target, timed in the same rounds: the firefly clamp (``firefly_clamp``, off in the presets)
and the quality frame with motion and albedo (``albedo=``: the radiance demodulated, the output restored).

Every stage is timed round-robin with its peer ``kornia.filters.joint_bilateral_blur`` 5x5 guided by depth
and normals (``cat(depth, normal)``, replicate borders: the guides the filters use, and the call of
``bench_blur.py`` and ``bench_atrous.py``, whose results files gave the ~180-250 ms the issue's milliseconds
assume; this shared VM's speed drifts 2-7x between runs, so the targets are ratios to it), the same kornia
call guided by depth alone (for information: ~2.5x cheaper, 4 guide channels fewer per tap), an in-place
``lerp_`` of two frames and a ``copy_`` of 96 MiB (the memory bandwidth of this run, for the floors).
Memory floor: the bytes a stage must read and write once (inputs, outputs, histories) at that bandwidth.
Scaling: the log-log slope of time against pixels from 256x256 to 3840x2160 (1 = linear). Compile: each
public function and module in a fresh process with an empty inductor cache, first call of
``torch.compile(m)`` at 1920x1080 (default arguments) and its largest relative difference from eager.

Run: ``.venv/bin/python benchmarks/bench_pipeline.py`` (``--quick``: fewer rounds and sizes, no compile).
Writes ``benchmarks/results/pipeline_cpu.md``.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import kornia
import torch
import typer
from _common import RESULTS, machine_header, write_result

from torch_ssgi import (
    ATrousFilter,
    BilateralBlur,
    FireflyClamp,
    SpatialVariance,
    SSGIDenoiser,
    TemporalAccumulation,
    atrous_filter,
    bilateral_blur,
    firefly_clamp,
    luminance,
    spatial_variance,
    temporal_blend,
)
from torch_ssgi.benchtools import interleaved_rounds
from torch_ssgi.pipeline import PRESETS

app = typer.Typer(add_completion=False)

#: The issue's targets at 1920x1080: milliseconds assuming kornia 5x5 at KORNIA_REF_MS (so as ratios to it).
KORNIA_REF_MS = 215.0
TARGETS_MS = {
    "seed blur": 215.0 / 12,
    "seed temporal blend": 4.0,
    "moving temporal + moments": 12.0,
    "quality spatial filter": 45.0,
    "SSGIDenoiser(quality) + motion": 215.0 / 3,
    "SSGIDenoiser() + motion": 215.0 / 7,
}
#: Bytes per pixel each stage must move once (float32): inputs read, outputs and histories written.
#: blur / a-trous: x 3 + depth 1 + normal 3 in, 3 out. Seed blend: current 3 + history 3 in, output 3 +
#: history 3 out. Moving (C channels, M moments): current C, motion 2, depth 1, normal 3, previous slot
#: C + M + 5 in; output C, slot C + M + 5 out; radiance C = 3 with its moments M = 2 in the same slot.
FLOOR_BYTES = {
    "seed blur": 40,
    "seed temporal blend": 48,
    "moving temporal + moments": 4 * (3 + 2 + 1 + 3 + 10 + 3 + 10),
    "quality spatial filter": 40,
}
FLOOR_BYTES["SSGIDenoiser(quality) + motion"] = (
    FLOOR_BYTES["quality spatial filter"] + FLOOR_BYTES["moving temporal + moments"]
)
FLOOR_BYTES["SSGIDenoiser() + motion"] = FLOOR_BYTES["seed blur"] + 4 * (3 + 2 + 1 + 3 + 8 + 3 + 8)
SIZES = [(256, 256), (360, 640), (720, 1280), (1080, 1920), (2160, 3840)]  # (H, W)
#: Stages timed with the others, reported without a target.
EXTRA_STAGES = ("firefly clamp", "SSGIDenoiser(quality) + motion + albedo")


def gbuffer(H: int, W: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(1, 3, H, W, generator=g) * 2
    d = (
        1
        + 0.5 * (torch.arange(W) >= W // 2).float().expand(1, 1, H, W)
        + 0.02 * torch.rand(1, 1, H, W, generator=g)
    )
    n = torch.nn.functional.normalize(
        torch.rand(1, 3, H, W, generator=g) + torch.tensor([0, 0, 2.0]).view(1, 3, 1, 1), dim=1
    )
    motion = 0.5 + 0.3 * torch.randn(1, 2, H, W, generator=g)  # a camera pan with jitter
    return x, d, n, motion


def stages(H: int, W: int) -> dict:
    """The stage callables at one size, histories warmed up (two frames each)."""
    x, d, n, motion = gbuffer(H, W)
    seed_t = TemporalAccumulation()
    # The quality preset's temporal stage: the unclipped samples' history with their moments fused.
    moving_t = TemporalAccumulation(clamp=PRESETS["quality"]["accumulate_clamp"], moments=True)
    quality, seed = SSGIDenoiser(preset="quality"), SSGIDenoiser()
    quality_albedo = SSGIDenoiser(preset="quality")
    albedo = 0.1 + 0.8 * torch.rand(1, 3, H, W, generator=torch.Generator().manual_seed(7))
    a, b = x.clone(), x.flip(3).contiguous()
    guide = torch.cat([d, n], dim=1)  # kornia's guide: the filters' depth and normals
    src, dst = torch.empty(24 * 2**20), torch.empty(24 * 2**20)

    fns = {
        "kornia jbf 5x5": lambda: kornia.filters.joint_bilateral_blur(
            x, guide, (5, 5), 0.1, (2.0, 2.0), border_type="replicate"
        ),
        "kornia jbf 5x5, depth guide": lambda: kornia.filters.joint_bilateral_blur(
            x, d, (5, 5), 0.1, (2.0, 2.0)
        ),
        "lerp_ (peer)": lambda: a.lerp_(b, 0.1),
        "copy_ 96 MiB": lambda: dst.copy_(src),
        "seed blur": lambda: bilateral_blur(x, d, n),
        "seed temporal blend": lambda: seed_t(x),
        "moving temporal + moments": lambda: moving_t(x, motion=motion, depth=d, normal=n),
        "quality spatial filter": lambda: quality.atrous(x, d, n, None),
        "SSGIDenoiser(quality) + motion": lambda: quality(x, d, n, motion),
        "SSGIDenoiser() + motion": lambda: seed(x, d, n, motion),
        "firefly clamp": lambda: firefly_clamp(x, d, n),
        "SSGIDenoiser(quality) + motion + albedo": lambda: quality_albedo(x, d, n, motion, albedo=albedo),
    }
    with torch.no_grad():
        for fn in fns.values():
            fn()
            fn()
    return fns


def measure(H: int, W: int, repeats: int) -> dict[str, float]:
    fns = stages(H, W)
    with torch.no_grad():
        rounds = interleaved_rounds(fns, repeats=repeats, warmup=0, block=2)
    return {name: statistics.median(t for r in rs for t in r) for name, rs in rounds.items()}


# ---- torch.compile ---------------------------------------------------------------------------------------

COMPILE_CASES = [
    "bilateral_blur",
    "BilateralBlur",
    "atrous_filter",
    "ATrousFilter",
    "spatial_variance",
    "SpatialVariance",
    "firefly_clamp",
    "FireflyClamp",
    "luminance",
    "temporal_blend",
    "TemporalAccumulation",
    "TemporalAccumulation+motion",
    "SSGIDenoiser",
    "SSGIDenoiser+motion",
    "SSGIDenoiser(quality)+motion",
]


def compile_case(name: str, H: int, W: int) -> dict:
    """First ``torch.compile`` call of one public callable (default arguments) and its error vs eager."""
    x, d, n, motion = gbuffer(H, W)
    ctor = {
        "bilateral_blur": (lambda: bilateral_blur, (x, d, n), {}),
        "BilateralBlur": (BilateralBlur, (x, d, n), {}),
        "atrous_filter": (lambda: atrous_filter, (x, d, n), {}),
        "ATrousFilter": (ATrousFilter, (x, d, n), {}),
        "spatial_variance": (lambda: spatial_variance, (x, d, n), {}),
        "SpatialVariance": (SpatialVariance, (x, d, n), {}),
        "firefly_clamp": (lambda: firefly_clamp, (x, d, n), {}),
        "FireflyClamp": (FireflyClamp, (x, d, n), {}),
        "luminance": (lambda: luminance, (x,), {}),
        "temporal_blend": (lambda: temporal_blend, (x, x.flip(3), 0.1), {}),
        "TemporalAccumulation": (TemporalAccumulation, (x,), {}),
        "TemporalAccumulation+motion": (
            TemporalAccumulation,
            (x,),
            {"motion": motion, "depth": d, "normal": n},
        ),
        "SSGIDenoiser": (SSGIDenoiser, (x, d, n), {}),
        "SSGIDenoiser+motion": (SSGIDenoiser, (x, d, n, motion), {}),
        "SSGIDenoiser(quality)+motion": (lambda: SSGIDenoiser(preset="quality"), (x, d, n, motion), {}),
    }[name]
    make, args, kwargs = ctor
    want = make()(*args, **kwargs)
    compiled = torch.compile(make())
    t0 = time.perf_counter()
    got = compiled(*args, **kwargs)
    first = time.perf_counter() - t0
    rel = ((got - want).abs() / want.abs().clamp_min(1e-6)).max().item()
    return {"case": name, "first_call_s": first, "max_rel_diff": rel}


def run_compiles(H: int, W: int, timeout: int) -> list[dict]:
    rows = []
    for name in COMPILE_CASES:
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "TORCHINDUCTOR_CACHE_DIR": cache, "PYTHONWARNINGS": "ignore"}
            cmd = [sys.executable, __file__, "--compile-case", name, "--height", str(H), "--width", str(W)]
            try:
                res = subprocess.run(
                    cmd, capture_output=True, text=True, env=env, timeout=timeout, check=False
                )
                line = [ln for ln in res.stdout.splitlines() if ln.startswith("{")]
                rows.append(json.loads(line[-1]) if line else {"case": name, "error": res.stderr[-300:]})
            except subprocess.TimeoutExpired:
                rows.append({"case": name, "error": f"first call over {timeout} s"})
        print(rows[-1], flush=True)
    return rows


# ---- report ----------------------------------------------------------------------------------------------


def slope(points: list[tuple[float, float]]) -> float:
    """Least-squares slope of log(ms) against log(pixels)."""
    xs, ys = [math.log(p) for p, _ in points], [math.log(t) for _, t in points]
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    return sum((a - mx) * (b - my) for a, b in zip(xs, ys, strict=True)) / sum((a - mx) ** 2 for a in xs)


def report(full: dict[str, float], scaling: dict[str, list], compiles: list[dict], args: str) -> str:
    k = full["kornia jbf 5x5"]
    bw = 2 * 96 * 2**20 / (full["copy_ 96 MiB"] / 1e3)  # bytes per second, read + write
    px = 1920 * 1080
    lines = [
        "# The pipeline at its default strategies on the CPU (benchmarks/bench_pipeline.py)",
        "",
        machine_header({"command": f"benchmarks/bench_pipeline.py {args}".strip()}),
        "",
        "Peers in the same rounds: kornia `joint_bilateral_blur` 5x5 guided by depth and normals (the "
        "guides the filters use; the call of bench_blur.py and bench_atrous.py) "
        f"**{k:.1f} ms** (guided by depth alone, for information: "
        f"{full['kornia jbf 5x5, depth guide']:.1f} ms), in-place `lerp_` of two "
        f"frames {full['lerp_ (peer)']:.2f} ms, `copy_` of 96 MiB {full['copy_ 96 MiB']:.2f} ms "
        f"(memory bandwidth {bw / 1e9:.1f} GB/s read + write). Targets are the issue's milliseconds scaled "
        f"by this run's kornia time / {KORNIA_REF_MS:.0f} ms.",
        "",
        "## Targets at 1920x1080 (float32, 2 threads, medians)",
        "",
        "| stage | ms | x kornia | target (scaled) | met | memory floor | ms / floor | scaling exponent |",
        "|---|---:|---:|---:|:-:|---:|---:|---:|",
    ]
    for name, target in TARGETS_MS.items():
        ms = full[name]
        scaled = target * k / KORNIA_REF_MS
        floor = FLOOR_BYTES[name] * px / bw * 1e3
        exp = slope(scaling[name]) if len(scaling.get(name, [])) > 1 else float("nan")
        lines.append(
            f"| {name} | {ms:.1f} | {k / ms:.1f} | {scaled:.1f} | {'yes' if ms <= scaled else 'no'} | "
            f"{floor:.1f} ms ({FLOOR_BYTES[name]} B/px) | {ms / floor:.1f} | {exp:.2f} |"
        )
    lines += [
        "",
        "`x kornia`: kornia's time over the stage's in the same rounds (higher: faster). `memory floor`: the",
        "bytes the stage must move once at this run's `copy_` bandwidth; the blur and the a-trous filter are",
        "bound by their weights' arithmetic (an exp per tap pair), the temporal modes by their gathers and",
        "traffic. When this shared VM is loaded, kornia (large unfold temporaries) slows down more than the",
        "streaming kernels, which inflates `x kornia`: read it with `ms / floor` and the `lerp_` peer.",
    ]
    lines += ["", "Without a target (same rounds):", "", "| stage | ms | x kornia |", "|---|---:|---:|"]
    for name in EXTRA_STAGES:
        lines.append(f"| {name} | {full[name]:.1f} | {k / full[name]:.1f} |")
    lines += ["", "## Scaling (ms, medians)", ""]
    sizes = sorted({p for pts in scaling.values() for p, _ in pts})
    lines.append("| stage | " + " | ".join(f"{p / 1e6:.2f} MP" for p in sizes) + " |")
    lines.append("|---|" + "---:|" * len(sizes))
    for name, pts in scaling.items():
        by = dict(pts)
        lines.append(f"| {name} | " + " | ".join(f"{by[p]:.1f}" if p in by else "" for p in sizes) + " |")
    if compiles:
        lines += [
            "",
            "## First `torch.compile` call at 1920x1080 (fresh process, empty inductor cache)",
            "",
            "| callable | first call (s) | max relative diff vs eager |",
            "|---|---:|---:|",
        ]
        for row in compiles:
            if "error" in row:
                lines.append(
                    f"| {row['case']} | failed: {row['error'].splitlines()[-1] if row['error'] else '?'} | |"
                )
            else:
                lines.append(f"| {row['case']} | {row['first_call_s']:.1f} | {row['max_rel_diff']:.1e} |")
    return "\n".join(lines) + "\n"


@app.command()
def main(
    quick: bool = typer.Option(False, help="Fewer rounds and sizes, no compile timings."),
    compile_case_name: str = typer.Option("", "--compile-case", help="Internal: time one compile case."),
    height: int = 1080,
    width: int = 1920,
    compile_timeout: int = typer.Option(300, help="Seconds a compile case may take."),
) -> None:
    torch.set_num_threads(2)
    if compile_case_name:
        print(json.dumps(compile_case(compile_case_name, height, width)))
        return
    repeats = 3 if quick else 5
    full = measure(1080, 1920, repeats)
    print(full, flush=True)
    scaling: dict[str, list] = {name: [] for name in TARGETS_MS}
    for H_, W_ in SIZES[1:4] if quick else SIZES:
        # Below 1080p a stage takes 0.1-25 ms, where this VM's jitter is largest: the full rounds there.
        small = H_ * W_ < 1080 * 1920
        res = full if (H_, W_) == (1080, 1920) else measure(H_, W_, repeats if small else max(2, repeats - 2))
        for name in TARGETS_MS:
            scaling[name].append((H_ * W_, res[name]))
        print((H_, W_), {k: round(v, 1) for k, v in res.items()}, flush=True)
    compiles = [] if quick else run_compiles(1080, 1920, compile_timeout)
    text = report(full, scaling, compiles, "--quick" if quick else "")
    out = write_result(RESULTS / "pipeline_cpu.md", text)
    print(out.read_text())


if __name__ == "__main__":
    app()
