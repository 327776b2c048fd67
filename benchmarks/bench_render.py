"""Renders the built-in scenes with Mitsuba 3 into the render cache, and how long each took.

For each scene (in the order given): ``render_scene`` at the scene's size, ``--spp`` noisy frames
(``moving-camera`` at ``--moving-spp`` and ``--spp``, ``--moving-frames`` frames) and a ``--reference-spp``
reference, into the
default cache folder (``$TORCH_SSGI_RENDER_CACHE`` or ``~/.cache/torch_ssgi/renders``), so later runs of the
real-render benchmarks read them. Times are wall-clock per stage as measured by ``render_scene``; entries that
were already cached cost only their load (the table says how many entries were new). The machine is shared,
so the load average is printed with each row; the times are what this run took, not a speed claim.

Run: ``.venv/bin/python benchmarks/bench_render.py [--scenes emitter,cornell] [--reference-spp 4096]``.
Writes ``benchmarks/results/render_times.md`` after every scene (atomically).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import typer
from _common import RESULTS, machine_header, write_result

from torch_ssgi.render import default_cache_folder, render_scene
from torch_ssgi.render._mitsuba import versions
from torch_ssgi.scenes import builtin_scene

app = typer.Typer(add_completion=False)
ORDER = "emitter,cornell,moving-camera,textured,glossy,hard-cases"


@app.command()
def main(
    scenes: str = ORDER,
    spp: int = 2,
    moving_spp: int = 4,
    moving_frames: int = 8,
    reference_spp: int = 4096,
    out: Path = RESULTS / "render_times.md",
) -> None:
    folder = default_cache_folder()
    v = versions()
    header = machine_header({"mitsuba": v["mitsuba"], "drjit": v["drjit"], "variant": v["variant"]})
    rows: list[str] = []
    for name in scenes.split(","):
        scene = builtin_scene(name)
        frames = moving_frames if scene.is_moving else scene.frames
        for n in (moving_spp, spp) if scene.is_moving else (spp,):
            before = set(folder.glob("*.npz")) if folder.is_dir() else set()
            load = os.getloadavg()[0]
            start = time.perf_counter()
            result = render_scene(
                scene,
                spp=n,
                reference_spp=reference_spp,
                frames=frames,
                progress=lambda i, name=name: print(f"{name}: frame {i} done", flush=True),
            )
            wall = time.perf_counter() - start
            new = len(set(folder.glob("*.npz")) - before)
            stage = {
                k: sum(f.timings_ms.get(k, 0.0) for f in result) / 1e3
                for k in ("gbuffer", "reference", "noisy")
            }
            views = frames if scene.is_moving else 1
            rows.append(
                f"| {name} | {scene.width}x{scene.height} | {frames} | {n} | {reference_spp} | {wall:.1f} | "
                f"{stage['gbuffer']:.1f} | {stage['reference']:.1f} | {stage['reference'] / views:.1f} | "
                f"{stage['noisy']:.1f} | {stage['noisy'] / frames:.2f} | {new} | {load:.1f} |"
            )
            print(rows[-1], flush=True)
            table = "\n".join(
                [
                    "| scene | size | frames | spp | reference spp | wall s | G-buffer s | reference s "
                    "| reference s per view | noisy s | noisy s per frame | entries written meanwhile "
                    "| load avg |",
                    "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
                    *rows,
                ]
            )
            write_result(
                out,
                "# Mitsuba 3 renders of the built-in scenes (torch_ssgi.render)\n\n"
                f"{header}\n- cache folder: {folder}\n\n"
                "Path tracer max depth 6, box filter, independent sampler; G-buffer one sample per pixel "
                "centre (aov integrator); static scenes render one reference shared by their frames. "
                "Written by `benchmarks/bench_render.py`; 2 shared cores (load average per row), so the "
                "times are this run's, not a speed figure. An entry already in the cache costs its load "
                "only; entries written meanwhile counts every new file in the folder (other users of the "
                "cache included).\n\n" + table + "\n",
            )


if __name__ == "__main__":
    app()
