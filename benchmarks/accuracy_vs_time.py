"""The accuracy-vs-time study: the thin script; the study itself is the package :mod:`torch_ssgi.study`.

Run: ``.venv/bin/python benchmarks/accuracy_vs_time.py [--quick | --smoke] [--out DIR]`` (the same as
``torch-ssgi bench``). The full run writes ``benchmarks/results/accuracy_vs_time.md``, ``.json``
and the plots ``accuracy_vs_time_{error,psnr,scaling}.png``: every blur and temporal setting, the whole
denoisers (``SSGIDenoiser`` presets with ``strategy="auto"``, Open Image Denoise) and the scenes, simulated
and, where the ``render`` extra is installed, Mitsuba renders (read from the render cache; a missing render is
rendered first, minutes each). ``--quick`` (512x512, the simulator's scenes) writes ``*_quick.*`` beside them;
``--smoke`` is the tests' configuration (seconds). ``--replot FILE.json`` rewrites the md and plots of a run.
Importable: ``run_study``, ``full_options``, ``quick_options``, ``smoke_options`` and the per-part runners are
re-exported from :mod:`torch_ssgi.study`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from torch_ssgi.study import (  # noqa: F401 - re-exported for importers of this script
    StudyOptions,
    full_options,
    measure_floors,
    quick_options,
    render,
    run_blur,
    run_quality,
    run_scaling,
    run_study,
    run_temporal,
    smoke_options,
)

app = typer.Typer(add_completion=False)


@app.command()
def main(
    quick: Annotated[bool, typer.Option("--quick", help="~2-minute subset")] = False,
    smoke: Annotated[
        bool, typer.Option("--smoke", help="the tests' tiny configuration (seconds; no timing value)")
    ] = False,
    out: Annotated[Path | None, typer.Option("--out", help="output folder")] = None,
    replot: Annotated[
        Path | None, typer.Option("--replot", help="re-render md + plots from a run's .json; no measuring")
    ] = None,
) -> None:
    if replot is not None:
        for path in render(replot, out):
            print(f"wrote {path}")
        return
    opts = smoke_options() if smoke else quick_options() if quick else full_options()
    flag = " --smoke" if smoke else " --quick" if quick else ""
    run_study(opts, out, command=f".venv/bin/python benchmarks/accuracy_vs_time.py{flag}")


if __name__ == "__main__":
    app()
