"""The markdown report of a run: machine header, tables, fits and findings."""

from __future__ import annotations

import math
from pathlib import Path

from ..benchtools import machine_header
from .options import SIGMA_DEPTH, SIGMA_NORMAL, SIGMA_SPATIAL
from .pareto import findings, frame_times, pareto, psnr_front, quality_rows


def fmt(v, digits=1, sci=False) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if sci:
        return f"{v:.1e}" if v != 0 else "0"
    return f"{v:.{digits}f}"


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
                f"| {r['config']} | {r['size']} | {fmt(r['median_ms'])} | "
                f"{fmt(r['min_ms'])}-{fmt(r['max_ms'])} | "
                f"{fmt(r.get('compile_ms'), 0)} | {fmt(r.get('peak_mib'))} | "
                f"{fmt(r['max_abs_err'], sci=True)} | "
                f"{fmt(r['rel_l2_err'], sci=True)} | {r['bytes_per_pixel']:.0f} | "
                f"{fmt(r['mem_floor_ms'], 2)} | "
                f"{fmt(r['x_mem_floor'], 0)} | {r['ops_per_pixel']:.0f} | {fmt(r['compute_floor_ms'], 2)} | "
                f"{fmt(r['x_compute_floor'], 0)} |"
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
        cells = [cfg, fmt(times.get(cfg))]
        for s in scenes:
            r = next((r for r in q if r["config"] == cfg and r["scene"] == s), None)
            cells += (
                [fmt(r and r["psnr"], 2), fmt(r and r["ssim"], 4), fmt(r and r["flicker"], 4)]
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
