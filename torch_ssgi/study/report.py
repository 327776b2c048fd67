"""The markdown report of a run: machine header, tables, fits, fronts and findings."""

from __future__ import annotations

import math
from pathlib import Path

from ..benchtools import machine_header
from ..io.atomic import write_atomic
from .denoisers import PEER
from .findings import findings
from .options import SIGMA_DEPTH, SIGMA_NORMAL, SIGMA_SPATIAL
from .pareto import frame_times, largest, pareto, psnr_front, quality_rows, timed_sizes

SETTINGS_HEAD = (
    "| setting | size | median ms | min-max | compile ms | peak MiB | max abs err | rel L2 err | B/px | "
    "mem floor ms | x mem | ops/px | cmp floor ms | x cmp |"
)


def fmt(v, digits=1, sci=False) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if sci:
        return f"{v:.1e}" if v != 0 else "0"
    return f"{v:.{digits}f}"


def _intro(results: dict, command: str) -> list[str]:
    o = results["options"]
    lines = [
        "# Accuracy vs time: what each setting costs and buys",
        "",
        results.get("header") or machine_header(results.get("extra_header")),
        "",
        f"Command: `{command}` ({o['label']} run, {results['wall_s'] / 60:.1f} min). "
        f"Seed sigmas (spatial {SIGMA_SPATIAL}, depth {SIGMA_DEPTH}, normal {SIGMA_NORMAL}); B = 1, C = 3. "
        f"Times: median (min-max) of >= 5 runs after a warm-up ({o['repeats']} runs up to 1 Mpixel, "
        f"{o['large_repeats']} above; smoke runs use fewer), in ms; compile time of `compiled` (and the "
        "first call of `auto` / `native`, which builds or loads the kernel) separate. Peak extra memory: "
        "torch CPU allocations during one call, output included (not measured for `compiled`, whose "
        "buffers inductor allocates outside the profiler's view; for wgpu only the host side). Error: "
        "against a float64 run of the exact formula of the same setting on the same inputs (kornia: "
        "kornia's own formula in float64; OpenCV has no float64 path). Inputs for time and error: "
        "synthetic G-buffer (depth step, jittered normals, uniform radiance).",
        "",
    ]
    lines += [f"- note: {note}" for note in results.get("notes", [])]
    lines.append(
        "- note: temporal error: the same synthetic sequence (random motion) in the setting vs a float64 "
        "torch module. The moving modes' disocclusion and clamp tests are thresholds, so float32 and float64 "
        "take different branches at a few pixels: that, not drift, is their max abs error (the rel L2 "
        "column stays at rounding)"
    )
    return lines


def _floors(floors: dict) -> list[str]:
    return [
        "",
        "## Floors",
        "",
        f"- memory: {floors['copy_mib']} MiB torch copy, {floors['copy_ms']:.1f} ms -> "
        f"**{floors['bandwidth_gbs']:.1f} GB/s** (read + write)",
        f"- compute: {floors['matmul_n']}x{floors['matmul_n']} fp32 matmul, {floors['matmul_ms']:.1f} ms -> "
        f"**{floors['gflops']:.0f} GFLOP/s**",
        "- bytes per pixel: the tensors a setting must read and write once (blur: radiance, depth, normal "
        "in, radiance out, per pass; temporal: current frame, G-buffer, motion, float32 history in, frame "
        "out). Operations per pixel: arithmetic at the minimum the formula needs (exp counted as one "
        "operation, see `blur_ops_per_pixel`), so both floors are optimistic lower bounds. `x mem` / "
        "`x cmp`: the median time as a multiple of the floor.",
        "",
    ]


def _settings(results: dict) -> list[str]:
    lines = []
    for section, title in (
        ("blur", "Blur settings"),
        ("temporal", "Temporal settings (the temporal pass alone)"),
    ):
        lines += [f"## {title}", "", SETTINGS_HEAD, "|" + "---|" * 14]
        for r in results[section]:
            cells = [r["config"], r["size"], fmt(r["median_ms"]), f"{fmt(r['min_ms'])}-{fmt(r['max_ms'])}"]
            cells += [fmt(r.get("compile_ms"), 0), fmt(r.get("peak_mib"))]
            cells += [fmt(r["max_abs_err"], sci=True), fmt(r["rel_l2_err"], sci=True)]
            cells += [f"{r['bytes_per_pixel']:.0f}", fmt(r["mem_floor_ms"], 2), fmt(r["x_mem_floor"], 0)]
            cells += [
                f"{r['ops_per_pixel']:.0f}",
                fmt(r["compute_floor_ms"], 2),
                fmt(r["x_compute_floor"], 0),
            ]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _denoisers(results: dict) -> list[str]:
    rows = results.get("denoisers", [])
    if not rows:
        return []
    o = results["options"]
    lines = [
        "## Whole denoisers (SSGIDenoiser with its defaults, Open Image Denoise)",
        "",
        '`SSGIDenoiser()`: the default (seed preset, `strategy="auto"`); `preset="quality"` with the '
        "frame's albedo; `spatial`: `enable_temporal=False`; `+ motion`: one steady-state frame with motion "
        "vectors (history seeded by a first call). OIDN: `torch_ssgi.peers.oidn_denoise` (HDR; `+ albedo, "
        "normal`: `clean_aux=True`). Timed round-robin with "
        f"`{PEER}` in the same rounds: `x {PEER}` is the median over rounds of the ratio of the two (the "
        "figure to compare across runs on this shared machine). OIDN takes seconds per frame at 1920x1080 "
        f"on a CPU, so it is timed in every setting at {', '.join(f'{w}x{h}' for h, w in o['oidn_sizes'])} "
        f"and only in {', '.join(o['oidn_large_qualities'])} with albedo + normal elsewhere "
        f"({o['oidn_repeats']} rounds above 1 Mpixel).",
        "",
        f"| setting | size | median ms | min-max | x {PEER} | rounds |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['config']} | {r['size']} | {fmt(r['median_ms'])} | {fmt(r['min_ms'])}-{fmt(r['max_ms'])} "
            f"| {fmt(r['x_peer'], 2)} | {r['rounds']} |"
        )
    return lines + [""]


def _quality(results: dict) -> list[str]:
    q = quality_rows(results)
    scenes = list(dict.fromkeys(r["scene"] for r in q))
    sizes = timed_sizes(results)
    times = {size: frame_times(results, px) for px, size in sizes}
    frames = {}
    for r in results["quality"]:
        frames.setdefault(r["scene"], set()).add(r.get("frames"))
    first = results["options"].get("spatial_frames") or "all"
    counts = "; ".join(f"{s}: {', '.join(str(n) for n in sorted(f, key=str))}" for s, f in frames.items())
    lines = [
        "## Quality against the ground truth",
        "",
        "Mean over the scene's frames of PSNR (dB) / SSIM on the display transform, and flicker (mean "
        "|change of output - change of truth|, lower is better). Blur rows: the blur alone, frame by frame "
        "(other strategies compute the same formula, as their error columns above show: auto, compiled and "
        "native rows repeat the fused row's quality, which the default strategy computes; unfold, always "
        "slower, is left out). Temporal rows: "
        "the blur named before `->`, then the temporal setting; static scenes get zero motion in the "
        "moving modes. "
        "Whole denoisers as in the section above. Settings without history (noisy input, blur rows, "
        f"spatial-only denoisers, OIDN) on the first {first} frames "
        f"of each scene, the others on all (frames per scene: {counts}). `ms @ size`: time per frame there "
        "(blur + temporal; `-`: not timed at that size).",
        "",
        "| setting | "
        + " | ".join(f"ms @ {s}" for _, s in sizes)
        + " | "
        + " | ".join(f"{s} PSNR | {s} SSIM | {s} flicker" for s in scenes)
        + " |",
        "|---|" + "---|" * len(sizes) + "---|---|---|" * len(scenes),
    ]
    by_key = {(r["config"], r["scene"]): r for r in q}
    for cfg in dict.fromkeys(r["config"] for r in q):
        cells = [cfg] + [fmt(times[s].get(cfg)) for _, s in sizes]
        for s in scenes:
            r = by_key.get((cfg, s))
            cells += [fmt(r["psnr"], 2), fmt(r["ssim"], 4), fmt(r["flicker"], 4)] if r else ["-"] * 3
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _scaling(results: dict) -> list[str]:
    sc, fits = results["scaling"], results["fits"]
    sizes = list(dict.fromkeys(r["size"] for r in sc))
    lines = [
        "",
        "## Scaling with pixel count",
        "",
        "Median ms (ns per pixel) at each size; fit `t = a + b * pixels` (least squares), and the exponent "
        "of a log-log fit (1.0 = linear). Cases: blur k5 fused / compiled / native, kornia k5, temporal full "
        "moving mode (its default strategy).",
        "",
        "| case | " + " | ".join(sizes) + " | a (ms) | b (ns/px) | R^2 | log-log exponent |",
        "|---|" + "---|" * (len(sizes) + 4),
    ]
    for name, fit in fits["pixels"].items():
        cells = [name]
        for s in sizes:
            r = next((r for r in sc if r["config"] == name and r["size"] == s), None)
            cells.append(f"{r['median_ms']:.1f} ({r['median_ms'] * 1e6 / r['pixels']:.0f})" if r else "-")
        cells += [f"{fit['intercept']:.2f}", f"{fit['slope'] * 1e6:.1f}", f"{fit['r2']:.4f}"]
        lines.append("| " + " | ".join(cells + [f"{fit['loglog_exponent']:.2f}"]) + " |")
    lines += [
        "",
        f"## Scaling with kernel size ({largest(results)[1]}, float32)",
        "",
        "Fit `t = a + b * k^2`.",
        "",
        "| path | ms per kernel size | a (ms) | b (ms per tap) | R^2 |",
        "|---|---|---|---|---|",
    ]
    for name, fit in fits["kernel"].items():
        pts = ", ".join(f"k{k}: {t:.0f}" for k, t in fit["points"])
        lines.append(f"| {name} | {pts} | {fit['intercept']:.1f} | {fit['slope']:.2f} | {fit['r2']:.4f} |")
    return lines


def _fronts(results: dict) -> list[str]:
    big, big_size = largest(results)
    rows = [r for r in results["blur"] if r["pixels"] == big and r["rel_l2_err"] is not None]
    front = pareto([(r["median_ms"], max(r["rel_l2_err"], 1e-12), r["config"]) for r in rows])
    lines = [
        f"- Pareto front of error vs time ({big_size}, every blur setting against its own formula): "
        + ", ".join(f"{n} ({t:.3g} ms, {e:.1e})" for t, e, n in front)
    ]
    for scene in dict.fromkeys(r["scene"] for r in results["quality"]):
        for px, size in timed_sizes(results)[::-1]:
            qfront = psnr_front(results, scene, px)
            lines.append(
                f"- Pareto front of PSNR vs time, {scene} ({size} time per frame): "
                + ", ".join(f"{n} ({t:.3g} ms, {p:.2f} dB)" for t, p, n in qfront)
            )
    return lines


def write_markdown(results: dict, path: Path, command: str) -> None:
    """Writes the report of ``results`` (a :func:`~torch_ssgi.study.run_study` dict) to ``path``
    atomically."""
    lines = _intro(results, command) + _floors(results["floors"]) + _settings(results)
    lines += _denoisers(results) + _quality(results) + _scaling(results)
    lines += ["", "## Findings (computed from the rows above)", ""]
    lines += [f"- {s}" for s in findings(results)] + _fronts(results)
    if results.get("plots"):
        lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in results["plots"]]
    text = "\n".join(lines) + "\n"
    write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
