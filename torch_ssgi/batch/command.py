"""The ``torch-ssgi denoise-many`` command (registered in :mod:`torch_ssgi.cli`): its options, progress and
exit codes. The work is :func:`torch_ssgi.batch.run_job`.

Exit status: 0 when every sequence is done or skipped, 1 when one failed (``DIR/summary.json`` says which
and why), 2 for a usage error found before any work (a bad option, an unreadable manifest, two inputs with
one name), printed as one line ``torch-ssgi: error: ...``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated

import torch
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from ..cli_options import denoise_options, fail
from ..sequence import DenoiseSettings
from .engines import ENGINES, BatchOptions, BatchReporter, EngineError, Failure, Skipped
from .job import SUMMARY_FILE, run_job
from .manifest import ManifestError, SequenceSpec, read_manifest
from .task import SequenceOutcome

__all__ = ["denoise_many"]


class _RichReporter(BatchReporter):
    """One bar over the sequences, one over the frames of the running sequence (local engine), and a line
    per finished sequence."""

    def __init__(self, progress: Progress) -> None:
        self.progress = progress
        self.overall: TaskID | None = None
        self.frames: TaskID | None = None

    def begin(self, total: int, skipped: Sequence[Skipped]) -> None:
        self.overall = self.progress.add_task("sequences", total=total, completed=len(skipped))
        if skipped:
            self.progress.console.print(
                f"skipped {len(skipped)} sequence(s) already done with these settings", highlight=False
            )

    def started(self, spec: SequenceSpec) -> None:
        self.frames = self.progress.add_task(f"  {spec.name}", total=None)

    def frame(self, spec: SequenceSpec, written: int) -> None:
        if self.frames is not None:
            self.progress.update(self.frames, completed=written)

    def finished(self, spec: SequenceSpec, outcome: SequenceOutcome | None, failure: Failure | None) -> None:
        if self.frames is not None:
            self.progress.remove_task(self.frames)
            self.frames = None
        if outcome is not None:
            line = f"[green]done[/] {spec.name}: {outcome.frames} frame(s) in {outcome.seconds:.1f} s"
        else:
            line = f"[red]failed[/] {spec.name} ({spec.input}): {failure.error}"
        self.progress.console.print(line, highlight=False, soft_wrap=True)
        self.progress.advance(self.overall)


def _check_devices(settings: DenoiseSettings, options: BatchOptions) -> None:
    """The device and GPU options fit together, and CUDA exists where this machine is the one to run."""
    cuda = torch.device(settings.device).type == "cuda" if settings.device else False
    if options.gpus_per_task and not cuda:
        fail(f"--gpus-per-task: {options.gpus_per_task:g} GPU(s) per task need --device cuda")
    if cuda and options.engine == "ray" and not options.gpus_per_task:
        fail(
            "--device cuda on Ray needs --gpus-per-task (e.g. 1): Ray hides the GPUs from tasks that "
            "ask for none"
        )
    if cuda and options.address is None and not torch.cuda.is_available():
        fail("--device: CUDA was asked for but is not available; use --device cpu")


@denoise_options
def denoise_many(
    manifest: Annotated[
        Path,
        typer.Argument(
            help="A text file with one input per line (an .npz file, an EXR folder or a frame_####.exr "
            'pattern; \'#\' starts a comment) or a JSON list of {"input": PATH, "name": NAME}. Relative '
            "paths are relative to the manifest's folder.",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            "-o",
            help="Job folder: DIR/NAME/ per sequence (what denoise --out DIR/NAME writes, plus done.json) "
            "and DIR/summary.json.",
            show_default=False,
        ),
    ],
    settings: DenoiseSettings,
    engine: Annotated[
        str, typer.Option("--engine", help=f"{' or '.join(ENGINES)}: this process, or Ray tasks.")
    ] = "local",
    address: Annotated[
        str | None,
        typer.Option(
            "--address",
            help="Ray: join this cluster ('auto': the one `ray start --head` made here). Default: start a "
            "Ray instance on this machine.",
            show_default=False,
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers",
            help="Ray without --address: sequences at once (default: CPUs // --threads-per-task).",
            show_default=False,
        ),
    ] = None,
    gpus_per_task: Annotated[
        float, typer.Option("--gpus-per-task", help="Ray: GPUs each task asks for (with --device cuda).")
    ] = 0.0,
    threads_per_task: Annotated[
        int,
        typer.Option("--threads-per-task", help="torch threads per sequence, both engines (same outputs)."),
    ] = 1,
    max_retries: Annotated[
        int,
        typer.Option("--max-retries", help="Ray: reruns of a task whose worker died or hit an I/O hiccup."),
    ] = 3,
) -> None:
    """Denoise many sequences, each into DIR/NAME/, locally or over Ray; a rerun resumes.

    Each sequence is one task denoising it from its first frame; it is marked done (DIR/NAME/done.json,
    recording the settings) only when all its frames are written. A rerun skips the sequences done with the
    same settings and redoes the others. A bad input fails its sequence only. DIR/summary.json lists done,
    skipped and failed sequences (with the input and error), frames and seconds; the exit status is 1 when
    a sequence failed.
    """
    try:
        options = BatchOptions(engine, address, workers, gpus_per_task, threads_per_task, max_retries)
        _check_devices(settings, options)
        specs = read_manifest(manifest)
        console = Console(stderr=True)
        columns = (
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
        )
        with Progress(*columns, console=console, transient=False) as progress:
            summary = run_job(specs, out, settings, options, _RichReporter(progress), manifest_path=manifest)
    except (ManifestError, EngineError) as err:
        fail(str(err))
    except OSError as err:  # e.g. a --out folder that cannot be created
        fail(f"{getattr(err, 'filename', None) or ''}: {err.strerror or err}".lstrip(": "))
    data = summary.to_dict()
    frames = data["frames"]
    typer.echo(
        f"{len(data['done'])} done ({frames['denoised']} frames), {len(data['skipped'])} skipped, "
        f"{len(data['failed'])} failed in {data['seconds']:.1f} s; wrote {Path(out) / SUMMARY_FILE}"
    )
    raise typer.Exit(summary.exit_code)
