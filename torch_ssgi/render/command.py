"""``torch-ssgi render``: path-trace a scene with Mitsuba 3, write it in the ``torch-ssgi simulate`` layout.

The keys, shapes and conventions are ``simulate``'s (always a leading frame axis): ``radiance`` (the noisy
render), ``depth`` (linear view depth), ``normal``, ``clean`` (the reference), ``albedo``, and for a moving
camera ``motion`` and ``valid``, and with ``--emission`` the directly seen ``emission`` of each noisy frame;
so ``torch-ssgi denoise`` and the benchmarks read either. Registered in
:mod:`torch_ssgi.cli` (this module holds the body; the CLI's helpers are imported when it runs).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Annotated

import typer

from ..scenes import BUILTIN_SCENES, DEFAULT_SCENE

__all__ = ["RENDERERS", "render"]

RENDERERS = ("mitsuba",)


def render(
    out: Annotated[Path, typer.Option("--out", "-o", help="The .npz file to write.", show_default=False)],
    scene: Annotated[
        str,
        typer.Option(
            "--scene",
            "-s",
            help=f"A built-in scene ({', '.join(BUILTIN_SCENES)}) or a .toml/.json scene file.",
        ),
    ] = DEFAULT_SCENE,
    renderer: Annotated[
        str, typer.Option("--renderer", help="The renderer: mitsuba (Mitsuba 3).")
    ] = "mitsuba",
    spp: Annotated[int, typer.Option("--spp", help="Samples per pixel of the noisy radiance.")] = 2,
    reference_spp: Annotated[
        int, typer.Option("--reference-spp", help="Samples per pixel of the clean reference (>= 4096).")
    ] = 4096,
    frames: Annotated[
        int | None,
        typer.Option("--frames", "-n", help="Frames (default: the scene's own).", show_default=False),
    ] = None,
    size: Annotated[
        str | None,
        typer.Option(
            "--size", help="Override the image size, WIDTHxHEIGHT (e.g. 640x480).", show_default=False
        ),
    ] = None,
    seed: Annotated[
        int | None,
        typer.Option("--seed", help="Base seed (default: the scene's noise seed).", show_default=False),
    ] = None,
    emission: Annotated[
        bool,
        typer.Option(
            "--emission/--no-emission",
            help="Also write 'emission': the directly seen emitted light of each noisy frame (same samples).",
        ),
    ] = False,
    cache: Annotated[
        bool,
        typer.Option(
            "--cache/--no-cache",
            help="Use the render cache ($TORCH_SSGI_RENDER_CACHE, else ~/.cache/torch_ssgi/renders).",
        ),
    ] = True,
) -> None:
    """Path-trace a scene with Mitsuba 3 (the 'render' extra) and write its frames in the layout of
    `torch-ssgi simulate`: radiance (noisy, --spp), clean (reference, --reference-spp), depth, normal,
    albedo, and motion and valid when the camera moves. Renders are cached."""
    import torch

    from .. import cli
    from ..scenes.frames_npz import write_frames
    from . import LowReferenceWarning, RendererUnavailable, render_scene
    from ._mitsuba import load_mitsuba

    with cli._user_errors():
        if renderer not in RENDERERS:
            raise cli.UsageError(f"--renderer: expected one of {', '.join(RENDERERS)}, got {renderer!r}")
        for option, value in (("--spp", spp), ("--reference-spp", reference_spp)):
            if not 1 <= value <= 1 << 20:
                raise cli.UsageError(f"{option}: expected an int in [1, 1048576], got {value}")
        if seed is not None and not 0 <= seed < 1 << 31:
            raise cli.UsageError(f"--seed: expected an int in [0, 2147483647], got {seed}")
        the_scene = cli._scene(scene, frames, size)
        try:
            load_mitsuba()  # before the progress bar, so a missing renderer is one line
        except RendererUnavailable as err:
            raise cli.UsageError(f"--renderer mitsuba: {err}") from None
        keys: dict[str, list[torch.Tensor]] = {}
        with cli._progress() as progress, warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", LowReferenceWarning)
            task = progress.add_task(f"render {the_scene.name}", total=the_scene.frames)
            frames_out = render_scene(
                the_scene,
                spp=spp,
                reference_spp=reference_spp,
                seed=seed,
                cache=cache,
                emission=emission,
                progress=lambda _: progress.advance(task),
            )
        for w in caught:
            cli.stderr.print(f"torch-ssgi: warning: {w.message}", highlight=False, soft_wrap=True)
        for frame in frames_out:
            for key, value in frame.npz_arrays().items():
                keys.setdefault(key, []).append(value)
        path = out if out.suffix == ".npz" else out.with_suffix(".npz")
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")  # atomic: write, then rename
        try:
            write_frames(tmp, **{k: torch.cat(v) for k, v in keys.items()})
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        ms = {k: sum(f.timings_ms.get(k, 0.0) for f in frames_out) for k in ("gbuffer", "reference", "noisy")}
        cli.stdout.print(
            f"wrote {path}: {the_scene.frames} frames {the_scene.width}x{the_scene.height}, "
            f"keys {', '.join(keys)} (render s: "
            + ", ".join(f"{k} {v / 1e3:.1f}" for k, v in ms.items())
            + ")",
            highlight=False,
        )
