"""Quality preset vs the seed: PSNR / SSIM on the built-in scenes at low and high spp, and time.

For every built-in scene with noise and spp in {2, 16} (``dataclasses.replace`` on the scene's noise effect):

* **spatial**: frame 0, the seed blur (``SSGIDenoiser(enable_temporal=False)``) vs the quality preset's
  spatial filter (``SSGIDenoiser(preset="quality", enable_temporal=False)``: spatial variance + a-trous),
  given the frame's albedo as the preset is meant to be used (the seed has no albedo input); the notes
  list the scenes where the quality filter without it falls below the seed blur;
* **pipeline**: the whole sequence through ``SSGIDenoiser()`` vs ``SSGIDenoiser(preset="quality")`` (motion
  passed on moving scenes; the quality preset given the albedo), mean PSNR / SSIM over the frames.

PSNR in two spaces: **display** (kornia.metrics PSNR / SSIM on the display transform of
``torch_ssgi.scenes.metrics``: exposure, Reinhard, gamma) and **linear** HDR radiance, what the denoiser
outputs (``torch_ssgi.scenes.metrics.linear_psnr``: peak = the ground truth's largest value). Time: the
spatial stage alone on a 960x540 frame, seed blur and quality filter interleaved, median (and fastest) of
runs.

Run: ``.venv/bin/python benchmarks/bench_quality.py`` (``--frames``, ``--repeats``). Writes
``benchmarks/results/quality.md``. Targets (issue 7), each checked from the measured values in both spaces:
>= 4 dB over the seed blur on a scene with a visible emitter at 2 spp (the ``emitter`` scene: a visible area
light coplanar with the ceiling, as in the issue's real renders); never more than 0.2 dB below the seed blur
on any built-in scene at any spp; <= 4x the seed blur's time.
"""

from __future__ import annotations

import dataclasses
import statistics

import kornia
import torch
import typer
from _common import RESULTS, machine_header, write_result

from torch_ssgi import SSGIDenoiser
from torch_ssgi.benchtools import interleaved_rounds, paired_ratio
from torch_ssgi.scenes import BUILTIN_SCENES, builtin_scene, simulate
from torch_ssgi.scenes.metrics import display, exposure_for, linear_psnr

app = typer.Typer(add_completion=False)
SPPS = (2, 16)
#: The scene with a visible emitter of the first target (see torch_ssgi/scenes/builtin/emitter.toml).
EMITTER_SCENE = "emitter"
EMITTER_SPP = 2
SPACES = ("linear", "display")
#: Timed calls per case and round (after one untimed call).
BLOCK = 3


def _metrics(out, f, e):
    """(display PSNR, display SSIM, linear PSNR) of ``out`` against frame ``f``'s ground truth."""
    a, b = display(out, e), display(f.clean, e)
    return (
        float(kornia.metrics.psnr(a, b, 1.0)),
        float(kornia.metrics.ssim(a, b, 11).mean()),
        linear_psnr(out, f.clean),
    )


def _sequence(frames, denoiser, albedo=False):
    e = exposure_for(frames[0].clean, frames[0].geometry)
    values = []
    with torch.no_grad():
        for f in frames:
            kw = {"albedo": f.albedo} if albedo else {}
            values.append(_metrics(denoiser(f.noisy, f.depth, f.normal, f.motion, **kw), f, e))
    return tuple(sum(v) / len(v) for v in zip(*values, strict=True))


def _psnr(m, space):
    return m[2] if space == "linear" else m[0]


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def run_quality(n_frames: int):
    rows = []
    for name in BUILTIN_SCENES:
        base = builtin_scene(name)
        if base.effects.noise is None:
            continue
        for spp in SPPS:
            noise = dataclasses.replace(base.effects.noise, spp=spp)
            scene = dataclasses.replace(
                base,
                frames=min(n_frames, base.frames),
                effects=dataclasses.replace(base.effects, noise=noise),
            )
            frames = simulate(scene)
            f0 = frames[0]
            e = exposure_for(f0.clean, f0.geometry)
            with torch.no_grad():
                noisy = _metrics(f0.noisy, f0, e)
                seed = _metrics(SSGIDenoiser(enable_temporal=False)(f0.noisy, f0.depth, f0.normal), f0, e)
                spatial = SSGIDenoiser(preset="quality", enable_temporal=False)
                qual = _metrics(spatial(f0.noisy, f0.depth, f0.normal, albedo=f0.albedo), f0, e)
                plain = _metrics(spatial(f0.noisy, f0.depth, f0.normal), f0, e)
            seq_seed = _sequence(frames, SSGIDenoiser())
            seq_qual = _sequence(frames, SSGIDenoiser(preset="quality"), albedo=True)
            rows.append((name, spp, len(frames), noisy, seed, qual, seq_seed, seq_qual, plain))
            print(
                name,
                spp,
                f"spatial display {seed[0]:.2f} -> {qual[0]:.2f}, linear {seed[2]:.2f} -> {qual[2]:.2f};",
                f"pipeline display {seq_seed[0]:.2f} -> {seq_qual[0]:.2f},",
                f"linear {seq_seed[2]:.2f} -> {seq_qual[2]:.2f}",
            )
    return rows


def run_timing(H: int, W: int, repeats: int):
    g = torch.Generator().manual_seed(0)
    x = torch.rand(1, 3, H, W, generator=g)
    d = 1.0 + torch.rand(1, 1, H, W, generator=g)
    n = torch.nn.functional.normalize(
        torch.randn(1, 3, H, W, generator=g) * 0.1 + torch.tensor([0.0, 0, 1]).view(1, 3, 1, 1), dim=1
    )
    seed = SSGIDenoiser(enable_temporal=False)
    qual = SSGIDenoiser(preset="quality", enable_temporal=False)
    with torch.no_grad():
        # Round-robin blocks (one untimed call, then BLOCK timed ones), the ratio paired per round: this
        # machine has phases of tens of seconds at half speed, which a ratio of whole-run medians mixes.
        rounds = interleaved_rounds(
            {"seed": lambda: seed(x, d, n), "quality": lambda: qual(x, d, n)}, repeats, block=BLOCK
        )
    flat = {k: [t for r in v for t in r] for k, v in rounds.items()}
    timing = {k: (statistics.median(v), min(v)) for k, v in flat.items()}
    return timing, paired_ratio(rounds, "quality", "seed")


@app.command()
def main(frames: int = 8, repeats: int = 7, height: int = 540, width: int = 960) -> None:
    torch.manual_seed(0)
    rows = run_quality(frames)
    timing, ratio_paired = run_timing(height, width, repeats)
    ratio_med = timing["quality"][0] / timing["seed"][0]
    ratio_min = timing["quality"][1] / timing["seed"][1]
    lines = [
        "# Quality preset vs seed (issue 7)",
        "",
        machine_header(),
        "",
        "Produced by `.venv/bin/python benchmarks/bench_quality.py`. Each cell: PSNR (dB) / SSIM in",
        "**display** space (exposure, Reinhard, gamma: `torch_ssgi.scenes.metrics.display`), then PSNR (dB)",
        "in **linear** HDR radiance, the denoiser's output (`linear_psnr`: peak = the ground truth's largest",
        "value).",
        "*spatial*: frame 0, seed blur vs the quality preset's spatial filter (no temporal), given the",
        "frame's albedo.",
        f"*pipeline*: mean over the first {frames} frames of `SSGIDenoiser()` vs "
        '`SSGIDenoiser(preset="quality")` given the albedo.',
        "",
        "| scene | spp | noisy | seed blur | quality filter | gain display / linear | seed pipeline | "
        "quality pipeline | gain display / linear |",
        "|---|---|---|---|---|---|---|---|---|",
    ]

    def cell(m):
        return f"{m[0]:.2f} / {m[1]:.3f}; {m[2]:.2f}"

    def gain(q, s):
        return f"{q[0] - s[0]:+.2f} / {q[2] - s[2]:+.2f} dB"

    for name, spp, _nf, noisy, seed, qual, sseed, squal, _plain in rows:
        lines.append(
            f"| {name} | {spp} | {cell(noisy)} | {cell(seed)} | {cell(qual)} | {gain(qual, seed)} | "
            f"{cell(sseed)} | {cell(squal)} | {gain(squal, sseed)} |"
        )
    emitter_rows = [r for r in rows if r[0] == EMITTER_SCENE and r[1] == EMITTER_SPP]
    if len(emitter_rows) != 1:
        raise RuntimeError(f"no {EMITTER_SCENE!r} row at {EMITTER_SPP} spp: is the scene still built in?")
    _, _, _, _, eseed, equal, _, _, _ = emitter_rows[0]
    lines += [
        "",
        f"Time of the spatial stage at {width}x{height} (float32, no_grad, {repeats} round-robin rounds of "
        f"1 untimed + {BLOCK} timed calls each): seed blur "
        f"{timing['seed'][0]:.0f} ms median ({timing['seed'][1]:.0f} fastest), quality filter "
        f"{timing['quality'][0]:.0f} ms median ({timing['quality'][1]:.0f} fastest): "
        f"**{ratio_paired:.2f}x** paired per round (median over rounds of the ratio within a round); "
        f"{ratio_med:.2f}x of the whole-run medians, {ratio_min:.2f}x fastest-to-fastest.",
        "",
        "## Targets",
        "",
        "Each PSNR target is checked in both spaces; the verdict names its space.",
        "",
        "1. >= 4 dB over the seed blur on a scene with a visible emitter "
        f"({EMITTER_SCENE}, spatial, frame 0) "
        f"at {EMITTER_SPP} spp:",
    ]
    for space in SPACES:
        g = _psnr(equal, space) - _psnr(eseed, space)
        lines.append(
            f"   - {space}: {_psnr(eseed, space):.2f} -> {_psnr(equal, space):.2f} dB, "
            f"{g:+.2f} dB -> **{_verdict(g >= 4)}**"
        )
    lines.append("2. never worse than the seed blur by more than 0.2 dB on any built-in scene at any spp:")
    for space in SPACES:
        spatial = min(_psnr(q, space) - _psnr(s, space) for *_, s, q, _, _, _ in rows)
        pipeline = min(_psnr(q, space) - _psnr(s, space) for *_, s, q, _ in rows)
        lines.append(
            f"   - {space}: worst spatial {spatial:+.2f} dB -> **{_verdict(spatial >= -0.2)}**; "
            "worst pipeline "
            f"{pipeline:+.2f} dB -> **{_verdict(pipeline >= -0.2)}**"
        )
    lines += [
        f"3. <= 4x the seed blur's time (paired per round): {ratio_paired:.2f}x -> "
        f"**{_verdict(ratio_paired <= 4)}**.",
        "",
    ]
    beaten = [f"{r[0]} {r[1]} spp" for r in rows if r[3][2] > r[5][2]]
    below = [f"{r[0]} {r[1]} spp ({r[8][0] - r[4][0]:+.2f} dB)" for r in rows if r[8][0] < r[4][0] - 0.2]
    lines += [
        "Without the albedo, the quality filter is below the seed blur by more than 0.2 dB (display) on: "
        + (", ".join(below) or "none")
        + ".",
        "",
    ]
    lines += [
        "Notes: the linear PSNR's peak is the ground truth's brightest value, so on `hard-cases` (HDR",
        "emitter at 2e5) the linear numbers say little. The noisy input beats the quality filter in linear "
        "PSNR on: "
        + (", ".join(beaten) or "none")
        + " (there the error left is the light smeared into its surroundings, not noise).",
        "",
    ]
    write_result(RESULTS / "quality.md", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    app()
