"""Time against pixel count and kernel size, with least-squares and log-log fits."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import torch
from torch import Tensor

from ..benchtools import median_ms
from ..bilateral import bilateral_blur
from ..temporal import TemporalAccumulation
from .blur import BUILT_STRATEGIES, BlurCase
from .inputs import gbuffer, temporal_inputs
from .measure import say
from .options import StudyOptions


def linear_fit(xs: Sequence[float], ys: Sequence[float]) -> dict:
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
        xs, _, _, motion = temporal_inputs(H, W, 1)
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
                say(f"  scaling {name:10s} {W}x{H}: {med:8.1f} ms")
    return rows


def scaling_fits(scaling: list[dict], blur: list[dict]) -> dict:
    fits = {"pixels": {}, "kernel": {}}
    for name in dict.fromkeys(r["config"] for r in scaling):
        pts = [(r["pixels"], r["median_ms"]) for r in scaling if r["config"] == name]
        if len(pts) >= 2:
            fits["pixels"][name] = linear_fit([p for p, _ in pts], [t for _, t in pts])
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
            fit = linear_fit([k * k for k, _ in pts], [t for _, t in pts])
            fit["points"] = pts
            fits["kernel"][label] = fit
    return fits
