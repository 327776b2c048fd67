"""Quality preset vs the seed: PSNR / SSIM on the built-in scenes at low and high spp, and time.

For every built-in scene with noise and spp in {2, 16} (``dataclasses.replace`` on the scene's noise effect):

* **spatial**: frame 0, the seed blur (``SSGIDenoiser(enable_temporal=False)``) vs the quality preset's
  spatial filter (``SSGIDenoiser(preset="quality", enable_temporal=False)``: spatial variance + a-trous).
* **pipeline**: the whole sequence through ``SSGIDenoiser()`` vs ``SSGIDenoiser(preset="quality")`` (motion
  passed on moving scenes), mean PSNR / SSIM over the frames.

PSNR / SSIM are kornia.metrics on the display transform of ``torch_ssgi.scenes.metrics``. Time: the spatial
stage alone on a 960x540 frame, seed blur and quality filter interleaved, median (and fastest) of runs.

Run: ``.venv/bin/python benchmarks/bench_quality.py`` (``--frames``, ``--repeats``). Writes
``benchmarks/results/quality.md``. Targets (issue 7): >= 4 dB over the seed blur on a scene with a visible
emitter at 2 spp; never more than 0.2 dB below the seed blur on any built-in scene at any spp; <= 4x the seed
blur's time.
"""

from __future__ import annotations

import dataclasses
import statistics
import time

import kornia
import torch
import typer
from _common import RESULTS, machine_header

from torch_ssgi import SSGIDenoiser
from torch_ssgi.scenes import BUILTIN_SCENES, builtin_scene, simulate
from torch_ssgi.scenes.metrics import display, exposure_for

app = typer.Typer(add_completion=False)
SPPS = (2, 16)


def _metrics(out, f, e):
    a, b = display(out, e), display(f.clean, e)
    return float(kornia.metrics.psnr(a, b, 1.0)), float(kornia.metrics.ssim(a, b, 11).mean())


def _sequence(frames, denoiser):
    ps, ss = [], []
    e = exposure_for(frames[0].clean, frames[0].geometry)
    with torch.no_grad():
        for f in frames:
            out = denoiser(f.noisy, f.depth, f.normal, f.motion)
            p, s = _metrics(out, f, e)
            ps.append(p)
            ss.append(s)
    return sum(ps) / len(ps), sum(ss) / len(ss)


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
                qual = _metrics(
                    SSGIDenoiser(preset="quality", enable_temporal=False)(f0.noisy, f0.depth, f0.normal),
                    f0,
                    e,
                )
            seq_seed = _sequence(frames, SSGIDenoiser())
            seq_qual = _sequence(frames, SSGIDenoiser(preset="quality"))
            rows.append((name, spp, len(frames), noisy, seed, qual, seq_seed, seq_qual))
            print(
                name,
                spp,
                f"spatial {seed[0]:.2f} -> {qual[0]:.2f}  pipeline {seq_seed[0]:.2f} -> {seq_qual[0]:.2f}",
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
    times = {"seed": [], "quality": []}
    with torch.no_grad():
        seed(x, d, n)
        qual(x, d, n)
        for _ in range(repeats):  # interleaved, so load from other processes hits both alike
            for key, fn in (("seed", seed), ("quality", qual)):
                t0 = time.perf_counter()
                fn(x, d, n)
                times[key].append((time.perf_counter() - t0) * 1e3)
    return {k: (statistics.median(v), min(v)) for k, v in times.items()}


@app.command()
def main(frames: int = 8, repeats: int = 7, height: int = 540, width: int = 960) -> None:
    torch.manual_seed(0)
    rows = run_quality(frames)
    timing = run_timing(height, width, repeats)
    ratio_med = timing["quality"][0] / timing["seed"][0]
    ratio_min = timing["quality"][1] / timing["seed"][1]
    lines = [
        "# Quality preset vs seed (issue 7)",
        "",
        machine_header(),
        "",
        "Produced by `.venv/bin/python benchmarks/bench_quality.py`. PSNR (dB) / SSIM in display space against",
        "the ground truth. *spatial*: frame 0, seed blur vs the quality preset's spatial filter (no temporal).",
        f'*pipeline*: mean over the first {frames} frames of `SSGIDenoiser()` vs `SSGIDenoiser(preset="quality")`.',
        "",
        "| scene | spp | noisy | seed blur | quality filter | gain | seed pipeline | quality pipeline | gain |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, spp, nf, noisy, seed, qual, sseed, squal in rows:
        lines.append(
            f"| {name} | {spp} | {noisy[0]:.2f} / {noisy[1]:.3f} | {seed[0]:.2f} / {seed[1]:.3f} | "
            f"{qual[0]:.2f} / {qual[1]:.3f} | {qual[0] - seed[0]:+.2f} dB | {sseed[0]:.2f} / {sseed[1]:.3f} | "
            f"{squal[0]:.2f} / {squal[1]:.3f} | {squal[0] - sseed[0]:+.2f} dB |"
        )
    gains = [q[0] - s[0] for *_, s, q, _, _ in rows]
    pgains = [q[0] - s[0] for *_, s, q in rows]
    emitter = [r[5][0] - r[4][0] for r in rows if r[0] == "cornell" and r[1] == 2]
    lines += [
        "",
        f"Time of the spatial stage at {width}x{height} (float32, no_grad, {repeats} interleaved runs): seed blur "
        f"{timing['seed'][0]:.0f} ms median ({timing['seed'][1]:.0f} fastest), quality filter "
        f"{timing['quality'][0]:.0f} ms median ({timing['quality'][1]:.0f} fastest): "
        f"**{ratio_med:.2f}x** median, {ratio_min:.2f}x fastest-to-fastest.",
        "",
        "## Targets",
        "",
        f"- >= 4 dB over the seed blur on a scene with a visible emitter (cornell) at 2 spp: "
        f"{emitter[0]:+.2f} dB -> **{'met' if emitter[0] >= 4 else 'not met'}**.",
        f"- never worse than the seed blur by more than 0.2 dB (spatial, every scene and spp): worst "
        f"{min(gains):+.2f} dB -> **{'met' if min(gains) >= -0.2 else 'not met'}**; pipelines: worst "
        f"{min(pgains):+.2f} dB -> **{'met' if min(pgains) >= -0.2 else 'not met'}**.",
        f"- <= 4x the seed blur's time: {ratio_med:.2f}x -> **{'met' if ratio_med <= 4 else 'not met'}**.",
        "",
    ]
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "quality.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    app()
