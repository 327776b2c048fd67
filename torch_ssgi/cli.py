"""The ``torch-ssgi`` console script: ``demo``, ``denoise``, ``simulate``, ``render``, ``scenes``, ``bench``.

``torch-ssgi demo`` simulates a scene with known ground truth, denoises it with the passes the scene needs
(:meth:`SSGIDenoiser.for_scene`), and writes a PNG grid and a metrics table. ``torch-ssgi denoise`` runs the
denoiser on your own frames, streaming (:func:`torch_ssgi.sequence.denoise_sequence`): the ``.npz`` layout
of :mod:`torch_ssgi.io.npz` or OpenEXR frames from a renderer (:mod:`torch_ssgi.io.conventions`),
reprojecting when they carry motion. ``torch-ssgi simulate`` writes a scene in either form,
``torch-ssgi scenes`` lists the built-in scenes, and ``torch-ssgi bench`` runs the accuracy-vs-time study
(:mod:`torch_ssgi.study`).

User errors (missing files or keys, mismatched shapes, unknown scenes, bad options) print one line
``torch-ssgi: error: ...`` on stderr and exit with status 2; no traceback.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import re
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import torch
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from .bilateral import STRATEGIES
from .cli_options import DeviceOption, StrategyOption, denoise_options, fail, frame_progress, option_name
from .io.errors import FramesError
from .io.npz import write_frames
from .pipeline import SSGIDenoiser
from .scenes import (
    BUILTIN_SCENES,
    DEFAULT_SCENE,
    Scene,
    SceneError,
    SceneSimulator,
    builtin_scene,
    load_scene,
)
from .scenes.metrics import SequenceMetrics
from .scenes.preview import depth_panel, mask_panel, normal_panel, radiance_panel, save_grid
from .sequence import DenoiseSettings, SettingsError

__all__ = ["app", "main"]

EXIT_USER_ERROR = 2

app = typer.Typer(
    name="torch-ssgi",
    help="Denoise screen-space GI: edge-aware bilateral blur + temporal accumulation, on simulated scenes "
    "with known ground truth (demo) or on your own G-buffer frames (denoise).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

stdout = Console()
stderr = Console(stderr=True)


class UsageError(ValueError):
    """A bad option value, reported as one line."""


@contextmanager
def _user_errors() -> Iterator[None]:
    """Turns the errors a user can cause into one line on stderr and exit status 2."""
    try:
        yield
    except (SceneError, FramesError, UsageError) as err:
        _fail(str(err))
    except SettingsError as err:
        _fail(f"{option_name(err.field)}: {err.detail}")
    except OSError as err:  # e.g. an output folder that cannot be created
        _fail(f"{getattr(err, 'filename', None) or ''}: {err.strerror or err}".lstrip(": "))


def _fail(message: str) -> None:
    # One physical line: a rich Console would wrap long messages, so write plainly.
    fail(message)


def _device(name: str) -> torch.device:
    try:
        device = torch.device(name)
    except (RuntimeError, ValueError):
        raise UsageError(f"--device: expected a torch device such as cpu or cuda, got {name!r}") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise UsageError("--device: CUDA was asked for but is not available; use --device cpu")
    return device


def _strategy(name: str) -> str:
    if name not in STRATEGIES:
        raise UsageError(f"--strategy: expected one of {', '.join(STRATEGIES)}, got {name!r}")
    return name


def _size(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise UsageError(f"--size: expected WIDTHxHEIGHT such as 256x192, got {text!r}")
    return int(match.group(1)), int(match.group(2))


def _scene(spec: str, frames: int | None, size: str | None) -> Scene:
    scene = load_scene(spec)
    changes: dict = {}
    if frames is not None:
        changes["frames"] = frames
    wh = _size(size)
    if wh is not None:
        changes["width"], changes["height"] = wh
    if changes:
        try:
            scene = dataclasses.replace(scene, **changes)
        except SceneError as err:
            option = "--frames" if str(err).startswith("frames") else "--size"
            raise UsageError(f"{option}: {err}") from None
    return scene


def _progress() -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=stderr,
        transient=False,
    )


def _fmt(value: float | None, digits: int = 2, unit: str = "") -> str:
    if value is None:
        return "-"
    if math.isinf(value):
        return "inf" + unit
    return f"{value:.{digits}f}{unit}"


def _json_safe(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return "inf" if obj > 0 else ("-inf" if obj < 0 else "nan")
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def _mean_ms(samples: dict[str, list[float]]) -> dict[str, float]:
    """Mean per pass; the first frame (warm-up: allocation, lazy init) is left out when there are more."""
    return {
        k: sum(v[1:] if len(v) > 1 else v) / len(v[1:] if len(v) > 1 else v) for k, v in samples.items() if v
    }


def _metrics_tables(
    scene: Scene, summary: dict, pass_ms: dict[str, float], sim_ms: dict[str, float], passes: tuple[str, ...]
) -> list[Table]:
    quality = Table(
        title=f"{scene.name}: {summary['frames']} frames, {scene.width}x{scene.height}, "
        f"passes: {', '.join(passes) or 'none (identity)'}"
    )
    quality.add_column("metric")
    quality.add_column("noisy", justify="right")
    quality.add_column("denoised", justify="right")
    noisy, den = summary["noisy"], summary["denoised"]
    quality.add_row("PSNR (dB, mean)", _fmt(noisy["psnr"]), _fmt(den["psnr"]))
    quality.add_row("PSNR (dB, last frame)", _fmt(noisy["psnr_last"]), _fmt(den["psnr_last"]))
    quality.add_row("SSIM (mean)", _fmt(noisy["ssim"], 4), _fmt(den["ssim"], 4))
    quality.add_row(
        "temporal flicker (mean |d/dt| vs truth)", _fmt(noisy["flicker"], 4), _fmt(den["flicker"], 4)
    )

    cost = Table(
        title="cost (ms per frame)", caption="mean over frames; denoiser passes leave out the warm-up frame"
    )
    cost.add_column("stage")
    cost.add_column("ms", justify="right")
    for name, ms in pass_ms.items():
        cost.add_row(f"denoise: {name}", _fmt(ms, 3))
    if not pass_ms:
        cost.add_row("denoise: (no pass)", "0")
    for name, ms in sim_ms.items():
        cost.add_row(f"simulate: {name}", _fmt(ms, 3))
    return [quality, cost]


def _render_text(tables: list[Table]) -> str:
    console = Console(record=True, width=100, file=io.StringIO())
    for t in tables:
        console.print(t)
    return console.export_text()


SceneOption = Annotated[
    str,
    typer.Option(
        "--scene", "-s", help=(f"A built-in scene ({', '.join(BUILTIN_SCENES)}) or a .toml/.json scene file.")
    ),
]
FramesOption = Annotated[
    int | None,
    typer.Option("--frames", "-n", help="Frames to simulate (default: the scene's own).", show_default=False),
]
SizeOption = Annotated[
    str | None,
    typer.Option("--size", help="Override the image size, WIDTHxHEIGHT (e.g. 640x480).", show_default=False),
]


@app.command()
def demo(
    scene: SceneOption = DEFAULT_SCENE,
    frames: FramesOption = None,
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Folder for grid.png, metrics.json, metrics.txt.")
    ] = Path("demo_out"),
    size: SizeOption = None,
    device: DeviceOption = "cpu",
    strategy: StrategyOption = "auto",
) -> None:
    """Simulate a scene, denoise it with only the passes it needs, write a PNG grid and a metrics table.

    The grid (OUT/grid.png) shows the last frame: noisy / denoised / ground truth / depth / normals (and the
    disocclusion mask when the camera moves). Metrics (PSNR, SSIM via kornia.metrics, temporal flicker, ms
    per pass and per simulated effect) go to the terminal, OUT/metrics.txt and OUT/metrics.json.
    """
    with _user_errors():
        dev, strat = _device(device), _strategy(strategy)
        the_scene = _scene(scene, frames, size)
        simulator = SceneSimulator(the_scene, device=dev)
        denoiser = SSGIDenoiser.for_scene(the_scene, strategy=strat, time_passes=True)
        metrics = SequenceMetrics(("noisy", "denoised"))
        pass_samples: dict[str, list[float]] = {name: [] for name in denoiser.passes}
        last = None
        start = time.perf_counter()
        with _progress() as progress:
            task = progress.add_task(f"{the_scene.name}", total=the_scene.frames)
            with torch.inference_mode():
                for frame in simulator:
                    denoised = denoiser(frame.noisy, frame.depth, frame.normal, frame.motion)
                    for name, ms in denoiser.timings.items():
                        pass_samples[name].append(ms)
                    metrics.add(frame.clean, {"noisy": frame.noisy, "denoised": denoised}, frame.geometry)
                    last = (frame, denoised)
                    progress.advance(task)
        elapsed = time.perf_counter() - start
        frame, denoised = last
        summary = metrics.summary()
        pass_ms = _mean_ms(pass_samples)
        sim_ms = {k: v / the_scene.frames for k, v in simulator.timings_ms.items()}

        panels = [
            ("noisy", radiance_panel(frame.noisy, summary["exposure"])),
            ("denoised", radiance_panel(denoised, summary["exposure"])),
            ("ground truth", radiance_panel(frame.clean, summary["exposure"])),
            ("depth", depth_panel(frame.depth)),
            ("normals", normal_panel(frame.normal)),
        ]
        if frame.valid is not None:
            panels.append(("valid (not disoccluded)", mask_panel(frame.valid)))
        out.mkdir(parents=True, exist_ok=True)
        grid_path = save_grid(panels, out / "grid.png")
        tables = _metrics_tables(the_scene, summary, pass_ms, sim_ms, denoiser.passes)
        for table in tables:
            stdout.print(table)
        (out / "metrics.txt").write_text(_render_text(tables), encoding="utf-8")
        report = {
            "scene": the_scene.name,
            "width": the_scene.width,
            "height": the_scene.height,
            "frames": the_scene.frames,
            "effects": list(the_scene.effects.names),
            "passes": list(denoiser.passes),
            "device": str(dev),
            "strategy": strat,
            "metrics": summary,
            "ms_per_pass": pass_ms,
            "ms_per_simulated_stage": sim_ms,
            "wall_seconds": elapsed,
        }
        (out / "metrics.json").write_text(json.dumps(_json_safe(report), indent=2) + "\n", encoding="utf-8")
        stdout.print(f"wrote {grid_path}, {out / 'metrics.txt'}, {out / 'metrics.json'} ({elapsed:.1f} s)")


@app.command()
@denoise_options
def denoise(
    input: Annotated[
        Path,
        typer.Argument(
            help="An .npz file (radiance, depth, normal, optional motion: one frame (C, H, W) or a sequence "
            "(T, C, H, W)), an .exr file, a frame_####.exr pattern, or a folder of EXR frames (one "
            "multi-layer file per frame, or one file per pass per frame).",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            "-o",
            help="Output folder: denoised.npz (npz input) or one EXR per input frame under its own name (EXR "
            "input), and preview.png.",
            show_default=False,
        ),
    ],
    settings: DenoiseSettings,
) -> None:
    """Denoise your own frames, streaming: each frame is read, denoised and written before the next.

    npz input: OUT/denoised.npz (key 'denoised', the layout of 'radiance', float32). EXR input (Blender
    Cycles, Mitsuba 3 or plain channel names; see torch_ssgi.io.conventions): OUT/ gets one EXR per frame
    with the input file's name, the radiance layer's R, G, B replaced by the denoised colour, every other
    channel and the header copied. Both: OUT/preview.png (last frame: input / denoised / depth / normals).
    The history restarts at gaps in the frame numbers and at --cuts. Every file is written under a
    temporary name and renamed when complete.
    """
    from .sequence import denoise_sequence

    with _user_errors():
        with frame_progress(stderr) as progress:
            tasks = []  # added at the first frame: an input error ends before any bar is drawn

            def on_frame(p):
                if not tasks:
                    tasks.append(progress.add_task(f"denoise {input.name}", total=p.total, frame_ms=""))
                ms = f"{p.seconds * 1e3:.0f} ms/frame"
                progress.update(tasks[0], completed=p.index + 1, frame_ms=ms)

            result = denoise_sequence(input, out, settings, on_frame=on_frame)
        timing = ", ".join(f"{k} {v:.2f} ms" for k, v in result.ms_per_pass.items()) or "no pass (identity)"
        n_out = len(result.outputs)
        written = str(result.outputs[0]) if n_out == 1 else f"{n_out} files in {out}"
        resets = ""
        if result.resets:
            resets = f"; history restarted at frame(s) {', '.join(map(str, result.resets))}"
        stdout.print(
            f"denoised {result.frames} frame(s) {result.shape} in {result.seconds:.1f} s: {timing} per frame"
            f"{resets}; wrote {written}, {result.preview}",
            highlight=False,
            soft_wrap=True,
        )


@app.command()
def simulate(
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            "-o",
            help="The .npz file to write (--format npz), or the folder for frame_####.exr (--format exr).",
            show_default=False,
        ),
    ],
    scene: SceneOption = DEFAULT_SCENE,
    frames: FramesOption = None,
    size: SizeOption = None,
    format: Annotated[  # noqa: A002 - the option's name
        str,
        typer.Option(
            "--format",
            help="npz: one file in the layout `denoise` reads; exr: one multi-layer EXR per frame, laid "
            "out as Blender Cycles writes them (Combined, Depth, Normal, Vector, Diffuse Color, plus "
            "Reference: the ground truth).",
        ),
    ] = "npz",
) -> None:
    """Simulate a scene and write its frames as `torch-ssgi denoise` reads them.

    --format npz (always with a leading frame axis): radiance (the noisy signal), depth, normal, motion (if
    the camera moves), plus clean, albedo and valid (if the camera moves). --format exr: OUT/frame_0001.exr
    ... (numbered from 1, as Blender does), streamed frame by frame.
    """
    with _user_errors():
        if format not in ("npz", "exr"):
            raise UsageError(f"--format: expected npz or exr, got {format!r}")
        the_scene = _scene(scene, frames, size)
        if format == "exr":
            _simulate_exr(the_scene, out)
            return
        keys: dict[str, list[torch.Tensor]] = {}
        with _progress() as progress:
            task = progress.add_task(f"simulate {the_scene.name}", total=the_scene.frames)
            for frame in SceneSimulator(the_scene):
                for key, value in frame.npz_arrays().items():
                    keys.setdefault(key, []).append(value)
                progress.advance(task)
        path = out if out.suffix == ".npz" else out.with_suffix(".npz")
        write_frames(path, **{k: torch.cat(v) for k, v in keys.items()})
        stdout.print(
            f"wrote {path}: {the_scene.frames} frames {the_scene.width}x{the_scene.height}, "
            f"keys {', '.join(keys)}",
            highlight=False,
        )


def _simulate_exr(the_scene: Scene, out: Path) -> None:
    from .scenes.exr_export import write_exr_frames

    if out.suffix.lower() in (".npz", ".exr"):
        raise UsageError(f"--out: with --format exr, expected a folder for frame_####.exr, got {out}")
    with _progress() as progress:
        task = progress.add_task(f"simulate {the_scene.name}", total=the_scene.frames)
        write_exr_frames(the_scene, out, on_frame=lambda _: progress.advance(task))
    stdout.print(
        f"wrote {out}/frame_0001.exr ... frame_{the_scene.frames:04d}.exr: "
        f"{the_scene.width}x{the_scene.height}, layers ViewLayer.Combined, Depth, Normal, "
        + ("Vector, " if the_scene.is_moving else "")
        + "Diffuse Color, Reference (ground truth)",
        highlight=False,
        soft_wrap=True,
    )


@app.command("scenes")
def list_scenes() -> None:
    """List the built-in scenes and the effects each simulates."""
    with _user_errors():
        table = Table(title="built-in scenes (use with --scene NAME)")
        for column in ("name", "size", "frames", "effects", "description"):
            table.add_column(column)
        for name in BUILTIN_SCENES:
            s = builtin_scene(name)
            table.add_row(
                name + (" (default)" if name == DEFAULT_SCENE else ""),
                f"{s.width}x{s.height}",
                str(s.frames),
                ", ".join(s.effects.names) or "none",
                s.description,
            )
        stdout.print(table)


@app.command()
def bench(
    quick: Annotated[
        bool,
        typer.Option("--quick", help="A short subset: 512x512, fewer settings and frames, simulated scenes."),
    ] = False,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="Folder for accuracy_vs_time.md/.json and the PNG plots "
            "(default: the checkout's benchmarks/results, else ./bench_out).",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Run the accuracy-vs-time study (torch_ssgi.study): time, memory, error vs float64 and quality for
    every blur/temporal setting and the whole denoisers (both presets, Open Image Denoise), on the built-in
    scenes and the cached Mitsuba renders, with kornia and OpenCV peers and this machine's floors. The full
    run takes several minutes on 2 cores (benchmarks/results/accuracy_vs_time.md states its own duration);
    --quick writes *_quick.* files."""
    from . import study  # imported here: the study pulls in kornia, matplotlib and wgpu when it runs

    with _user_errors():
        study.run_study(study.quick_options() if quick else study.full_options(), out)


# `torch-ssgi render` (Mitsuba 3, the 'render' extra): the body lives in torch_ssgi.render.command.
from .render.command import render as _render_command  # noqa: E402

app.command("render")(_render_command)

# denoise-many: many sequences, locally or over Ray (torch_ssgi.batch.command holds the command).
from .batch.command import denoise_many  # noqa: E402 - registered after the commands above

app.command("denoise-many")(denoise_many)


def main() -> None:  # pragma: no cover - console entry point alias
    app()


if __name__ == "__main__":  # pragma: no cover
    app()
