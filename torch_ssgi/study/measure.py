"""Timing, memory, error against a reference, and this machine's floors (bandwidth, matmul throughput)."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

import torch
from torch import Tensor

from ..benchtools import median_ms, peak_extra_bytes
from .options import StudyOptions


def repeats_for(opts: StudyOptions, H: int, W: int) -> int:
    return opts.repeats if H * W <= 1 << 20 else opts.large_repeats


def errors(out: Tensor, ref: Tensor | None) -> tuple[float | None, float | None]:
    if ref is None:
        return None, None
    diff = (out - ref).nan_to_num(nan=math.inf)
    max_abs = float(diff.abs().max())
    rel = float(torch.linalg.vector_norm(diff) / torch.linalg.vector_norm(ref).clamp_min(1e-300))
    return max_abs, rel


_T0 = time.perf_counter()


def say(msg: str) -> None:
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


def floor_cols(row: dict, floors: dict, pixels: int, bpp: float, ops: float) -> None:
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


def timed_row(fn: Callable, opts: StudyOptions, H: int, W: int, builds: bool, *, memory: bool = True) -> dict:
    """Median timings; ``builds``: also the first call's overhead (a compile or build) as ``compile_ms``;
    ``memory``: also the peak extra torch memory."""
    t0 = time.perf_counter()
    fn()
    first_ms = (time.perf_counter() - t0) * 1e3
    med, lo, hi = median_ms(fn, repeats=repeats_for(opts, H, W), warmup=opts.warmup)
    row = {
        "median_ms": med,
        "min_ms": lo,
        "max_ms": hi,
        "compile_ms": max(0.0, first_ms - med) if builds else None,
    }
    row["peak_mib"] = peak_extra_bytes(fn) / 2**20 if opts.memory and memory else None
    return row


def finish_row(row: dict, section: str, case, H: int, W: int, floors: dict | None, **fields) -> dict:
    """Completes a timed ``row`` of ``case`` (a setting with ``name``; with ``floors`` also
    ``bytes_per_pixel`` and ``ops_per_pixel``): its section, name, size and ``fields``, the floor columns;
    prints one line."""
    row.update(section=section, config=case.name, size=f"{W}x{H}", pixels=H * W, **fields)
    if floors is not None:
        floor_cols(row, floors, H * W, case.bytes_per_pixel(), case.ops_per_pixel())
    err = row.get("rel_l2_err")
    say(
        f"  {section} {case.name:32s} {W}x{H}: {row['median_ms']:8.1f} ms"
        + (f"  rel L2 {err:.2e}" if err else "")
    )
    return row
