"""What the rows say: Pareto fronts (error and PSNR vs time), time per frame, and the findings."""

from __future__ import annotations

import math

from .blur import BUILT_STRATEGIES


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
