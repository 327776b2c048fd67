"""The findings: plain statements computed from a run's rows (the README's recommendations come from them).

Nothing here is a conclusion written in advance: every line names the rows it compares and the numbers it
read, and a line whose rows the run did not measure is left out.
"""

from __future__ import annotations

import statistics

from .denoisers import PEER
from .pareto import frame_times, largest, psnr_front, quality_rows, timed_sizes
from .quality import RENDER_SUFFIX

#: The blur setting a user gets by default (``strategy="auto"``, kernel 5) and its torch path.
DEFAULT_BLUR, TORCH_BLUR = "auto k5", "fused k5"
SEED_SPATIAL, SEED_MOTION = "SSGIDenoiser() spatial", "SSGIDenoiser() + motion"
QUALITY_SPATIAL = 'SSGIDenoiser(preset="quality") spatial'
QUALITY_MOTION = 'SSGIDenoiser(preset="quality") + motion'
OIDN_BEST = "OIDN high + albedo, normal"
#: "Within this many dB of the best" for the fastest-good-enough finding.
NEAR_DB = 0.5


def _speed_lines(results: dict) -> list[str]:
    out = []
    big, size = largest(results)
    at = {r["config"]: r for r in results["blur"] if r["pixels"] == big}
    f32 = at.get(TORCH_BLUR)
    for dt in ("float16", "bfloat16"):
        r = at.get(f"{TORCH_BLUR} {dt}")
        if f32 and r:
            out.append(
                f"{TORCH_BLUR} {dt} at {size}: {r['median_ms']:.3g} ms vs {f32['median_ms']:.3g} ms float32 "
                f"({r['median_ms'] / f32['median_ms']:.2f}x the time), relative L2 error "
                f"{r['rel_l2_err']:.1e} vs {f32['rel_l2_err']:.1e} "
                f"({r['rel_l2_err'] / max(f32['rel_l2_err'], 1e-30):.0f}x)"
            )
    ref_name = DEFAULT_BLUR if DEFAULT_BLUR in at else TORCH_BLUR
    ref = at.get(ref_name)
    if ref is None:
        return out
    if ref.get("path") and ref.get("strategy") == "auto":
        out.append(f"{ref_name} (the default strategy) ran the {ref['path']} path at {size}")
    for s in ("auto", "native", "fused", "compiled", "unfold"):
        r = at.get(f"{s} k5")
        if r and r is not ref:
            extra = (
                f" (+ {r['compile_ms'] / 1e3:.1f} s compile)"
                if s == "compiled" and r.get("compile_ms")
                else ""
            )
            out.append(
                f"{s} k5 at {size}: {r['median_ms']:.3g} ms, "
                f"{r['median_ms'] / ref['median_ms']:.2f}x the time of {ref_name}{extra}"
            )
    for peer in (PEER, "opencv jointBilateral k5", "wgpu k5"):
        r = at.get(peer)
        if r:
            out.append(
                f"{peer} at {size}: {r['median_ms']:.3g} ms "
                f"({r['median_ms'] / ref['median_ms']:.2f}x the time of {ref_name})"
            )
    temporal = {r["config"]: r for r in results["temporal"] if r["pixels"] == big}
    seed, full = temporal.get("seed b0.1"), temporal.get("+ clamping b0.1")
    if seed and full:
        out.append(
            f"temporal at {size}: seed blend {seed['median_ms']:.3g} ms, full moving mode "
            f"(reprojection + history length + clamping) {full['median_ms']:.3g} ms "
            f"({full['median_ms'] / seed['median_ms']:.3g}x)"
        )
    out.append(
        f"{ref_name} at {size} is {ref['x_mem_floor']:.0f}x its memory floor and "
        f"{ref['x_compute_floor']:.0f}x its compute floor"
    )
    return out


def _denoiser_lines(results: dict) -> list[str]:
    out = []
    for _, size in timed_sizes(results):
        rows = [r for r in results.get("denoisers", []) if r["size"] == size]
        if rows:
            cells = ", ".join(f"{r['config']} {r['median_ms']:.3g} ms ({r['x_peer']:.2f}x)" for r in rows)
            out.append(
                f"whole denoisers at {size}, time per frame (x the time of {PEER}, same rounds): {cells}"
            )
    return out


def _scene_lines(results: dict, scene: str) -> list[str]:
    rows = {r["config"]: r for r in quality_rows(results) if r["scene"] == scene and r["psnr"] is not None}
    if not rows:
        return []
    big, size = largest(results)
    times = frame_times(results, big)
    best = max(rows.values(), key=lambda r: r["psnr"])
    text = f"{scene}: best mean PSNR {best['psnr']:.2f} dB with {best['config']}"
    if best["config"] in times:
        text += f" ({times[best['config']]:.3g} ms per frame at {size})"
    if "noisy input" in rows:
        text += f"; noisy input {rows['noisy input']['psnr']:.2f} dB"
    out = [text]
    pairs = ((QUALITY_SPATIAL, SEED_SPATIAL), (QUALITY_MOTION, SEED_MOTION), (OIDN_BEST, QUALITY_SPATIAL))
    for a, b in pairs:
        if a in rows and b in rows:
            line = f"{scene}: {a} {rows[a]['psnr']:.2f} dB vs {b} {rows[b]['psnr']:.2f} dB "
            line += f"({rows[a]['psnr'] - rows[b]['psnr']:+.2f} dB"
            if a in times and b in times:
                line += f", {times[a] / times[b]:.2f}x the time at {size}"
            out.append(line + ")")
    near = [(times[c], c) for c, r in rows.items() if c in times and r["psnr"] >= best["psnr"] - NEAR_DB]
    if near:
        t, c = min(near)
        out.append(
            f"{scene}: fastest setting within {NEAR_DB} dB of the best at {size}: {c} ({t:.3g} ms, "
            f"{rows[c]['psnr']:.2f} dB)"
        )
    return out


def _render_lines(results: dict) -> list[str]:
    """Averages over the rendered scenes: the quality preset against the seed denoiser and OIDN."""
    scenes = [s for s in dict.fromkeys(r["scene"] for r in results["quality"]) if s.endswith(RENDER_SUFFIX)]
    psnr = {(r["config"], r["scene"]): r["psnr"] for r in quality_rows(results) if r["psnr"] is not None}
    out = []
    for a, b in ((QUALITY_SPATIAL, SEED_SPATIAL), (QUALITY_SPATIAL, OIDN_BEST)):
        gaps = [psnr[a, s] - psnr[b, s] for s in scenes if (a, s) in psnr and (b, s) in psnr]
        if gaps:
            out.append(
                f"rendered scenes ({len(gaps)}): {a} minus {b}, mean {statistics.mean(gaps):+.2f} dB "
                f"(min {min(gaps):+.2f}, max {max(gaps):+.2f})"
            )
    return out


def _front_lines(results: dict, scenes: list[str]) -> list[str]:
    """Which settings stand on the PSNR-vs-time fronts of how many scenes (largest size)."""
    big, size = largest(results)
    count: dict[str, int] = {}
    for scene in scenes:
        for _, _, name in psnr_front(results, scene, big):
            count[name] = count.get(name, 0) + 1
    if not count:
        return []
    ranked = sorted(count.items(), key=lambda kv: (-kv[1], kv[0]))
    cells = ", ".join(f"{name} ({n})" for name, n in ranked)
    return [f"on the PSNR-vs-time fronts at {size} (scenes of {len(scenes)} whose front holds it): {cells}"]


def findings(results: dict) -> list[str]:
    """Plain statements the data supports, computed from the rows (see the module docstring)."""
    scenes = list(dict.fromkeys(r["scene"] for r in results["quality"]))
    out = _speed_lines(results) + _denoiser_lines(results)
    for scene in scenes:
        out += _scene_lines(results, scene)
    return out + _render_lines(results) + _front_lines(results, scenes)
