"""Temporal modes on the built-in moving-camera scene: quality per frame, and time per frame at 1920x1080.

Modes: blur only; blur + the seed's accumulation; blur + reprojection; + history length; + clamping (the full
moving mode, TemporalAccumulation's default when motion is passed). Quality: PSNR / SSIM (kornia.metrics, on
the tone-mapped image the demo shows) per frame against the scene's ground truth, and temporal flicker
(mean |change of output - change of truth| between frames). Time: the temporal pass alone, median of runs,
as a ratio to the seed blend measured in the same run.

Run: ``.venv/bin/python benchmarks/bench_temporal.py`` (``--quick``: smaller timing frame). Writes
``benchmarks/results/temporal_moving.md``. Targets (issue 5): the full mode is never below blur alone on any
frame, gains >= 2 dB over blur alone by frame 8, and costs <= 10x the seed blend.
"""

from __future__ import annotations

import kornia
import torch
import typer
from _common import RESULTS, interleaved_ms, machine_header, write_result
from rich.console import Console
from rich.table import Table

from torch_ssgi import TemporalAccumulation, bilateral_blur
from torch_ssgi.scenes import builtin_scene, simulate
from torch_ssgi.scenes.metrics import display, exposure_for

app = typer.Typer(add_completion=False)

MODES = {
    "blur only": None,
    "blur + seed accumulation": {},
    "blur + reprojection": {"history_length": False, "clamp": False},
    "+ history length": {"history_length": True, "clamp": False},
    "+ clamping (full)": {"history_length": True, "clamp": True},
}


def run_quality(frames_n: int):
    scene = builtin_scene("moving-camera")
    frames = simulate(scene)[:frames_n]
    exposure = exposure_for(frames[0].clean, frames[0].geometry)
    table = {}
    for mode, cfg in MODES.items():
        temporal = None if cfg is None else TemporalAccumulation(0.1, **cfg)
        psnr, ssim, flicker, prev = [], [], [], None
        for f in frames:
            out = bilateral_blur(f.noisy, f.depth, f.normal)
            if temporal is not None:
                moving = mode != "blur + seed accumulation"
                out = (
                    temporal(out, motion=f.motion, depth=f.depth, normal=f.normal)
                    if moving
                    else temporal(out)
                )
            shown, truth = display(out, exposure), display(f.clean, exposure)
            psnr.append(float(kornia.metrics.psnr(shown, truth, 1.0)))
            ssim.append(float(kornia.metrics.ssim(shown, truth, 11).mean()))
            if prev is not None:
                flicker.append(float(((shown - prev[0]) - (truth - prev[1])).abs().mean()))
            prev = (shown, truth)
        table[mode] = (psnr, ssim, flicker)
    noisy_psnr = [
        float(kornia.metrics.psnr(display(f.noisy, exposure), display(f.clean, exposure), 1.0))
        for f in frames
    ]
    return scene, table, noisy_psnr


#: Timed beside MODES: the full mode with its reprojection through torch.compile (same outputs as the full
#: mode, so no quality row of its own).
COMPILED_FULL = "+ clamping (full), compiled=True"
#: Timed beside MODES too: the full mode with the luminance moments accumulated in the same pass
#: (``moments=True``, SVGF's temporal variance; the radiance is the full mode's, so no quality row either).
FUSED_MOMENTS = "+ clamping (full), moments=True"


def run_timing(H: int, W: int, repeats: int):
    """ms per frame of each mode, taken round-robin in blocks of 3 after an untimed call (interleaved_ms)."""
    g = torch.Generator().manual_seed(0)
    x = torch.rand(1, 3, H, W, generator=g)
    d = 1.0 + torch.rand(1, 1, H, W, generator=g)
    n = torch.nn.functional.normalize(
        torch.randn(1, 3, H, W, generator=g) * 0.1 + torch.tensor([0.0, 0, 1]).view(1, 3, 1, 1), dim=1
    )
    motion = torch.randn(1, 2, H, W, generator=g)
    configs = {m: c for m, c in MODES.items() if c is not None}
    configs[COMPILED_FULL] = {**MODES["+ clamping (full)"], "compiled": True}
    configs[FUSED_MOMENTS] = {**MODES["+ clamping (full)"], "moments": True}
    cases = {}
    for mode, cfg in configs.items():
        t = TemporalAccumulation(0.1, **cfg)
        if mode == "blur + seed accumulation":
            cases[mode] = lambda t=t: t(x)
        else:
            cases[mode] = lambda t=t: t(x, motion=motion, depth=d, normal=n)
    with torch.no_grad():
        timed = interleaved_ms(cases, repeats=repeats, warmup=2, block=3)
    return {mode: med for mode, (med, _, _) in timed.items()}


@app.command()
def main(
    quick: bool = typer.Option(False, help="time at 512x512 instead of 1920x1080"),
    frames: int = 12,
    repeats: int = 7,
):
    console = Console()
    scene, table, noisy_psnr = run_quality(frames)
    H, W = (512, 512) if quick else (1080, 1920)
    times = run_timing(H, W, repeats)
    seed_ms = times["blur + seed accumulation"]
    n = len(noisy_psnr)
    blur_psnr = table["blur only"][0]
    full_psnr = table["+ clamping (full)"][0]

    per_frame = Table(title=f"PSNR dB per frame, scene {scene.name!r} ({scene.width}x{scene.height})")
    per_frame.add_column("mode")
    for i in range(n):
        per_frame.add_column(str(i + 1))
    md = ["| mode | " + " | ".join(str(i + 1) for i in range(n)) + " |", "|---|" + "---|" * n]
    rows = [("noisy input", noisy_psnr)] + [(m, v[0]) for m, v in table.items()]
    for mode, values in rows:
        per_frame.add_row(mode, *[f"{v:.1f}" for v in values])
        md.append(f"| {mode} | " + " | ".join(f"{v:.2f}" for v in values) + " |")
    console.print(per_frame)

    summary = Table(title=f"summary (time: temporal pass alone at {W}x{H}, fp32, median of {repeats})")
    for col in ("mode", "mean PSNR", "last PSNR", "mean SSIM", "flicker", "ms/frame", "x seed blend"):
        summary.add_column(col)
    md2 = [
        "| mode | mean PSNR | last PSNR | mean SSIM | flicker | ms/frame | x seed blend |",
        "|---|---|---|---|---|---|---|",
    ]
    full = table["+ clamping (full)"]
    quality_rows = list(table.items()) + [(COMPILED_FULL, full), (FUSED_MOMENTS, full)]
    for mode, (psnr, ssim, flick) in quality_rows:
        ms = times.get(mode)
        cells = [
            mode,
            f"{sum(psnr) / n:.2f}",
            f"{psnr[-1]:.2f}",
            f"{sum(ssim) / n:.4f}",
            f"{sum(flick) / max(1, len(flick)):.4f}",
            "" if ms is None else f"{ms:.1f}",
            "" if ms is None else f"{ms / seed_ms:.1f}x",
        ]
        summary.add_row(*cells)
        md2.append("| " + " | ".join(cells) + " |")
    console.print(summary)
    k = min(8, n) - 1
    checks = [
        (
            "full mode never below blur alone on any frame",
            all(f >= b for f, b in zip(full_psnr, blur_psnr, strict=True)),
        ),
        (
            f"gain over blur alone at frame {k + 1} >= 2 dB ({full_psnr[k] - blur_psnr[k]:+.2f} dB)",
            full_psnr[k] - blur_psnr[k] >= 2.0,
        ),
        (
            f"full mode <= 10x seed blend, eager ({times['+ clamping (full)'] / seed_ms:.1f}x)",
            times["+ clamping (full)"] <= 10 * seed_ms,
        ),
        (
            f"full mode <= 10x seed blend, compiled=True ({times[COMPILED_FULL] / seed_ms:.1f}x)",
            times[COMPILED_FULL] <= 10 * seed_ms,
        ),
    ]
    for text, ok in checks:
        console.print(("[green]met[/green] " if ok else "[red]NOT met[/red] ") + text)
    out = RESULTS / ("temporal_moving_quick.md" if quick else "temporal_moving.md")
    write_result(
        out,
        "# Temporal modes on the moving-camera scene\n\n"
        + machine_header()
        + "\n\nCommand: `.venv/bin/python benchmarks/bench_temporal.py"
        + (" --quick" if quick else "")
        + "`. Blur: seed "
        "defaults. Quality on the tone-mapped display image (the demo's), against the scene's clean signal. "
        "Times: the temporal pass alone, modes taken round-robin, each as a block of one untimed and 3 timed "
        "calls (medians over all rounds). The compiled row runs the same computation as the full mode (its "
        "quality columns repeat the full mode's).\n\n"
        "## PSNR per frame (dB)\n\n"
        + "\n".join(md)
        + "\n\n## Summary\n\n"
        + "\n".join(md2)
        + "\n\n## Targets\n\n"
        + "\n".join(f"- {'met' if ok else 'NOT met'}: {text}" for text, ok in checks)
        + "\n",
    )
    console.print(f"wrote {out}")


if __name__ == "__main__":
    app()
