"""The accuracy-vs-time study (issue 6): what each setting costs in time and memory, and what it buys.

Run it with ``torch-ssgi bench [--quick] [--out DIR]`` or ``python benchmarks/accuracy_vs_time.py``. It sweeps
the knobs of the blur (kernel size, strategy, dtype, backend, repeated passes) and of temporal accumulation
(mode, blend factor), and for each setting measures, on the same inputs and in the same run:

* time: median of >= 5 runs after a warm-up, at 512x512 and 1920x1080 (``torch.compile`` time separately);
* peak extra memory: torch CPU allocations during one call (benchmarks' ``peak_extra_bytes``);
* error against a float64 run of the exact formula on the same inputs (max abs, relative L2);
* quality against the ground truth of the built-in scenes: PSNR, SSIM (``kornia.metrics``, on the display
  transform of :mod:`torch_ssgi.scenes.metrics`) and temporal flicker;
* floors: bytes moved per pixel over this machine's measured copy bandwidth, and operations per pixel over
  its measured matmul throughput; each timing is also printed as a multiple of both floors.

Peers run beside them: ``kornia.filters.joint_bilateral_blur`` (guided by depth and normal) and OpenCV's
``cv2.ximgproc.jointBilateralFilter`` (guided by depth; skipped with a note if ``cv2.ximgproc`` is missing).
Scaling: time against pixel count (256x256 to 3840x2160, fitted ``t = a + b * pixels``) and kernel size.

The core is here, in the package, so that an installed ``torch-ssgi bench`` can run it; the timing and
machine helpers are :mod:`torch_ssgi.benchtools`, shared with ``benchmarks/``. Outputs:
``accuracy_vs_time.md`` (tables), ``accuracy_vs_time.json`` (every row) and three PNG plots (matplotlib,
Agg) in the output folder; ``--quick`` writes ``*_quick.*`` names so that it never overwrites the
committed full-run figures.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor

from .benchtools import machine_header, median_ms, peak_extra_bytes
from .bilateral import bilateral_blur
from .scenes import BUILTIN_SCENES, builtin_scene, simulate
from .scenes.metrics import SequenceMetrics
from .temporal import TemporalAccumulation

__all__ = [
    "StudyOptions",
    "quick_options",
    "full_options",
    "smoke_options",
    "run_study",
    "render",
    "default_out_dir",
    "TEMPORAL_MODES",
]

_CHECKOUT = Path(__file__).resolve().parents[1]
DTYPES = {"float32": torch.float32, "float16": torch.float16, "bfloat16": torch.bfloat16}
SIGMA_SPATIAL, SIGMA_DEPTH, SIGMA_NORMAL = 2.0, 0.1, 16.0
#: Temporal modes: None is the seed blend (no motion passed); dicts are the moving mode's options.
TEMPORAL_MODES: dict[str, dict | None] = {
    "seed": None,
    "reprojection": {"history_length": False, "clamp": False},
    "+ history length": {"history_length": True, "clamp": False},
    "+ clamping": {"history_length": True, "clamp": True},
}
#: Depth given to the peers where the G-buffer has none (sky: +inf / NaN): far, finite, so they get no weight.
PEER_FAR_DEPTH = 1e4


# ----------------------------------------------------------------------------------------------- options


@dataclass
class StudyOptions:
    """What one run of the study measures. ``full_options()`` / ``quick_options()`` / ``smoke_options()``."""

    label: str = "full"
    sizes: tuple[tuple[int, int], ...] = ((512, 512), (1080, 1920))  # (H, W)
    kernels: tuple[int, ...] = (3, 5, 7, 9)
    strategies: tuple[str, ...] = ("fused", "unfold", "compiled", "native")
    compiled_kernels: tuple[int, ...] = (3, 5, 7, 9)
    dtypes: tuple[str, ...] = ("float16", "bfloat16")  # besides float32, at kernel 5
    dtype_strategies: tuple[str, ...] = ("fused", "unfold", "compiled", "native")
    passes: tuple[tuple[int, int], ...] = ((3, 2), (3, 3), (5, 2), (5, 3))  # (kernel, passes)
    # a-trous (torch_ssgi.atrous): (kernel, passes = steps 1, 2, 4 .., sigma_luminance or None = seed weights)
    atrous: tuple[tuple[int, int, float | None], ...] = (
        (3, 3, None),
        (5, 3, None),
        (5, 2, 4.0),
        (5, 3, 4.0),
        (3, 4, 6.0),  # the quality preset's filter (pipeline.PRESETS["quality"])
    )
    peer_kernels: tuple[int, ...] = (3, 5, 7, 9)
    wgpu: bool = True
    wgpu_kernels: tuple[int, ...] = (3, 5, 7, 9)
    temporal_modes: tuple[str, ...] = tuple(TEMPORAL_MODES)
    blends: tuple[float, ...] = (0.05, 0.1, 0.2)
    temporal_dtypes: tuple[str, ...] = ("float16", "bfloat16")  # full moving mode, blend 0.1
    temporal_frames: int = 3  # frames of the float64-vs-dtype error sequence
    scenes: tuple[str, ...] = tuple(BUILTIN_SCENES)
    scene_frames: int | None = None  # None: the scene's own
    scene_size: tuple[int, int] | None = None  # (W, H) override; None: the scene's own
    scaling_sizes: tuple[tuple[int, int], ...] = (
        (256, 256),
        (512, 512),
        (720, 1280),
        (1080, 1920),
        (1440, 2560),
        (2160, 3840),
    )
    scaling_cases: tuple[str, ...] = ("fused", "compiled", "native", "kornia", "temporal")
    repeats: int = 5  # timed runs per number at <= 1 Mpixel (>= 5 at larger sizes)
    large_repeats: int = 5
    warmup: int = 1
    memory: bool = True
    plots: bool = True
    floors_mib: int = 256  # size of the bandwidth measurement's buffer
    matmul_n: int = 2048  # size of the throughput measurement's square matmul


def full_options() -> StudyOptions:
    return StudyOptions()


def quick_options() -> StudyOptions:
    """A ~2-minute subset: 512x512 only, fewer kernels, float32 peers at kernel 5, 4 scene frames."""
    return StudyOptions(
        label="quick",
        sizes=((512, 512),),
        kernels=(3, 5, 9),
        compiled_kernels=(5,),
        dtype_strategies=("fused",),
        passes=((5, 2),),
        atrous=((3, 3, None), (5, 2, 4.0), (3, 4, 6.0)),
        peer_kernels=(5,),
        wgpu_kernels=(5,),
        blends=(0.1,),
        temporal_dtypes=("float16",),
        scene_frames=4,
        scaling_sizes=((256, 256), (512, 512), (720, 1280), (1080, 1920)),
        scaling_cases=("fused", "temporal"),
        repeats=5,
        large_repeats=5,
        floors_mib=128,
    )


def smoke_options() -> StudyOptions:
    """The smallest configuration (tests): tiny images, one timed run, no torch.compile."""
    return StudyOptions(
        label="smoke",
        sizes=((40, 48),),
        kernels=(3, 5),
        strategies=("fused", "unfold", "native"),
        compiled_kernels=(),
        dtype_strategies=("fused",),
        passes=((3, 2),),
        atrous=((3, 3, None), (3, 2, 4.0)),
        peer_kernels=(5,),
        wgpu_kernels=(5,),
        blends=(0.1,),
        temporal_dtypes=("float16",),
        temporal_frames=2,
        scenes=("moving-camera", "hard-cases"),
        scene_frames=2,
        scene_size=(64, 48),
        scaling_sizes=((24, 32), (48, 64)),
        scaling_cases=("fused", "temporal"),
        repeats=1,
        large_repeats=1,
        warmup=0,
        floors_mib=8,
        matmul_n=256,
    )


def default_out_dir() -> Path:
    """``benchmarks/results`` of the source checkout when there is one, else ``./bench_out``."""
    results = _CHECKOUT / "benchmarks" / "results"
    return results if results.parent.is_dir() else Path("bench_out")


# ------------------------------------------------------------------------------------------------ inputs


def gbuffer(H: int, W: int, seed: int = 0) -> tuple[Tensor, Tensor, Tensor]:
    """Synthetic float32 G-buffer with a depth step and jitter (the blur benchmark's inputs)."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(1, 3, H, W, generator=g)
    xs = torch.arange(W).view(1, 1, 1, W).float()
    d = 1.0 + 0.5 * (xs > W / 2) + 0.02 * torch.rand(1, 1, H, W, generator=g)
    n = F.normalize(
        torch.randn(1, 3, H, W, generator=g) * 0.1 + torch.tensor([0, 0, 1.0]).view(1, 3, 1, 1), dim=1
    )
    return x, d, n


def _peer_guides(d: Tensor, n: Tensor) -> tuple[Tensor, Tensor]:
    """The peers have no 'no geometry' policy: non-finite depth becomes far, non-finite normals zero."""
    d = torch.nan_to_num(d, nan=PEER_FAR_DEPTH, posinf=PEER_FAR_DEPTH, neginf=PEER_FAR_DEPTH)
    return d, torch.nan_to_num(n, nan=0.0, posinf=0.0, neginf=0.0)


def _ximgproc():
    try:
        import cv2

        return cv2 if hasattr(cv2, "ximgproc") else None
    except ImportError:
        return None


# ------------------------------------------------------------------------------------------- blur cases


def blur_ops_per_pixel(k: int, channels: int = 3) -> int:
    """Arithmetic operations per output pixel of the formula, counted at the minimum an implementation needs:
    each symmetric pair weight once (|dd|, scale, exp, 3-term dot, max, 4 squarings for ^16, 2 products,
    spatial factor: 17), every tap accumulated (C multiply-adds + the weight sum: 2C + 1), one divide per
    channel. ``exp`` counts as one operation, so the floor is optimistic (a true lower bound)."""
    return 17 * (k * k - 1) // 2 + (2 * channels + 1) * k * k + channels + 1


#: Strategies whose first call in a process compiles a graph or builds (or loads) a kernel, and whose rows
#: repeat the quality of the fused row of the same formula.
BUILT_STRATEGIES = ("compiled", "native")


@dataclass
class BlurCase:
    """One blur setting: how to prepare its inputs, call it, and its float64 reference."""

    name: str
    group: str  # kernel | strategy | dtype | backend | passes | peer
    kernel: int = 5
    strategy: str = "fused"
    dtype: str = "float32"
    backend: str = "torch"  # torch | wgpu | kornia | opencv
    passes: int = 1
    extra: dict = field(default_factory=dict)

    @property
    def compiled(self) -> bool:
        return self.backend == "torch" and self.strategy == "compiled"

    @property
    def builds(self) -> bool:
        """Its first call in a process compiles a graph or builds (or loads) the native kernel."""
        return self.backend == "torch" and self.strategy in BUILT_STRATEGIES

    def bytes_per_pixel(self, C: int = 3) -> int:
        item = torch.finfo(DTYPES.get(self.dtype, torch.float32)).bits // 8
        if self.backend == "opencv":
            per_pass = (C + 1 + C) * 4  # radiance, depth guide, output
        elif self.backend == "kornia":
            per_pass = (C + 4 + C) * item
        else:
            per_pass = (C + 1 + 3 + C) * item  # radiance, depth, normal in; radiance out
            if self.backend == "atrous" and self.extra.get("luminance") is not None:
                per_pass += 2 * 4  # float32 variance in and out
        return per_pass * self.passes

    def ops_per_pixel(self, C: int = 3) -> int:
        k = self.kernel
        if self.backend == "kornia":  # per tap: 4-channel L1 distance (11), 2 exps, 2 products, C+1 FMAs
            return (11 + 4 + 2 * (C + 1)) * k * k + C
        if self.backend == "opencv":  # per tap: 1-channel distance, table lookup exp, product, C+1 FMAs
            return (5 + 2 * (C + 1)) * k * k + C
        if self.backend == "atrous":
            if self.extra.get("luminance") is None:  # the seed's weight: the blur's count per pass
                return blur_ops_per_pixel(k, C) * self.passes
            # Per symmetric pair once: |dd|, 3-term dot, max, 4 squarings, spatial factor, |dl| (15); per
            # tap: dd + dl * inv, exp, times the pair part (3) and the variance propagation (w^2 var: 3).
            taps = k * k - 1
            return (15 * (taps // 2) + 6 * taps + (2 * C + 1) * k * k + C + 1) * self.passes
        return blur_ops_per_pixel(k, C) * self.passes

    def prepare(self, x: Tensor, d: Tensor, n: Tensor):
        if self.backend == "opencv":
            dd, _ = _peer_guides(d, n)
            return (
                x[0].permute(1, 2, 0).contiguous().numpy(),
                dd[0, 0].contiguous().numpy(),
            )
        if self.backend == "kornia":
            dd, nn_ = _peer_guides(d, n)
            dt = DTYPES[self.dtype]
            return x.to(dt), torch.cat([dd, nn_], dim=1).to(dt)
        dt = DTYPES[self.dtype]
        return x.to(dt), d.to(dt), n.to(dt)

    def call(self, prepared, runner=None):
        if self.backend == "opencv":
            cv2 = _ximgproc()
            src, joint = prepared
            out = src
            for _ in range(self.passes):
                out = cv2.ximgproc.jointBilateralFilter(
                    joint, out, self.kernel, SIGMA_DEPTH, SIGMA_SPATIAL, borderType=cv2.BORDER_REPLICATE
                )
            return out
        if self.backend == "kornia":
            import kornia

            x, guide = prepared
            for _ in range(self.passes):
                x = kornia.filters.joint_bilateral_blur(
                    x,
                    guide,
                    self.kernel,
                    SIGMA_DEPTH,
                    (SIGMA_SPATIAL, SIGMA_SPATIAL),
                    border_type="replicate",
                )
            return x
        x, d, n = prepared
        if self.backend == "atrous":
            from .atrous import atrous_filter

            return atrous_filter(
                x,
                d,
                n,
                passes=self.passes,
                kernel_size=self.kernel,
                sigma_spatial=SIGMA_SPATIAL,
                sigma_depth=SIGMA_DEPTH,
                sigma_normal=SIGMA_NORMAL,
                sigma_luminance=self.extra.get("luminance"),
            )
        for _ in range(self.passes):
            if self.backend == "wgpu":
                x = runner(
                    x,
                    d,
                    n,
                    kernel_size=self.kernel,
                    sigma_spatial=SIGMA_SPATIAL,
                    sigma_depth=SIGMA_DEPTH,
                    sigma_normal=SIGMA_NORMAL,
                )
            else:
                x = bilateral_blur(
                    x,
                    d,
                    n,
                    kernel_size=self.kernel,
                    sigma_spatial=SIGMA_SPATIAL,
                    sigma_depth=SIGMA_DEPTH,
                    sigma_normal=SIGMA_NORMAL,
                    strategy=self.strategy,
                )
        return x

    def to_tensor(self, out) -> Tensor:
        if self.backend == "opencv":
            return torch.from_numpy(out).permute(2, 0, 1)[None].to(torch.float64)
        return out.to(torch.float64)

    def reference(self, x: Tensor, d: Tensor, n: Tensor) -> Tensor | None:
        """float64 run of this setting's exact formula on the same (float32) inputs; None for OpenCV,
        which has no float64 path (kornia's reference is kornia's own formula in float64)."""
        if self.backend == "opencv":
            return None
        own = self.backend in ("kornia", "atrous")
        ref = dataclasses.replace(
            self, dtype="float32", backend=self.backend if own else "torch", strategy="fused"
        )
        prepared = tuple(t.to(torch.float64) for t in ref.prepare(x, d, n))
        return ref.call(prepared).to(torch.float64)


def blur_cases(
    opts: StudyOptions, have_wgpu: bool, have_cv2: bool, have_atrous: bool = False
) -> list[BlurCase]:
    cases: list[BlurCase] = []
    for k in opts.kernels:
        for s in opts.strategies:
            if s == "compiled" and k not in opts.compiled_kernels:
                continue
            cases.append(
                BlurCase(f"{s} k{k}", "kernel" if s == "fused" else "strategy", kernel=k, strategy=s)
            )
    for dt in opts.dtypes:
        for s in opts.dtype_strategies:
            if s in opts.strategies:
                cases.append(BlurCase(f"{s} k5 {dt}", "dtype", kernel=5, strategy=s, dtype=dt))
    for k, p in opts.passes:
        cases.append(BlurCase(f"fused k{k} x{p} passes", "passes", kernel=k, passes=p))
    if have_atrous:
        for k, p, lum in opts.atrous:
            name = f"atrous k{k} steps {','.join(str(2**i) for i in range(p))}" + (" svgf" if lum else "")
            cases.append(
                BlurCase(name, "atrous", kernel=k, backend="atrous", passes=p, extra={"luminance": lum})
            )
    if have_wgpu:
        for k in opts.wgpu_kernels:
            cases.append(BlurCase(f"wgpu k{k}", "backend", kernel=k, backend="wgpu"))
    for k in opts.peer_kernels:
        cases.append(BlurCase(f"kornia joint_bilateral k{k}", "peer", kernel=k, backend="kornia"))
        if have_cv2:
            cases.append(BlurCase(f"opencv jointBilateral k{k}", "peer", kernel=k, backend="opencv"))
    return cases


# ---------------------------------------------------------------------------------------------- helpers


def _repeats(opts: StudyOptions, H: int, W: int) -> int:
    return opts.repeats if H * W <= 1 << 20 else opts.large_repeats


def _errors(out: Tensor, ref: Tensor | None) -> tuple[float | None, float | None]:
    if ref is None:
        return None, None
    diff = (out - ref).nan_to_num(nan=math.inf)
    max_abs = float(diff.abs().max())
    rel = float(torch.linalg.vector_norm(diff) / torch.linalg.vector_norm(ref).clamp_min(1e-300))
    return max_abs, rel


_T0 = time.perf_counter()


def _say(msg: str) -> None:
    print(f"[{time.perf_counter() - _T0:6.1f} s] {msg}", file=sys.stderr, flush=True)


def measure_floors(mib: int = 256, repeats: int = 5, m: int = 2048) -> dict:
    """This machine's copy bandwidth (a large torch copy, read + write) and matmul throughput (fp32 FMA)."""
    n = mib * 2**20 // 4
    src, dst = torch.rand(n), torch.empty(n)
    copy_ms = median_ms(lambda: dst.copy_(src), repeats=repeats, warmup=1)[0]
    bandwidth = 2 * n * 4 / (copy_ms / 1e3)  # bytes/s
    a, b = torch.rand(m, m), torch.rand(m, m)
    mm_ms = median_ms(lambda: a @ b, repeats=repeats, warmup=1)[0]
    flops = 2 * m**3 / (mm_ms / 1e3)
    return {
        "copy_mib": mib,
        "copy_ms": copy_ms,
        "bandwidth_gbs": bandwidth / 1e9,
        "matmul_n": m,
        "matmul_ms": mm_ms,
        "gflops": flops / 1e9,
    }


def _floor_cols(row: dict, floors: dict, pixels: int, bpp: float, ops: float) -> None:
    mem_ms = bpp * pixels / (floors["bandwidth_gbs"] * 1e9) * 1e3
    cmp_ms = ops * pixels / (floors["gflops"] * 1e9) * 1e3
    row.update(
        bytes_per_pixel=bpp,
        ops_per_pixel=ops,
        mem_floor_ms=mem_ms,
        compute_floor_ms=cmp_ms,
        x_mem_floor=row["median_ms"] / mem_ms,
        x_compute_floor=row["median_ms"] / cmp_ms,
    )


def _timed(fn: Callable, opts: StudyOptions, H: int, W: int, builds: bool, *, memory: bool = True) -> dict:
    """Median timings; ``builds``: also the first call's overhead (a compile or build) as ``compile_ms``;
    ``memory``: also the peak extra torch memory."""
    t0 = time.perf_counter()
    fn()
    first_ms = (time.perf_counter() - t0) * 1e3
    med, lo, hi = median_ms(fn, repeats=_repeats(opts, H, W), warmup=opts.warmup)
    row = {
        "median_ms": med,
        "min_ms": lo,
        "max_ms": hi,
        "compile_ms": max(0.0, first_ms - med) if builds else None,
    }
    row["peak_mib"] = peak_extra_bytes(fn) / 2**20 if opts.memory and memory else None
    return row


# ----------------------------------------------------------------------------------------------- blur


def run_blur(opts: StudyOptions, cases: list[BlurCase], floors: dict, runner) -> list[dict]:
    rows = []
    for H, W in opts.sizes:
        x, d, n = gbuffer(H, W)
        refs: dict = {}
        for case in cases:
            prepared = case.prepare(x, d, n)
            with torch.inference_mode():

                def fn(case=case, prepared=prepared):
                    return case.call(prepared, runner)

                row = _timed(fn, opts, H, W, case.builds, memory=not case.compiled)
                out = case.to_tensor(fn())
                own = case.backend if case.backend in ("kornia", "atrous") else "torch"
                key = (case.kernel, case.passes, own, case.extra.get("luminance"))
                if key not in refs:
                    refs[key] = case.reference(x, d, n)
                ref = refs[key] if case.backend != "opencv" else None
                row["max_abs_err"], row["rel_l2_err"] = _errors(out, ref)
            row.update(
                section="blur",
                config=case.name,
                group=case.group,
                kernel=case.kernel,
                strategy=case.strategy,
                dtype=case.dtype,
                backend=case.backend,
                passes=case.passes,
                size=f"{W}x{H}",
                pixels=H * W,
            )
            _floor_cols(row, floors, H * W, case.bytes_per_pixel(), case.ops_per_pixel())
            rows.append(row)
            _say(
                f"  blur {case.name:32s} {W}x{H}: {row['median_ms']:8.1f} ms  rel L2 "
                f"{row['rel_l2_err'] if row['rel_l2_err'] is not None else float('nan'):.2e}"
            )
    return rows


# ------------------------------------------------------------------------------------------- temporal


@dataclass
class TemporalCase:
    name: str
    mode: str
    blend: float = 0.1
    dtype: str = "float32"
    backend: str = "torch"  # torch | wgpu

    def module(self, device=None):
        cfg = TEMPORAL_MODES[self.mode]
        if self.backend == "wgpu":
            import torch_ssgi.wgpu as tw

            if cfg is None:
                return tw.TensorTemporalAccumulation(self.blend, device=device)
            return tw.TensorReprojectingTemporalAccumulation(self.blend, device=device, **cfg)
        return TemporalAccumulation(self.blend, **(cfg or {}))

    def step(self, module, x, d, n, motion):
        if TEMPORAL_MODES[self.mode] is None:
            return module(x)
        return module(x, motion=motion, depth=d, normal=n)

    def bytes_per_pixel(self, C: int = 3) -> int:
        item = torch.finfo(DTYPES[self.dtype]).bits // 8
        hist = 4  # float32 history for every input dtype
        if TEMPORAL_MODES[self.mode] is None:
            return C * item * 2 + C * hist  # current in, output out; history in
        cfg = TEMPORAL_MODES[self.mode]
        cur = (C + 2 + 1 + 3) * item  # current, motion, depth, normal
        prev = C * hist + (1 + 3) * 4  # history, previous depth and normals
        length = 8 if cfg["history_length"] else 0  # read + write the history length
        return cur + prev + length + C * item

    def ops_per_pixel(self, C: int = 3) -> int:
        cfg = TEMPORAL_MODES[self.mode]
        if cfg is None:
            return 3 * C  # finite test + lerp (2) per channel
        # bilinear fetch: 4 taps x (relative depth test 4, normal dot + test 6, weight 2, C + 1 FMAs),
        # + coordinates 6
        ops = 4 * (4 + 6 + 2 + 2 * (C + 2)) + 6 + 4 + 3 * C
        if cfg["history_length"]:
            ops += 4
        if cfg["clamp"]:  # YCoCg in/out (3 x 5 each), 3x3 sums of x and x^2, mean/std, clip
            ops += 30 + 9 * C * 3 + 5 * C + 2 * C
        return ops


def temporal_cases(opts: StudyOptions, have_wgpu: bool) -> list[TemporalCase]:
    cases = []
    for mode in opts.temporal_modes:
        for blend in opts.blends:
            cases.append(TemporalCase(f"{mode} b{blend:g}", mode, blend))
    if "+ clamping" in opts.temporal_modes:
        for dt in opts.temporal_dtypes:
            cases.append(TemporalCase(f"+ clamping b0.1 {dt}", "+ clamping", 0.1, dt))
    if have_wgpu:
        for mode in opts.temporal_modes:
            cases.append(TemporalCase(f"wgpu {mode} b0.1", mode, 0.1, backend="wgpu"))
    return cases


def _temporal_inputs(H: int, W: int, frames: int, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    base = torch.rand(1, 3, H, W, generator=g)
    d = 1.0 + torch.rand(1, 1, H, W, generator=g)
    n = F.normalize(
        torch.randn(1, 3, H, W, generator=g) * 0.1 + torch.tensor([0.0, 0, 1]).view(1, 3, 1, 1), dim=1
    )
    motion = 0.5 * torch.randn(1, 2, H, W, generator=g)
    xs = [base + 0.1 * torch.randn(1, 3, H, W, generator=g) for _ in range(frames)]
    return xs, d, n, motion


def run_temporal(opts: StudyOptions, cases: list[TemporalCase], floors: dict, wgpu_device) -> list[dict]:
    rows = []
    for H, W in opts.sizes:
        xs, d, n, motion = _temporal_inputs(H, W, max(2, opts.temporal_frames))
        refs: dict = {}
        for case in cases:
            dt = DTYPES[case.dtype]
            xd, dd, nd, md = (t.to(dt) for t in (xs[0], d, n, motion))
            with torch.inference_mode():
                module = case.module(wgpu_device)
                case.step(module, xd, dd, nd, md)  # seeds the history: timing is of steady-state frames
                row = _timed(lambda m=module, c=case, a=(xd, dd, nd, md): c.step(m, *a), opts, H, W, False)
                # error: the same frame sequence in this setting vs a float64 torch module
                key = (case.mode, case.blend)
                if key not in refs:
                    ref_case = dataclasses.replace(case, dtype="float32", backend="torch")
                    ref_mod = ref_case.module()
                    for x in xs:
                        ref = ref_case.step(ref_mod, *(t.double() for t in (x, d, n, motion)))
                    refs[key] = ref
                module = case.module(wgpu_device)
                for x in xs:
                    out = case.step(module, x.to(dt), dd, nd, md)
                row["max_abs_err"], row["rel_l2_err"] = _errors(out.double(), refs[key])
            row.update(
                section="temporal",
                config=case.name,
                group="temporal",
                mode=case.mode,
                blend=case.blend,
                dtype=case.dtype,
                backend=case.backend,
                size=f"{W}x{H}",
                pixels=H * W,
            )
            _floor_cols(row, floors, H * W, case.bytes_per_pixel(), case.ops_per_pixel())
            rows.append(row)
            _say(
                f"  temporal {case.name:28s} {W}x{H}: {row['median_ms']:8.1f} ms  rel L2 "
                f"{row['rel_l2_err']:.2e}"
            )
    return rows


# -------------------------------------------------------------------------------------------- quality


def load_scenes(opts: StudyOptions) -> dict:
    scenes = {}
    for name in opts.scenes:
        scene = builtin_scene(name)
        changes = {}
        if opts.scene_frames is not None:
            changes["frames"] = min(opts.scene_frames, scene.frames)
        if opts.scene_size is not None:
            changes["width"], changes["height"] = opts.scene_size
        if changes:
            scene = dataclasses.replace(scene, **changes)
        scenes[name] = (scene, simulate(scene))
    return scenes


def _summary(metrics: SequenceMetrics, name: str = "out") -> dict:
    s = metrics.summary()[name]
    return {"psnr": s["psnr"], "ssim": s["ssim"], "flicker": s["flicker"]}


def run_quality(
    opts, scenes, blur: list[BlurCase], temporal: list[TemporalCase], runner, wgpu_device
) -> list[dict]:
    """Mean PSNR / SSIM / flicker per scene. Strategies compute the same formula (the error columns show
    how closely), so only fused / unfold-free settings run here: one row per distinct formula or backend."""
    rows = []
    for scene_name, (_scene, frames) in scenes.items():
        noisy = SequenceMetrics(("out",))
        for f in frames:
            noisy.add(f.clean, {"out": f.noisy}, f.geometry)
        rows.append({"section": "quality", "config": "noisy input", "scene": scene_name, **_summary(noisy)})
        for case in blur:
            if case.backend == "torch" and case.strategy != "fused":
                continue  # same formula and dtype as a fused row: see the error columns
            m = SequenceMetrics(("out",))
            with torch.inference_mode():
                for f in frames:
                    out = case.to_tensor(case.call(case.prepare(f.noisy, f.depth, f.normal), runner)).float()
                    m.add(f.clean, {"out": out}, f.geometry)
            rows.append(
                {
                    "section": "quality",
                    "config": case.name,
                    "kind": "blur",
                    "scene": scene_name,
                    **_summary(m),
                }
            )
        base = BlurCase("fused k5", "kernel")
        blurred = []
        with torch.inference_mode():
            for f in frames:
                blurred.append(base.call(base.prepare(f.noisy, f.depth, f.normal)))
        for case in temporal:
            m = SequenceMetrics(("out",))
            module = case.module(wgpu_device)
            dt = DTYPES[case.dtype]
            with torch.inference_mode():
                for f, b in zip(frames, blurred, strict=True):
                    motion = (
                        f.motion if f.motion is not None else torch.zeros_like(f.depth).expand(-1, 2, -1, -1)
                    )
                    out = case.step(module, b.to(dt), f.depth.to(dt), f.normal.to(dt), motion.to(dt)).float()
                    m.add(f.clean, {"out": out}, f.geometry)
            rows.append(
                {
                    "section": "quality",
                    "config": "fused k5 -> " + case.name,
                    "kind": "temporal",
                    "scene": scene_name,
                    **_summary(m),
                }
            )
        _say(f"  quality {scene_name}: {len(frames)} frames, {len(blur) + len(temporal)} settings")
    return rows


# -------------------------------------------------------------------------------------------- scaling


def _linear_fit(xs: Sequence[float], ys: Sequence[float]) -> dict:
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    b = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sxx if sxx else 0.0
    a = my - b * mx
    ss_tot = sum((y - my) ** 2 for y in ys)
    ss_res = sum((y - (a + b * x)) ** 2 for x, y in zip(xs, ys, strict=True))
    lx, ly = [math.log(x) for x in xs], [math.log(max(y, 1e-9)) for y in ys]
    mlx, mly = sum(lx) / n, sum(ly) / n
    slxx = sum((v - mlx) ** 2 for v in lx)
    slope = sum((u - mlx) * (v - mly) for u, v in zip(lx, ly, strict=True)) / slxx if slxx else 0.0
    return {
        "intercept": a,
        "slope": b,
        "r2": 1 - ss_res / ss_tot if ss_tot else 1.0,
        "loglog_exponent": slope,
    }


def _scaling_fns(x: Tensor, d: Tensor, n: Tensor, current: Tensor, motion: Tensor) -> dict[str, Callable]:
    kcase = BlurCase("kornia", "peer", backend="kornia")
    kprep = kcase.prepare(x, d, n)
    tmod = TemporalAccumulation(0.1)
    return {
        "fused": lambda: bilateral_blur(x, d, n, strategy="fused"),
        "compiled": lambda: bilateral_blur(x, d, n, strategy="compiled"),
        "native": lambda: bilateral_blur(x, d, n, strategy="native"),
        "kornia": lambda: kcase.call(kprep),
        "temporal": lambda: tmod(current, motion=motion, depth=d, normal=n),
    }


def run_scaling(opts: StudyOptions) -> list[dict]:
    rows = []
    for H, W in opts.scaling_sizes:
        x, d, n = gbuffer(H, W)
        xs, _, _, motion = _temporal_inputs(H, W, 1)
        fns = _scaling_fns(x, d, n, xs[0], motion)
        with torch.inference_mode():
            for name in opts.scaling_cases:
                fn = fns[name]
                t0 = time.perf_counter()
                fn()
                first = (time.perf_counter() - t0) * 1e3
                reps = max(opts.large_repeats if H * W > 1 << 20 else opts.repeats, 1)
                med, lo, hi = median_ms(fn, repeats=reps, warmup=opts.warmup)
                rows.append(
                    {
                        "section": "scaling",
                        "config": name,
                        "size": f"{W}x{H}",
                        "pixels": H * W,
                        "median_ms": med,
                        "min_ms": lo,
                        "max_ms": hi,
                        "compile_ms": max(0.0, first - med) if name in BUILT_STRATEGIES else None,
                    }
                )
                _say(f"  scaling {name:10s} {W}x{H}: {med:8.1f} ms")
    return rows


def scaling_fits(scaling: list[dict], blur: list[dict]) -> dict:
    fits = {"pixels": {}, "kernel": {}}
    for name in dict.fromkeys(r["config"] for r in scaling):
        pts = [(r["pixels"], r["median_ms"]) for r in scaling if r["config"] == name]
        if len(pts) >= 2:
            fits["pixels"][name] = _linear_fit([p for p, _ in pts], [t for _, t in pts])
    big = max((r["pixels"] for r in blur), default=0)
    for key in dict.fromkeys((r["backend"], r["strategy"]) for r in blur if r["dtype"] == "float32"):
        pts = sorted(
            {
                r["kernel"]: r["median_ms"]
                for r in blur
                if (r["backend"], r["strategy"]) == key
                and r["pixels"] == big
                and r["passes"] == 1
                and r["dtype"] == "float32"
            }.items()
        )
        if len(pts) >= 2:
            label = key[1] if key[0] == "torch" else key[0]
            fit = _linear_fit([k * k for k, _ in pts], [t for _, t in pts])
            fit["points"] = pts
            fits["kernel"][label] = fit
    return fits


# ---------------------------------------------------------------------------------------------- report


def _f(v, digits=1, sci=False) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if sci:
        return f"{v:.1e}" if v != 0 else "0"
    return f"{v:.{digits}f}"


def pareto(points: list[tuple[float, float, str]]) -> list[tuple[float, float, str]]:
    """The settings no other setting beats on both time and error (lower is better for both)."""
    front, best = [], math.inf
    for t, e, name in sorted(points):
        if e < best:
            front.append((t, e, name))
            best = e
    return front


def quality_rows(results: dict) -> list[dict]:
    """The measured quality rows plus, for each setting of a ``BUILT_STRATEGIES`` strategy, the quality of
    the fused row of the same kernel and dtype (the same formula: the error columns show they agree to
    rounding), marked ``"same_as"``, so that the fastest implementation of a formula stands on the
    PSNR-vs-time plot."""
    rows = list(results["quality"])
    measured = {(r["config"], r["scene"]): r for r in rows}
    for b in results["blur"]:
        if b["backend"] != "torch" or b["strategy"] not in BUILT_STRATEGIES or b["passes"] != 1:
            continue
        fused = b["config"].replace(b["strategy"], "fused", 1)
        for scene in dict.fromkeys(r["scene"] for r in rows):
            src = measured.get((fused, scene))
            if src is not None and (b["config"], scene) not in measured:
                measured[(b["config"], scene)] = {**src, "config": b["config"], "same_as": fused}
                rows.append(measured[(b["config"], scene)])
    return rows


def psnr_front(results: dict, scene: str) -> list[tuple[float, float, str]]:
    """Settings no other beats on both time per frame and mean PSNR on ``scene`` (faster and better)."""
    times = frame_times(results)
    pts = sorted(
        (times[r["config"]], r["psnr"], r["config"])
        for r in quality_rows(results)
        if r["scene"] == scene and r["config"] in times and r["psnr"] is not None
    )
    front, best = [], -math.inf
    for t, p, name in pts:
        if p > best:
            front.append((t, p, name))
            best = p
    return front


def findings(results: dict) -> list[str]:
    """Plain statements the data supports, computed from the rows (the README's recommendations)."""
    out = []
    blur = results["blur"]
    big = max((r["pixels"] for r in blur), default=0)
    at = {(r["config"]): r for r in blur if r["pixels"] == big}
    size = next((r["size"] for r in blur if r["pixels"] == big), "?")
    f32 = at.get("fused k5")
    for dt in ("float16", "bfloat16"):
        r = at.get(f"fused k5 {dt}")
        if f32 and r:
            out.append(
                f"fused k5 {dt} at {size}: {r['median_ms']:.3g} ms vs {f32['median_ms']:.3g} ms float32 "
                f"({r['median_ms'] / f32['median_ms']:.2f}x the time), relative L2 error "
                f"{r['rel_l2_err']:.1e} vs "
                f"{f32['rel_l2_err']:.1e} ({r['rel_l2_err'] / max(f32['rel_l2_err'], 1e-30):.0f}x)"
            )
    for s in ("native", "compiled", "unfold"):
        r = at.get(f"{s} k5")
        if f32 and r:
            extra = f" (+ {r['compile_ms'] / 1e3:.1f} s compile)" if r.get("compile_ms") else ""
            out.append(
                f"{s} k5 at {size}: {r['median_ms']:.3g} ms, {f32['median_ms'] / r['median_ms']:.2f}x the "
                f"speed of fused{extra}"
            )
    for peer in ("kornia joint_bilateral k5", "opencv jointBilateral k5", "wgpu k5"):
        r = at.get(peer)
        if f32 and r:
            out.append(
                f"{peer} at {size}: {r['median_ms']:.3g} ms "
                f"({r['median_ms'] / f32['median_ms']:.2f}x fused k5)"
            )
    temporal = {r["config"]: r for r in results["temporal"] if r["pixels"] == big}
    seed, full = temporal.get("seed b0.1"), temporal.get("+ clamping b0.1")
    if seed and full:
        out.append(
            f"temporal at {size}: seed blend {seed['median_ms']:.3g} ms, full moving mode "
            f"(reprojection + history length + clamping) {full['median_ms']:.3g} ms "
            f"({full['median_ms'] / seed['median_ms']:.3g}x)"
        )
    times = frame_times(results)
    for scene in dict.fromkeys(r["scene"] for r in results["quality"]):
        rows = [r for r in quality_rows(results) if r["scene"] == scene and r["psnr"] is not None]
        best = max(rows, key=lambda r: r["psnr"])
        blur5 = next((r for r in rows if r["config"] == "fused k5"), None)
        noisy = next((r for r in rows if r["config"] == "noisy input"), None)
        text = f"{scene}: best mean PSNR {best['psnr']:.2f} dB with {best['config']}"
        if best["config"] in times:
            text += f" ({times[best['config']]:.3g} ms per frame at {size})"
        if blur5 and noisy:
            text += f"; noisy {noisy['psnr']:.2f} dB, fused k5 alone {blur5['psnr']:.2f} dB"
        out.append(text)
    if f32:
        out.append(
            f"fused k5 at {size} is {f32['x_mem_floor']:.0f}x its memory floor and "
            f"{f32['x_compute_floor']:.0f}x its compute floor"
        )
    return out


def write_markdown(results: dict, path: Path, command: str) -> None:
    floors, fits = results["floors"], results["fits"]
    lines = [
        "# Accuracy vs time: what each setting costs and buys",
        "",
        results.get("header") or machine_header(results.get("extra_header")),
        "",
        f"Command: `{command}` ({results['options']['label']} run, {results['wall_s'] / 60:.1f} min). "
        f"Seed sigmas (spatial {SIGMA_SPATIAL}, depth {SIGMA_DEPTH}, normal {SIGMA_NORMAL}); B = 1, "
        "C = 3. Times: "
        "median (min-max) of >= 5 runs after a warm-up "
        f"({results['options']['repeats']} runs up to 1 Mpixel, {results['options']['large_repeats']} above; "
        "smoke runs use fewer), in ms; compile time of `compiled` separate. Peak extra memory: torch CPU "
        "allocations during one call, output included (not measured for `compiled`, whose buffers inductor "
        "allocates outside the profiler's view; for wgpu only the host side). Error: against a "
        "float64 run of "
        "the exact formula of the same setting on the same inputs (kornia: kornia's own formula in float64; "
        "OpenCV has no float64 path). Inputs for time and error: synthetic G-buffer (depth step, jittered "
        "normals, uniform radiance).",
        "",
    ]
    for note in results.get("notes", []):
        lines.append(f"- note: {note}")
    lines.append(
        "- note: temporal error: 3 frames of the same synthetic sequence (random motion) in the setting vs "
        "a float64 torch module. The moving modes' disocclusion and clamp tests are thresholds, so float32 "
        "and float64 take different branches at a few pixels (34 of 2.07 M at 1920x1080 for reprojection; "
        "median error 6e-7): that, not drift, is the max abs error of ~0.5 there"
    )
    lines += [
        "",
        "## Floors",
        "",
        f"- memory: {floors['copy_mib']} MiB torch copy, {floors['copy_ms']:.1f} ms -> "
        f"**{floors['bandwidth_gbs']:.1f} GB/s** (read + write)",
        f"- compute: {floors['matmul_n']}x{floors['matmul_n']} fp32 matmul, {floors['matmul_ms']:.1f} ms -> "
        f"**{floors['gflops']:.0f} GFLOP/s**",
        "- bytes per pixel: the tensors a setting must read and write once (blur: radiance, depth, "
        "normal in, "
        "radiance out, per pass; temporal: current frame, G-buffer, motion, float32 history in, frame out). "
        "Operations per pixel: arithmetic at the minimum the formula needs (exp counted as one operation, "
        "see `blur_ops_per_pixel`), so both floors are optimistic lower bounds. `x mem` / `x cmp`: the "
        "median time as a multiple of the floor.",
        "",
    ]
    head = (
        "| setting | size | median ms | min-max | compile ms | peak MiB | max abs err | rel L2 err | B/px | "
        "mem floor ms | x mem | ops/px | cmp floor ms | x cmp |"
    )
    sep = "|" + "---|" * 14
    for section, title in (
        ("blur", "Blur settings"),
        ("temporal", "Temporal settings (the temporal pass alone)"),
    ):
        lines += [f"## {title}", "", head, sep]
        for r in results[section]:
            lines.append(
                f"| {r['config']} | {r['size']} | {_f(r['median_ms'])} | "
                f"{_f(r['min_ms'])}-{_f(r['max_ms'])} | "
                f"{_f(r.get('compile_ms'), 0)} | {_f(r.get('peak_mib'))} | "
                f"{_f(r['max_abs_err'], sci=True)} | "
                f"{_f(r['rel_l2_err'], sci=True)} | {r['bytes_per_pixel']:.0f} | "
                f"{_f(r['mem_floor_ms'], 2)} | "
                f"{_f(r['x_mem_floor'], 0)} | {r['ops_per_pixel']:.0f} | {_f(r['compute_floor_ms'], 2)} | "
                f"{_f(r['x_compute_floor'], 0)} |"
            )
        lines.append("")
    # quality
    q = quality_rows(results)
    scenes = list(dict.fromkeys(r["scene"] for r in q))
    big = max((r["pixels"] for r in results["blur"]), default=0)
    big_size = next((r["size"] for r in results["blur"] if r["pixels"] == big), "?")
    times = frame_times(results)
    lines += [
        "## Quality against the ground truth (built-in scenes)",
        "",
        "Mean over the scene's frames of PSNR (dB) / SSIM on the display transform, and flicker "
        "(mean |change "
        "of output - change of truth|, lower is better). Blur rows: the blur alone, frame by frame "
        "(other strategies compute the same formula, as their error columns above show: compiled and "
        "native rows repeat the fused row's quality; unfold, always slower, is left out). Temporal "
        "rows: fused k5 "
        "then the temporal setting; static scenes get zero motion in the moving modes. "
        f"`ms @ {big_size}`: blur + temporal time per frame at that size.",
        "",
        f"| setting | ms @ {big_size} | "
        + " | ".join(f"{s} PSNR | {s} SSIM | {s} flicker" for s in scenes)
        + " |",
        "|---|---|" + "---|---|---|" * len(scenes),
    ]
    for cfg in dict.fromkeys(r["config"] for r in q):
        cells = [cfg, _f(times.get(cfg))]
        for s in scenes:
            r = next((r for r in q if r["config"] == cfg and r["scene"] == s), None)
            cells += (
                [_f(r and r["psnr"], 2), _f(r and r["ssim"], 4), _f(r and r["flicker"], 4)]
                if r
                else ["-"] * 3
            )
        lines.append("| " + " | ".join(cells) + " |")
    # scaling
    sc = results["scaling"]
    sizes = list(dict.fromkeys(r["size"] for r in sc))
    lines += [
        "",
        "## Scaling with pixel count",
        "",
        "Median ms (ns per pixel) at each size; fit `t = a + b * pixels` (least squares), and the "
        "exponent of a "
        "log-log fit (1.0 = linear). Cases: blur k5 fused / compiled / native, kornia k5, temporal full "
        "moving mode.",
        "",
        "| case | " + " | ".join(sizes) + " | a (ms) | b (ns/px) | R^2 | log-log exponent |",
        "|---|" + "---|" * (len(sizes) + 4),
    ]
    for name, fit in fits["pixels"].items():
        cells = [name]
        for s in sizes:
            r = next((r for r in sc if r["config"] == name and r["size"] == s), None)
            cells.append(f"{r['median_ms']:.1f} ({r['median_ms'] * 1e6 / r['pixels']:.0f})" if r else "-")
        cells += [
            f"{fit['intercept']:.2f}",
            f"{fit['slope'] * 1e6:.1f}",
            f"{fit['r2']:.4f}",
            f"{fit['loglog_exponent']:.2f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        f"## Scaling with kernel size ({big_size}, float32)",
        "",
        "Fit `t = a + b * k^2`.",
        "",
        "| path | ms per kernel size | a (ms) | b (ms per tap) | R^2 |",
        "|---|---|---|---|---|",
    ]
    for name, fit in fits["kernel"].items():
        pts = ", ".join(f"k{k}: {t:.0f}" for k, t in fit["points"])
        lines.append(f"| {name} | {pts} | {fit['intercept']:.1f} | {fit['slope']:.2f} | {fit['r2']:.4f} |")
    lines += ["", "## Findings (computed from the rows above)", ""]
    lines += [f"- {s}" for s in findings(results)]
    front = pareto(
        [
            (r["median_ms"], max(r["rel_l2_err"], 1e-12), r["config"])
            for r in results["blur"]
            if r["pixels"] == big and r["rel_l2_err"] is not None
        ]
    )
    lines.append(
        f"- Pareto front of error vs time ({big_size}, every blur setting against its own formula): "
        + ", ".join(f"{n} ({t:.3g} ms, {e:.1e})" for t, e, n in front)
    )
    for scene in dict.fromkeys(r["scene"] for r in q):
        qfront = psnr_front(results, scene)
        lines.append(
            f"- Pareto front of PSNR vs time, {scene} ({big_size} time per frame): "
            + ", ".join(f"{n} ({t:.3g} ms, {p:.2f} dB)" for t, p, n in qfront)
        )
    if results.get("plots"):
        lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in results["plots"]]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def frame_times(results: dict) -> dict:
    """Time per frame at the largest timed size for each quality row's setting (blur + temporal)."""
    big = max((r["pixels"] for r in results["blur"]), default=0)
    blur = {r["config"]: r["median_ms"] for r in results["blur"] if r["pixels"] == big}
    temporal = {r["config"]: r["median_ms"] for r in results["temporal"] if r["pixels"] == big}
    out = dict(blur)
    for name, t in temporal.items():
        if "fused k5" in blur:
            out["fused k5 -> " + name] = blur["fused k5"] + t
    return out


# ------------------------------------------------------------------------------------------------ plots


GROUP_STYLE = {
    "kernel": ("tab:blue", "o"),
    "strategy": ("tab:orange", "s"),
    "dtype": ("tab:red", "v"),
    "passes": ("tab:purple", "D"),
    "backend": ("tab:green", "^"),
    "peer": ("tab:gray", "X"),
    "atrous": ("tab:olive", "*"),
    "temporal": ("tab:brown", "P"),
}


def write_plots(results: dict, out: Path, suffix: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    blur = results["blur"]
    sizes = list(dict.fromkeys(r["size"] for r in blur))
    # 1. error vs time, Pareto front
    fig, axes = plt.subplots(1, len(sizes), figsize=(7.5 * len(sizes), 6), squeeze=False)
    for ax, size in zip(axes[0], sizes, strict=True):
        rows = [r for r in blur if r["size"] == size and r["rel_l2_err"] is not None]
        for group, (color, marker) in GROUP_STYLE.items():
            pts = [r for r in rows if r["group"] == group]
            if pts:
                ax.scatter(
                    [r["median_ms"] for r in pts],
                    [max(r["rel_l2_err"], 1e-12) for r in pts],
                    c=color,
                    marker=marker,
                    s=45,
                    label=group,
                    alpha=0.85,
                )
        front = pareto([(r["median_ms"], max(r["rel_l2_err"], 1e-12), r["config"]) for r in rows])
        ax.plot(
            [t for t, _, _ in front],
            [e for _, e, _ in front],
            "k--o",
            lw=1,
            ms=13,
            mfc="none",
            label="Pareto front",
        )
        for t, e, name in front:
            ax.annotate(name, (t, e), textcoords="offset points", xytext=(5, 4), fontsize=8)
        for r in rows:
            on_front = any(name == r["config"] for _, _, name in front)
            if r["group"] in ("dtype", "backend", "peer", "atrous") and r["kernel"] == 5 and not on_front:
                ax.annotate(
                    r["config"],
                    (r["median_ms"], max(r["rel_l2_err"], 1e-12)),
                    textcoords="offset points",
                    xytext=(5, -10),
                    fontsize=7,
                    color="dimgray",
                )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("median time per frame (ms, log)")
        ax.set_ylabel("relative L2 error vs float64 of the same formula (log)")
        ax.set_title(f"blur: error vs time, {size}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    name = f"accuracy_vs_time_error{suffix}.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    names.append(name)
    # 2. PSNR vs time per scene
    q = quality_rows(results)
    times = frame_times(results)
    scenes = list(dict.fromkeys(r["scene"] for r in q))
    fig, axes = plt.subplots(1, len(scenes), figsize=(7 * len(scenes), 6.5), squeeze=False)
    group_of = {r["config"]: r["group"] for r in blur}
    mode_of = {"fused k5 -> " + r["config"]: r for r in results["temporal"]}
    for ax, scene in zip(axes[0], scenes, strict=True):
        rows = [r for r in q if r["scene"] == scene and r["config"] in times and r["psnr"] is not None]
        for group, (color, marker) in GROUP_STYLE.items():
            pts = [r for r in rows if group_of.get(r["config"]) == group]
            if pts:
                ax.scatter(
                    [times[r["config"]] for r in pts],
                    [r["psnr"] for r in pts],
                    c=color,
                    marker=marker,
                    s=45,
                    label=group,
                    alpha=0.85,
                )
            on_front = {name for _, _, name in psnr_front(results, scene)}
            for r in pts:
                front_pt = r["config"] in on_front
                ax.annotate(
                    r["config"],
                    (times[r["config"]], r["psnr"]),
                    textcoords="offset points",
                    xytext=(4, 3),
                    fontsize=7 if front_pt else 5.5,
                    color="black" if front_pt else "dimgray",
                )
        # temporal settings (after fused k5): colour = mode, size = blend factor, hollow = wgpu, no text
        for i, mode in enumerate(TEMPORAL_MODES):
            for backend, face in (("torch", None), ("wgpu", "none")):
                pts = [
                    r
                    for r in rows
                    if r["config"] in mode_of
                    and mode_of[r["config"]]["mode"] == mode
                    and mode_of[r["config"]]["backend"] == backend
                ]
                if not pts:
                    continue
                color = ("tab:cyan", "navy", "magenta", "black")[i % 4]
                ax.scatter(
                    [times[r["config"]] for r in pts],
                    [r["psnr"] for r in pts],
                    marker="P",
                    s=[40 + 400 * mode_of[r["config"]]["blend"] for r in pts],
                    alpha=0.8,
                    facecolors=face or color,
                    edgecolors=color,
                    label=f"k5 -> {mode.lstrip('+ ')}" + (" (wgpu)" if backend == "wgpu" else ""),
                )
        qfront = psnr_front(results, scene)
        ax.step(
            [t for t, _, _ in qfront],
            [p for _, p, _ in qfront],
            "k--",
            where="post",
            lw=1,
            label="Pareto front",
        )
        ax.scatter(
            [t for t, _, _ in qfront], [p for _, p, _ in qfront], s=170, facecolors="none", edgecolors="k"
        )
        noisy = next((r["psnr"] for r in q if r["scene"] == scene and r["config"] == "noisy input"), None)
        if noisy is not None:
            ax.axhline(noisy, color="k", ls=":", lw=1, label="noisy input")
        ax.set_xscale("log")
        ax.set_xlabel(f"time per frame at {sizes[-1]} (ms, log)")
        ax.set_ylabel("mean PSNR vs ground truth (dB)")
        ax.set_title(f"scene {scene} (temporal: marker size = blend factor)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6.5, loc="lower right", ncol=2)
    fig.tight_layout()
    name = f"accuracy_vs_time_psnr{suffix}.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    names.append(name)
    # 3. scaling
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5.5))
    sc, fits = results["scaling"], results["fits"]
    for i, (case, fit) in enumerate(fits["pixels"].items()):
        color = f"C{i}"
        pts = [(r["pixels"], r["median_ms"]) for r in sc if r["config"] == case]
        ax1.plot(
            [p / 1e6 for p, _ in pts],
            [t for _, t in pts],
            "o",
            color=color,
            label=f"{case}: fit {fit['slope'] * 1e6:.0f} ns/px, log-log exp. {fit['loglog_exponent']:.2f}",
        )
        ref_p, ref_t = min(pts, key=lambda pt: abs(pt[0] - 1920 * 1080))
        xs = [pts[0][0], pts[-1][0]]
        ax1.plot([p / 1e6 for p in xs], [ref_t * p / ref_p for p in xs], ":", color=color, lw=1)
    ax1.set_xscale("log")
    ax1.set_yscale("log")
    ax1.set_xlabel("megapixels (log)")
    ax1.set_ylabel("median ms (log)")
    ax1.set_title("time vs pixel count (dotted: proportional to pixels, through 1920x1080)")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8)
    for i, (case, fit) in enumerate(fits["kernel"].items()):
        ks = [k for k, _ in fit["points"]]
        ax2.plot(
            ks,
            [t for _, t in fit["points"]],
            "o",
            color=f"C{i}",
            label=f"{case}: {fit['slope']:.1f} ms per tap (R^2 {fit['r2']:.3f})",
        )
        ax2.plot(ks, [fit["intercept"] + fit["slope"] * k * k for k in ks], "-", color=f"C{i}", lw=1)
    ax2.set_yscale("log")
    ax2.set_xticks(sorted({k for f in fits["kernel"].values() for k, _ in f["points"]}))
    ax2.set_xlabel("kernel size k")
    ax2.set_ylabel(f"median ms at {sizes[-1]} (log)")
    ax2.set_title("time vs kernel size (lines: fit t = a + b*k^2)")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    name = f"accuracy_vs_time_scaling{suffix}.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    names.append(name)
    return names


# ------------------------------------------------------------------------------------------------- run


#: Recompiles allowed per compiled function in this study (torch's default is 8).
RECOMPILE_LIMIT = 64


def _raise_recompile_limit(notes: list[str]) -> None:
    """The study compiles the blur for every (size, kernel, dtype): more than dynamo's default of 8
    variants per function, after which torch silently falls back to eager (seconds per 1080p call)."""
    try:
        import torch._dynamo.config as dynamo_config
    except ImportError:  # pragma: no cover
        return
    for name in ("recompile_limit", "cache_size_limit"):
        if getattr(dynamo_config, name, RECOMPILE_LIMIT) < RECOMPILE_LIMIT:
            setattr(dynamo_config, name, RECOMPILE_LIMIT)
    notes.append(
        f"torch._dynamo recompile limit raised to {RECOMPILE_LIMIT} for this study: with the default 8, the "
        "`compiled` strategy falls back to eager (seconds per call) after 8 (size, kernel, dtype) variants"
    )


def _have_atrous() -> bool:
    try:
        from .atrous import atrous_filter  # noqa: F401 - issue 7's filter, built beside this study
    except ImportError:
        return False
    return True


def _wgpu_runner(opts: StudyOptions, notes: list[str]):
    if not opts.wgpu:
        return None, None, None
    try:
        import torch_ssgi.wgpu as tw

        if not tw.has_adapter():
            notes.append("wgpu: no adapter on this machine; the wgpu backend was skipped")
            return None, None, None
        device = tw.get_device()
        info = device.adapter_info
        return tw.TensorBilateralBlur(device), device, f"{info.get('device')} ({info.get('backend_type')})"
    except ImportError:
        notes.append("wgpu: the wgpu package is not installed; the wgpu backend was skipped")
        return None, None, None


def render(json_path: Path, out_dir: Path | None = None) -> list[Path]:
    """Rewrites the markdown and the plots of a finished run from its ``.json`` (no measuring)."""
    json_path = Path(json_path)
    results = json.loads(json_path.read_text(encoding="utf-8"))
    out = Path(out_dir) if out_dir is not None else json_path.parent
    out.mkdir(parents=True, exist_ok=True)
    label = results["options"]["label"]
    suffix = "" if label == "full" else f"_{label}"
    results["plots"] = []
    if results["options"].get("plots", True):
        try:
            results["plots"] = write_plots(results, out, suffix)
        except ImportError:
            _say("note: plots skipped: matplotlib is not installed (pip install 'torch-ssgi[bench]')")
    md = out / f"accuracy_vs_time{suffix}.md"
    write_markdown(results, md, results.get("command") or "torch-ssgi bench")
    return [md] + [out / p for p in results["plots"]]


def run_study(
    opts: StudyOptions | None = None, out_dir: Path | None = None, command: str | None = None
) -> dict:
    """Runs the study; writes ``accuracy_vs_time{suffix}.md/.json`` and the PNGs into ``out_dir``.

    Returns the results dict (``floors``, ``blur``, ``temporal``, ``quality``, ``scaling``, ``fits``,
    ``files``).
    """
    opts = opts or full_options()
    out = Path(out_dir) if out_dir is not None else default_out_dir()
    out.mkdir(parents=True, exist_ok=True)
    suffix = "" if opts.label == "full" else f"_{opts.label}"
    start = time.perf_counter()
    notes: list[str] = []
    cv2 = _ximgproc()
    if cv2 is None:
        notes.append(
            "OpenCV peer skipped: cv2.ximgproc is missing (pip install opencv-contrib-python-headless)"
        )
        _say("note: " + notes[-1])
    else:
        cv2.setNumThreads(torch.get_num_threads())
    runner, wgpu_device, adapter = _wgpu_runner(opts, notes)
    have_atrous = _have_atrous()
    if not have_atrous:
        notes.append(
            "a-trous: torch_ssgi.atrous (issue 7) is not importable here; the wide-kernel knob is "
            "repeated passes only"
        )
    notes.append(
        "peers: non-finite depth (sky) is given as far depth 1e4 and non-finite normals as 0, since "
        "they have no 'no geometry' policy; radiance is passed as is"
    )
    _raise_recompile_limit(notes)
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    extra = {}
    if cv2 is not None:
        extra["opencv"] = cv2.__version__
    if adapter:
        import wgpu

        extra["wgpu"] = f"wgpu-py {wgpu.__version__}, adapter {adapter}"
    _say(f"accuracy-vs-time study ({opts.label}): floors")
    floors = measure_floors(opts.floors_mib, m=opts.matmul_n)
    _say(f"  bandwidth {floors['bandwidth_gbs']:.1f} GB/s, matmul {floors['gflops']:.0f} GFLOP/s")
    bcases = blur_cases(opts, runner is not None, cv2 is not None, have_atrous)
    tcases = temporal_cases(opts, wgpu_device is not None)
    _say("blur")
    blur = run_blur(opts, bcases, floors, runner)
    _say("temporal")
    temporal = run_temporal(opts, tcases, floors, wgpu_device)
    _say("quality")
    scenes = load_scenes(opts)
    quality = run_quality(opts, scenes, bcases, tcases, runner, wgpu_device)
    _say("scaling")
    scaling = run_scaling(opts)
    results = {
        "options": dataclasses.asdict(opts),
        "floors": floors,
        "blur": blur,
        "temporal": temporal,
        "quality": quality,
        "scaling": scaling,
        "fits": scaling_fits(scaling, blur),
        "notes": notes,
        "extra_header": extra,
    }
    results["plots"] = []
    if opts.plots:
        try:
            results["plots"] = write_plots(results, out, suffix)
        except ImportError:
            notes.append("plots skipped: matplotlib is not installed (pip install 'torch-ssgi[bench]')")
            _say("note: " + notes[-1])
    results["wall_s"] = time.perf_counter() - start
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    extra["load average (1 min)"] = (
        f"{load0:.2f} at the start, {load1:.2f} at the end (on {os.cpu_count()} CPUs; above the CPU "
        "count other processes shared the machine and times are inflated)"
    )
    results["header"] = machine_header(extra)
    md = out / f"accuracy_vs_time{suffix}.md"
    js = out / f"accuracy_vs_time{suffix}.json"
    flag = "" if opts.label == "full" else f" --{opts.label}"
    results["command"] = command or f"torch-ssgi bench{flag}"
    write_markdown(results, md, results["command"])
    js.write_text(json.dumps(results, indent=1, default=str) + "\n", encoding="utf-8")
    results["files"] = [md, js] + [out / p for p in results["plots"]]
    _say(f"wrote {', '.join(str(p) for p in results['files'])} ({results['wall_s'] / 60:.1f} min)")
    return results
