"""Pareto fronts (error and PSNR vs time) and the time per frame each quality row's setting costs."""

from __future__ import annotations

import math

from .blur import BUILT_STRATEGIES

#: A quality row's name for a blur followed by a temporal setting: ``"<blur> -> <temporal>"``.
THEN = " -> "


def pareto(points: list[tuple[float, float, str]]) -> list[tuple[float, float, str]]:
    """The settings no other setting beats on both time and error (lower is better for both)."""
    front, best = [], math.inf
    for t, e, name in sorted(points):
        if e < best:
            front.append((t, e, name))
            best = e
    return front


def timed_sizes(results: dict) -> list[tuple[int, str]]:
    """``(pixels, "WxH")`` of every size the blur settings were timed at, smallest first."""
    return sorted({(r["pixels"], r["size"]) for r in results["blur"]})


def largest(results: dict) -> tuple[int, str]:
    """``(pixels, "WxH")`` of the largest timed size (``(0, "?")`` for a run without blur rows)."""
    sizes = timed_sizes(results)
    return sizes[-1] if sizes else (0, "?")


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


def frame_times(results: dict, pixels: int | None = None) -> dict[str, float]:
    """Time per frame (ms) at ``pixels`` (default: the largest timed size) of each setting timed there:
    blur rows, ``"<blur> -> <temporal>"`` quality rows (the sum of both) and whole denoisers."""
    pixels = largest(results)[0] if pixels is None else pixels
    out = {r["config"]: r["median_ms"] for r in results["blur"] if r["pixels"] == pixels}
    temporal = {r["config"]: r["median_ms"] for r in results["temporal"] if r["pixels"] == pixels}
    for r in results["quality"]:
        base, _, then = r["config"].partition(THEN)
        if then and base in out and then in temporal:
            out[r["config"]] = out[base] + temporal[then]
    for r in results.get("denoisers", []):
        if r["pixels"] == pixels:
            out[r["config"]] = r["median_ms"]
    return out


def psnr_front(results: dict, scene: str, pixels: int | None = None) -> list[tuple[float, float, str]]:
    """Settings no other beats on both time per frame (at ``pixels``, default the largest size) and mean
    PSNR on ``scene``: ``(ms, dB, name)``, fastest first."""
    times = frame_times(results, pixels)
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
