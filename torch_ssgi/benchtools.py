"""Benchmark helpers shared by ``benchmarks/`` and :mod:`torch_ssgi.study`: machine description, median and
interleaved timing, peak extra memory (torch allocations)."""

from __future__ import annotations

import datetime as _dt
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_header(extra: dict[str, str] | None = None) -> str:
    """Markdown lines naming the machine, the versions and the date of a run."""
    import kornia
    import numpy

    from . import __version__

    rows = {
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.system()} {platform.machine()}, {cpu_name()}, {os.cpu_count()} logical CPUs",
        "torch threads": str(torch.get_num_threads()),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "kornia": kornia.__version__,
        "numpy": numpy.__version__,
        "torch_ssgi": __version__,
    }
    rows.update(extra or {})
    return "\n".join(f"- {k}: {v}" for k, v in rows.items())


def _timed_calls(fn: Callable[[], object], n: int) -> list[float]:
    """Wall time in ms of each of ``n`` calls of ``fn``."""
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return times


def median_ms(fn: Callable[[], object], repeats: int = 7, warmup: int = 2) -> tuple[float, float, float]:
    """(median, min, max) wall time in ms over ``repeats`` runs after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    times = _timed_calls(fn, repeats)
    return statistics.median(times), min(times), max(times)


def interleaved_rounds(
    fns: dict[str, Callable[[], object]], repeats: int = 7, warmup: int = 1, block: int = 1
) -> dict[str, list[list[float]]]:
    """``{name: [[ms of each timed call] per round]}``, the cases taken round-robin so that a change of
    machine load during the run hits every case alike (this machine is shared and noisy).

    ``repeats`` rounds; in each round every case runs ``block`` timed calls. With ``block > 1`` each block
    starts with one untimed call, so a case is timed in its own steady state (allocator, caches), as in a
    render loop, not in the state the previous case left (a case that frees gigabytes makes the next one
    page-fault its buffers back in).
    """
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    rounds: dict[str, list[list[float]]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            if block > 1:
                fn()
            rounds[name].append(_timed_calls(fn, block))
    return rounds


def interleaved_ms(
    fns: dict[str, Callable[[], object]], repeats: int = 7, warmup: int = 1, block: int = 1
) -> dict[str, tuple[float, float, float]]:
    """``{name: (median, min, max)}`` ms over every timed call of :func:`interleaved_rounds`."""
    rounds = interleaved_rounds(fns, repeats, warmup, block)
    flat = {name: [t for r in rs for t in r] for name, rs in rounds.items()}
    return {name: (statistics.median(t), min(t), max(t)) for name, t in flat.items()}


def paired_ratio(rounds: dict[str, list[list[float]]], num: str, den: str) -> float:
    """Median over rounds of ``median(num's calls) / median(den's calls)`` within the same round.

    The two cases of one round ran seconds apart, so a slow phase of this shared machine (it halves the
    CPU speed for tens of seconds at a time) hits both; the ratio of whole-run medians mixes phases.
    """
    return statistics.median(
        statistics.median(a) / statistics.median(b) for a, b in zip(rounds[num], rounds[den], strict=True)
    )


def peak_extra_bytes(fn: Callable[[], object]) -> int:
    """Peak of live torch CPU allocations made during one call of ``fn`` (its output included)."""
    with torch.profiler.profile(
        activities=[torch.profiler.ProfilerActivity.CPU], profile_memory=True
    ) as prof:
        out = fn()
    del out
    # Allocations are attributed to the op that made them (its self memory); frees appear as "[memory]".
    events = sorted(
        (e.time_range.start, e.cpu_memory_usage if e.name == "[memory]" else e.self_cpu_memory_usage)
        for e in prof.events()
    )
    live = peak = 0
    for _, delta in events:
        live += delta
        peak = max(peak, live)
    return peak
