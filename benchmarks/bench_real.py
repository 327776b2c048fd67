"""This project's filters against Open Image Denoise on real path-traced frames (Mitsuba 3 renders).

For every still scene (frame 0 of ``emitter``, ``cornell``, ``hard-cases``, ``textured``, ``glossy`` at 2 spp;
the last two were not used to tune the quality preset, ``benchmarks/sweep_quality.py``) rendered by
:func:`torch_ssgi.render.render_scene` (its on-disk cache: only what is missing is rendered):

* the noisy input, the seed blur (``SSGIDenoiser(enable_temporal=False)``), the quality preset's spatial
  filter (``SSGIDenoiser(preset="quality", enable_temporal=False)`` with the frame's albedo) and its
  ablations (no albedo; the filter as it was before the real renders: no emitter exclusion; the found
  emitters kept raw instead of their segment filtered among itself), and Open Image
  Denoise (:mod:`torch_ssgi.peers`) in its three qualities, colour only and with albedo + normal;
* PSNR in **display** space (the project's: exposure, Reinhard, gamma, ``torch_ssgi.scenes.metrics``), in
  **tonemap** space (Reinhard and gamma with no exposure: the metric of the issue's first table) and in
  **linear** HDR; SSIM (``kornia.metrics``) in display space;
* one PNG: noisy / seed / quality / OIDN high (albedo + normal) / reference, and below each a 4x crop
  around the brightest emitter.

For ``moving-camera`` (4 spp, its camera moving): per frame, the quality preset's spatial filter alone
against the whole quality pipeline fed the motion (its samples accumulated before the filter), the same
pipeline in the old order (filter, then accumulation) and the seed pipeline.

Time: at the render size and at 1920x1080 (the emitter frame scaled up, nearest), seed blur, quality
filter (before and now, on the default path and on the torch path: ``strategy="fused"``), OIDN fast and
high with albedo + normal, round-robin rounds in the same run, medians. The simulator's PSNR for the same
scenes is listed beside the renders' (where its noise differs).

Run: ``.venv/bin/python benchmarks/bench_real.py`` (``--reference-spp``, ``--moving-reference-spp``,
``--repeats``). Writes ``benchmarks/results/real_renders.md`` and ``benchmarks/results/real_<scene>.png``.
"""

from __future__ import annotations

import dataclasses
import statistics
import warnings

import kornia
import numpy as np
import torch
import torch.nn.functional as F
import typer
from _common import RESULTS, machine_header, write_result
from PIL import Image

from torch_ssgi import SSGIDenoiser
from torch_ssgi.benchtools import interleaved_rounds
from torch_ssgi.emitters import find_emitters
from torch_ssgi.peers import OIDN_QUALITIES, oidn_denoise
from torch_ssgi.render import LowReferenceWarning, render_scene
from torch_ssgi.render._mitsuba import versions as render_versions
from torch_ssgi.scenes import builtin_scene, simulate
from torch_ssgi.scenes.metrics import display, exposure_for, linear_psnr
from torch_ssgi.variance import luminance

app = typer.Typer(add_completion=False)
STILLS = ("emitter", "cornell", "hard-cases", "textured", "glossy")
STILL_SPP = 2
MOVING = "moving-camera"
MOVING_SPP = 4
MOVING_FRAMES = 8
EMITTER_SCENE = "emitter"
#: Crop (pixels) around the brightest emitter, shown 4x.
CROP = (48, 64)
ZOOM = 4


def _metrics(out, f):
    """``{disp, tone, lin, ssim}`` of ``out`` against ``f.clean``."""
    e = exposure_for(f.clean, f.geometry)
    a, b = display(out, e), display(f.clean, e)
    a1, b1 = display(out, 1.0), display(f.clean, 1.0)
    return {
        "disp": float(kornia.metrics.psnr(a, b, 1.0)),
        "tone": float(kornia.metrics.psnr(a1, b1, 1.0)),
        "lin": linear_psnr(out, f.clean),
        "ssim": float(kornia.metrics.ssim(a, b, 11).mean()),
    }


def _still_methods():
    """``{name: fn(frame) -> radiance}``: every method of the still-frame table, in its order."""

    def den(**kw):
        return SSGIDenoiser(enable_temporal=False, **kw)

    seed, quality = den(), den(preset="quality")
    before = den(preset="quality", emitters=False)
    raw = den(preset="quality", emitter_rim=False)
    methods = {
        "noisy": lambda f: f.noisy,
        "seed blur": lambda f: seed(f.noisy, f.depth, f.normal),
        "quality": lambda f: quality(f.noisy, f.depth, f.normal, albedo=f.albedo),
        "quality, no albedo": lambda f: quality(f.noisy, f.depth, f.normal),
        "quality before (no emitter exclusion, no albedo)": lambda f: before(f.noisy, f.depth, f.normal),
        "quality, emitters kept raw (no rim segment)": lambda f: raw(
            f.noisy, f.depth, f.normal, albedo=f.albedo
        ),
        "quality + firefly clamp": lambda f: den(preset="quality", firefly=True)(
            f.noisy, f.depth, f.normal, albedo=f.albedo
        ),
    }
    for q in OIDN_QUALITIES:
        methods[f"OIDN {q}, colour"] = lambda f, q=q: oidn_denoise(f.noisy, quality=q)
        methods[f"OIDN {q}, albedo + normal"] = lambda f, q=q: oidn_denoise(
            f.noisy, f.albedo, f.normal, quality=q
        )
    return methods


def _render(name, spp, frames, reference_spp):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LowReferenceWarning)
        return render_scene(builtin_scene(name), spp=spp, frames=frames, reference_spp=reference_spp)


def _rounds_ms(fns, repeats, block=1):
    rounds = interleaved_rounds(fns, repeats, block=block)
    return {k: statistics.median([t for r in v for t in r]) for k, v in rounds.items()}


def _timing_fns(f):
    seed = SSGIDenoiser(enable_temporal=False)
    quality = SSGIDenoiser(preset="quality", enable_temporal=False)
    before = SSGIDenoiser(preset="quality", enable_temporal=False, emitters=False)
    raw = SSGIDenoiser(preset="quality", enable_temporal=False, emitter_rim=False)
    # The measure: the torch path (strategy="fused" runs every stage on it), before and now.
    torch_now = SSGIDenoiser(preset="quality", enable_temporal=False, strategy="fused")
    torch_before = SSGIDenoiser(preset="quality", enable_temporal=False, emitters=False, strategy="fused")
    return {
        "seed blur": lambda: seed(f.noisy, f.depth, f.normal),
        "quality filter (before)": lambda: before(f.noisy, f.depth, f.normal),
        "quality filter (before), torch path": lambda: torch_before(f.noisy, f.depth, f.normal),
        "quality filter, torch path": lambda: torch_now(f.noisy, f.depth, f.normal, albedo=f.albedo),
        "quality filter, emitters kept raw": lambda: raw(f.noisy, f.depth, f.normal, albedo=f.albedo),
        "quality filter": lambda: quality(f.noisy, f.depth, f.normal, albedo=f.albedo),
        "find_emitters": lambda: find_emitters(f.noisy, f.depth, f.normal),
        "OIDN fast, albedo + normal": lambda: oidn_denoise(f.noisy, f.albedo, f.normal, quality="fast"),
        "OIDN high, albedo + normal": lambda: oidn_denoise(f.noisy, f.albedo, f.normal, quality="high"),
    }


def _scaled(f, H, W):
    """Frame ``f`` scaled (nearest) to ``H x W``: realistic content at another size, for timing."""

    def up(t):
        return F.interpolate(t.float(), size=(H, W), mode="nearest")

    return dataclasses.replace(
        f, noisy=up(f.noisy), depth=up(f.depth), normal=up(f.normal), albedo=up(f.albedo)
    )


def _png(name, f, images):
    """Saves ``real_<name>.png``: the images side by side, 4x crops around the brightest emitter below."""
    e = exposure_for(f.clean, f.geometry)
    tiles = [(display(t, e)[0].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8) for t in images]
    H, W = tiles[0].shape[:2]
    lum = luminance(f.clean)[0, 0]
    y, x = divmod(int(torch.argmax(torch.nan_to_num(lum, nan=0.0, posinf=0.0))), W)
    ch, cw = min(CROP[0], H), min(CROP[1], W)
    y0, x0 = min(max(0, y - ch // 2), H - ch), min(max(0, x - cw // 2), W - cw)
    crops = [np.kron(t[y0 : y0 + ch, x0 : x0 + cw], np.ones((ZOOM, ZOOM, 1), np.uint8)) for t in tiles]
    crops = [np.array(Image.fromarray(c).resize((W, W * ch // cw), Image.NEAREST)) for c in crops]
    sheet = np.concatenate([np.concatenate(tiles, axis=1), np.concatenate(crops, axis=1)], axis=0)
    img = Image.fromarray(sheet).quantize(
        colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )
    path = RESULTS / f"real_{name}.png"
    tmp = path.with_suffix(".tmp.png")
    img.save(tmp, optimize=True)
    tmp.replace(path)
    return path


def _simulated(name, spp):
    base = builtin_scene(name)
    noise = dataclasses.replace(base.effects.noise, spp=spp)
    scene = dataclasses.replace(base, frames=1, effects=dataclasses.replace(base.effects, noise=noise))
    f = simulate(scene)[0]
    with torch.no_grad():
        seed = SSGIDenoiser(enable_temporal=False)(f.noisy, f.depth, f.normal)
        quality = SSGIDenoiser(preset="quality", enable_temporal=False)(
            f.noisy, f.depth, f.normal, albedo=f.albedo
        )
    return {"noisy": _metrics(f.noisy, f), "seed blur": _metrics(seed, f), "quality": _metrics(quality, f)}


def run_moving(reference_spp):
    frames = _render(MOVING, MOVING_SPP, MOVING_FRAMES, reference_spp)
    spatial = SSGIDenoiser(preset="quality", enable_temporal=False)
    seed = SSGIDenoiser(enable_temporal=False)
    pipes = {
        "quality + motion": SSGIDenoiser(preset="quality"),
        "quality + motion, old order (filter, then accumulate)": SSGIDenoiser(
            preset="quality", accumulate_first=False
        ),
        "seed pipeline + motion": SSGIDenoiser(),
    }
    rows = []
    with torch.no_grad():
        for f in frames:
            row = {"noisy": _metrics(f.noisy, f), "seed blur": _metrics(seed(f.noisy, f.depth, f.normal), f)}
            row["quality spatial only"] = _metrics(spatial(f.noisy, f.depth, f.normal, albedo=f.albedo), f)
            for k, p in pipes.items():
                alb = {} if k.startswith("seed") else {"albedo": f.albedo}
                row[k] = _metrics(p(f.noisy, f.depth, f.normal, f.motion, **alb), f)
            rows.append(row)
            print("moving frame", f.index, {k: round(v["disp"], 2) for k, v in row.items()}, flush=True)
    return frames, rows


@app.command()
def main(
    reference_spp: int = 4096,
    moving_reference_spp: int = 1024,
    repeats: int = 5,
    repeats_1080: int = 3,
) -> None:
    torch.manual_seed(0)
    RESULTS.mkdir(exist_ok=True)
    methods = _still_methods()
    still = {}
    frames0 = {}
    for name in STILLS:
        f = _render(name, STILL_SPP, 1, reference_spp)[0]
        frames0[name] = f
        with torch.no_grad():
            outs = {k: fn(f) for k, fn in methods.items()}
        still[name] = {k: _metrics(v, f) for k, v in outs.items()}
        shown = ("noisy", "seed blur", "quality", "OIDN high, albedo + normal")
        _png(name, f, [*(outs[k] for k in shown), f.clean])
        print(name, {k: round(v["disp"], 2) for k, v in still[name].items()}, flush=True)
    mframes, moving = run_moving(moving_reference_spp)
    last = mframes[-1]
    with torch.no_grad():
        spatial = SSGIDenoiser(preset="quality", enable_temporal=False)(
            last.noisy, last.depth, last.normal, albedo=last.albedo
        )
        pipe = SSGIDenoiser(preset="quality")
        for f in mframes:
            q = pipe(f.noisy, f.depth, f.normal, f.motion, albedo=f.albedo)
        peer = oidn_denoise(last.noisy, last.albedo, last.normal)
        _png(MOVING, last, [last.noisy, spatial, q, peer, last.clean])
    f = frames0[EMITTER_SCENE]
    with torch.no_grad():
        t_small = _rounds_ms(_timing_fns(f), repeats)
        t_1080 = _rounds_ms(_timing_fns(_scaled(f, 1080, 1920)), repeats_1080)
    sim = {name: _simulated(name, STILL_SPP) for name in STILLS}
    sim[MOVING] = _simulated(MOVING, MOVING_SPP)
    write_results(
        still, moving, t_small, t_1080, sim, f, reference_spp, moving_reference_spp, repeats, repeats_1080
    )


def _fmt(m):
    return f"{m['disp']:.2f} / {m['tone']:.2f} / {m['lin']:.2f} / {m['ssim']:.3f}"


def _verdict(ok):
    return "**met**" if ok else "**NOT met**"


def write_results(still, moving, t_small, t_1080, sim, f, ref_spp, mref_spp, repeats, repeats_1080):
    H, W = f.noisy.shape[2:]
    rv = render_versions()
    lines = [
        "# Real path-traced frames: this project's filters vs Open Image Denoise",
        "",
        machine_header(
            {"renderer": ", ".join(f"{k} {v}" for k, v in rv.items()), "pyoidn": _pyoidn_version()}
        ),
        "",
        "Produced by `.venv/bin/python benchmarks/bench_real.py`. Frames rendered by `torch_ssgi.render` "
        f"(Mitsuba 3 path tracer, box pixel filter): stills `{'`, `'.join(STILLS)}` at {STILL_SPP} spp "
        f"(frame 0), reference {ref_spp} spp; `{MOVING}` at {MOVING_SPP} spp, {MOVING_FRAMES} frames, "
        f"reference {mref_spp} spp. Size {W}x{H}.",
        "Each cell: PSNR (dB) in **display** space (exposure, Reinhard, gamma) / in **tonemap** space "
        "(Reinhard, gamma, no exposure: the issue's first table) / in **linear** HDR / SSIM (display).",
        '*quality*: `SSGIDenoiser(preset="quality", enable_temporal=False)` with the albedo; OIDN: '
        "`torch_ssgi.peers.oidn_denoise` (HDR, `clean_aux=True` with albedo + normal).",
        "",
        "| method | " + " | ".join(still) + " |",
        "|---|" + "---|" * len(still),
    ]
    for k in next(iter(still.values())):
        lines.append(f"| {k} | " + " | ".join(_fmt(still[s][k]) for s in still) + " |")
    pngs = ", ".join(f"`real_{s}.png`" for s in (*still, MOVING))
    lines += [
        "",
        f"Images: {pngs} (noisy / seed blur / quality / OIDN high with albedo + normal / reference; below, "
        f"{ZOOM}x around the brightest emitter; for {MOVING}: its last frame, quality spatial only / quality "
        "+ motion in place of seed / quality).",
        "",
    ]
    lines += [f"## {MOVING} ({MOVING_SPP} spp), display PSNR per frame", ""]
    names = list(moving[0])
    lines += ["| frame | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for i, row in enumerate(moving):
        lines.append(f"| {i} | " + " | ".join(f"{row[k]['disp']:.2f}" for k in names) + " |")
    lines += [
        "",
        f"## Time (ms, median of {repeats} round-robin rounds at {W}x{H}, {repeats_1080} at 1920x1080)",
        "",
    ]
    lines += ["| method | " + f"{W}x{H} | 1920x1080 |", "|---|---|---|"]
    for k in t_small:
        lines.append(f"| {k} | {t_small[k]:.1f} | {t_1080[k]:.0f} |")
    lines += ["", "## Simulator vs renders (display PSNR, dB; simulator frame 0 at the same spp)", ""]
    lines += [
        "| scene | simulator noisy / seed / quality | render noisy / seed / quality / OIDN high a+n |",
        "|---|---|---|",
    ]
    real = {**{s: still[s] for s in still}}
    for s in sim:
        sm = sim[s]
        if s in real:
            r = real[s]
            rr = (
                f"{r['noisy']['disp']:.2f} / {r['seed blur']['disp']:.2f} / {r['quality']['disp']:.2f} / "
                f"{r['OIDN high, albedo + normal']['disp']:.2f}"
            )
        else:
            r = moving[0]
            rr = f"{r['noisy']['disp']:.2f} / - / {r['quality spatial only']['disp']:.2f} / - (frame 0)"
        lines.append(
            f"| {s} | {sm['noisy']['disp']:.2f} / {sm['seed blur']['disp']:.2f} / "
            f"{sm['quality']['disp']:.2f} | {rr} |"
        )
    # Targets.
    e = still[EMITTER_SCENE]
    gain = {sp: e["quality"][sp] - e["seed blur"][sp] for sp in ("disp", "tone")}
    worst = min(still[s]["quality"][sp] - still[s]["seed blur"][sp] for s in still for sp in ("disp",))
    worst_lin = min(still[s]["quality"]["lin"] - still[s]["seed blur"]["lin"] for s in still)
    worst_moving = min(
        min(
            r["quality spatial only"]["disp"] - r["seed blur"]["disp"],
            r["quality + motion"]["disp"] - r["seed pipeline + motion"]["disp"],
        )
        for r in moving
    )
    gap = statistics.mean(
        still[s]["OIDN high, albedo + normal"]["disp"] - still[s]["quality"]["disp"] for s in still
    )
    m_gain = [r["quality + motion"]["disp"] - r["quality spatial only"]["disp"] for r in moving]
    torch_now, torch_before = (
        t_1080["quality filter, torch path"],
        t_1080["quality filter (before), torch path"],
    )
    lines += [
        "",
        "## Targets",
        "",
        f"1. {EMITTER_SCENE}: quality >= +6 dB over the seed blur: display {gain['disp']:+.2f} dB -> "
        f"{_verdict(gain['disp'] >= 6)}; tonemap (the issue's metric) {gain['tone']:+.2f} dB -> "
        f"{_verdict(gain['tone'] >= 6)}.",
        "2. every still: quality never below the seed blur by more than 0.1 dB (display): worst "
        f"{worst:+.2f} dB "
        f"-> {_verdict(worst >= -0.1)}; moving frames (quality spatial vs seed blur, quality + motion vs the "
        "seed pipeline + motion): worst "
        f"{worst_moving:+.2f} dB -> {_verdict(worst_moving >= -0.1)}; stills in linear HDR: worst "
        f"{worst_lin:+.2f} dB -> {_verdict(worst_lin >= -0.1)}.",
        f"3. stills, mean gap to OIDN high with albedo + normal <= 2.5 dB (display): {gap:.2f} dB -> "
        f"{_verdict(gap <= 2.5)}.",
        f"4. {MOVING}: quality + motion >= +1.5 dB over its spatial filter alone by frame "
        f"{MOVING_FRAMES - 1}: "
        f"{m_gain[-1]:+.2f} dB -> {_verdict(m_gain[-1] >= 1.5)}; never below it: worst {min(m_gain):+.2f} dB "
        f"-> {_verdict(min(m_gain) >= 0)}.",
        "5. the quality filter's time per 1920x1080 frame on the torch path no worse than the code's "
        "before the real renders: measured against that commit's own tree, in alternating processes, by "
        "`benchmarks/bench_torch_path.py` (verdict in `benchmarks/results/torch_path.md`). In this run, "
        "what the emitter exclusion and the albedo add to today's filter (the same code with them off): "
        f"torch path {torch_now:.0f} ms vs {torch_before:.0f} ms, default path "
        f"{t_1080['quality filter']:.0f} ms vs {t_1080['quality filter (before)']:.0f} ms; "
        f"find_emitters <= 10 ms: {t_1080['find_emitters']:.1f} ms -> "
        f"{_verdict(t_1080['find_emitters'] <= 10)}.",
        "",
    ]
    write_result(RESULTS / "real_renders.md", "\n".join(lines))
    print("\n".join(lines))


def _pyoidn_version():
    try:
        from importlib.metadata import version

        return version("pyoidn")
    except Exception:  # noqa: BLE001 - a missing version is only a missing header line
        return "unknown"


if __name__ == "__main__":
    app()
