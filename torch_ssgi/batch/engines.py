"""The two engines of ``denoise-many``: ``local`` (this process, one sequence after another) and ``ray``.

Both run :func:`~torch_ssgi.batch.task.denoise_one` once per sequence that is not already done, with the same
torch thread count per task, so their outputs are bitwise equal. Ray does the scheduling, the retries and the
placement (no queue or pool of our own): each sequence is one ``ray.remote`` task asking for
``threads_per_task`` CPUs (and ``gpus_per_task`` GPUs), retried by Ray up to ``max_retries`` times when its
worker dies and when it raises :class:`~torch_ssgi.batch.task.TransientError`; any other error (a bad input)
fails that sequence at once, is reported, and the others go on. Without ``address`` a new local Ray
instance is started for the job and stopped after it; a process already connected to Ray (``ray.init``
called before) keeps its connection and the job's ``address`` and ``workers`` are not applied. The local
engine does not retry: a failure is recorded and the job goes on; a crash ends the job, and a rerun
resumes it.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from ..sequence import DenoiseSettings
from .manifest import SequenceSpec, is_pattern
from .task import CrashAfter, SequenceOutcome, TransientError, denoise_one, done_record

__all__ = ["ENGINES", "BatchOptions", "BatchReporter", "EngineError", "Failure", "Skipped", "run_engine"]

ENGINES = ("local", "ray")

RAY_EXTRA_HELP = "--engine ray needs Ray: pip install 'torch-ssgi[distributed]'"


class EngineError(ValueError):
    """A bad engine option (naming it), or an engine that cannot start (no Ray, no cluster at --address)."""


@dataclass(frozen=True)
class BatchOptions:
    """How to run the job.

    Attributes:
        engine: ``local`` or ``ray``.
        address: Ray only: a cluster to join (``auto``: the one ``ray start`` made on this machine); None
            starts a local Ray instance with ``workers * threads_per_task`` CPUs.
        workers: Ray without ``address`` only: sequences denoised at once (default: CPUs // threads).
        gpus_per_task: Ray only: GPUs each task asks for (needs ``--device cuda``).
        threads_per_task: torch threads per task, both engines (>= 1).
        max_retries: Ray only: how often a task whose worker died or that hit a transient error is run again.

    Raises:
        EngineError: a value out of range or an option the engine does not take, naming the option.

    Example:
        >>> BatchOptions(engine="ray", workers=2).threads_per_task
        1
        >>> BatchOptions(workers=2)
        Traceback (most recent call last):
        ...
        torch_ssgi.batch.engines.EngineError: --workers: only with --engine ray, got 2 with --engine local
    """

    engine: str = "local"
    address: str | None = None
    workers: int | None = None
    gpus_per_task: float = 0.0
    threads_per_task: int = 1
    max_retries: int = 3

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise EngineError(f"--engine: expected one of {', '.join(ENGINES)}, got {self.engine!r}")
        if self.threads_per_task < 1:
            raise EngineError(f"--threads-per-task: expected an integer >= 1, got {self.threads_per_task}")
        if self.workers is not None and self.workers < 1:
            raise EngineError(f"--workers: expected an integer >= 1, got {self.workers}")
        if self.gpus_per_task < 0:
            raise EngineError(f"--gpus-per-task: expected a number >= 0, got {self.gpus_per_task}")
        if self.max_retries < 0:
            raise EngineError(f"--max-retries: expected an integer >= 0, got {self.max_retries}")
        if self.engine == "local":
            for option, value in (
                ("--address", self.address),
                ("--workers", self.workers),
                ("--gpus-per-task", self.gpus_per_task or None),
            ):
                if value is not None:
                    raise EngineError(f"{option}: only with --engine ray, got {value} with --engine local")
        if self.address is not None and self.workers is not None:
            raise EngineError(
                f"--workers: sets the CPUs of a Ray instance this job starts; with --address {self.address} "
                "the cluster's own CPUs decide (leave --workers out)"
            )


@dataclass(frozen=True)
class Failure:
    """A sequence that failed: its input and the error (``Type: message``)."""

    name: str
    input: str
    error: str


@dataclass(frozen=True)
class Skipped:
    """A sequence already done with these settings (its marker's frame count)."""

    name: str
    input: str
    frames: int


class BatchReporter:
    """Progress callbacks of a job; the default does nothing (the CLI draws rich bars)."""

    def begin(self, total: int, skipped: Sequence[Skipped]) -> None:
        """The job starts: ``total`` sequences, of which ``skipped`` are done already."""

    def started(self, spec: SequenceSpec) -> None:
        """A sequence starts (local engine only: Ray tasks start on their own)."""

    def frame(self, spec: SequenceSpec, written: int) -> None:
        """``written`` frames of the sequence are written (local engine only)."""

    def finished(self, spec: SequenceSpec, outcome: SequenceOutcome | None, failure: Failure | None) -> None:
        """A sequence ended: one of ``outcome`` and ``failure`` is set."""


@dataclass
class EngineResult:
    done: list[SequenceOutcome] = field(default_factory=list)
    skipped: list[Skipped] = field(default_factory=list)
    failed: list[Failure] = field(default_factory=list)


def _error_text(err: BaseException) -> str:
    cause = err.__cause__ if isinstance(err, TransientError) and err.__cause__ is not None else err
    return f"{type(cause).__name__}: {' '.join(str(cause).split())}"


def _missing(spec: SequenceSpec) -> Failure | None:
    """A failure for an input that does not exist (patterns are left to the reader, which names them)."""
    if is_pattern(spec.input) or spec.input.exists():
        return None
    return Failure(spec.name, str(spec.input), f"FileNotFoundError: {spec.input}: input not found")


def _run_local(
    todo: list[SequenceSpec],
    out_root: Path,
    settings: DenoiseSettings,
    options: BatchOptions,
    reporter: BatchReporter,
    result: EngineResult,
    fault: CrashAfter | None,
) -> None:
    for spec in todo:
        reporter.started(spec)
        try:
            outcome = denoise_one(
                spec,
                out_root,
                settings,
                options.threads_per_task,
                on_frame=lambda written, spec=spec: reporter.frame(spec, written),
                fault=fault,
            )
        except Exception as err:  # the sequence fails; the job goes on
            failure = Failure(spec.name, str(spec.input), _error_text(err))
            result.failed.append(failure)
            reporter.finished(spec, None, failure)
        else:
            result.done.append(outcome)
            reporter.finished(spec, outcome, None)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise EngineError(RAY_EXTRA_HELP) from None
    return ray


@contextmanager
def _ray_session(options: BatchOptions) -> Iterator:
    """Yields the ``ray`` module connected (joined or started; a connection made before is kept), with the
    cluster checked to fit one task; disconnects at the end when it connected."""
    ray = _import_ray()
    connected = _start_ray(ray, options)
    try:
        _check_resources(ray, options)
        yield ray
    finally:
        if connected:
            ray.shutdown()


def _start_ray(ray, options: BatchOptions) -> bool:
    """Joins or starts Ray unless this process is connected already; True when this call connected."""
    if ray.is_initialized():
        return False
    kwargs: dict = {"include_dashboard": False, "logging_level": logging.WARNING}
    if options.address is None:
        # "local": a new instance even where RAY_ADDRESS is set or `ray start` runs (--address auto joins)
        workers = options.workers or max(1, (os.cpu_count() or 1) // options.threads_per_task)
        kwargs.update(address="local", num_cpus=workers * options.threads_per_task)
    else:
        kwargs["address"] = options.address
    try:
        ray.init(**kwargs)
    except (ConnectionError, ValueError, RuntimeError) as err:
        where = f"--address {options.address}" if options.address else "--engine ray"
        raise EngineError(f"{where}: cannot start or join Ray: {' '.join(str(err).split())}") from None
    return True


def _check_resources(ray, options: BatchOptions) -> None:
    resources = ray.cluster_resources()
    for option, key, want in (
        ("--threads-per-task", "CPU", options.threads_per_task),
        ("--gpus-per-task", "GPU", options.gpus_per_task),
    ):
        if want and resources.get(key, 0) < want:
            raise EngineError(
                f"{option}: each task asks for {want:g} {key}(s) but the Ray cluster has "
                f"{resources.get(key, 0):g}; a task could never start"
            )


def _run_ray(
    ray,
    todo: list[SequenceSpec],
    out_root: Path,
    settings: DenoiseSettings,
    options: BatchOptions,
    reporter: BatchReporter,
    result: EngineResult,
    fault: CrashAfter | None,
) -> None:
    task = ray.remote(denoise_one).options(
        num_cpus=options.threads_per_task,
        num_gpus=options.gpus_per_task,
        max_retries=options.max_retries,
        retry_exceptions=[TransientError],
    )
    refs = {
        task.remote(spec, out_root, settings, options.threads_per_task, fault=fault): spec for spec in todo
    }
    pending = list(refs)
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        for ref in ready:
            spec = refs[ref]
            try:
                outcome = ray.get(ref)
            except ray.exceptions.RayTaskError as err:  # the task raised: report the original error
                cause = err.cause if err.cause is not None else err
                failure = Failure(spec.name, str(spec.input), _error_text(cause))
            except ray.exceptions.RayError as err:  # its worker kept dying (retries spent), or Ray failed
                failure = Failure(
                    spec.name, str(spec.input), f"{type(err).__name__}: {' '.join(str(err).split())}"
                )
            else:
                result.done.append(outcome)
                reporter.finished(spec, outcome, None)
                continue
            result.failed.append(failure)
            reporter.finished(spec, None, failure)


def run_engine(
    specs: Sequence[SequenceSpec],
    out_root: Path,
    settings: DenoiseSettings,
    options: BatchOptions,
    reporter: BatchReporter | None = None,
    *,
    fault: CrashAfter | None = None,
) -> EngineResult:
    """Skips the sequences already done, reports missing inputs, and runs the rest on ``options.engine``.

    Ray is started (or joined) only when a sequence is left to do, and before anything is reported or
    written, so a Ray that cannot start leaves no trace.

    Returns:
        The done, skipped and failed sequences (done in the order they finished).

    Raises:
        EngineError: Ray is missing, cannot start or join ``options.address``, or lacks the resources of
            one task.
    """
    reporter = reporter or BatchReporter()
    out_root = Path(out_root).resolve()
    result = EngineResult()
    todo: list[SequenceSpec] = []
    for spec in specs:
        record = done_record(spec, out_root, settings)
        missing = _missing(spec)
        if missing is not None:
            result.failed.append(missing)
        elif record is not None:
            result.skipped.append(Skipped(spec.name, str(spec.input), int(record.get("frames", 0))))
        else:
            todo.append(spec)
    with ExitStack() as stack:
        ray = stack.enter_context(_ray_session(options)) if todo and options.engine == "ray" else None
        out_root.mkdir(parents=True, exist_ok=True)
        reporter.begin(len(specs), result.skipped)
        for failure in result.failed:
            reporter.finished(next(s for s in specs if s.name == failure.name), None, failure)
        if ray is not None:
            _run_ray(ray, todo, out_root, settings, options, reporter, result, fault)
        elif todo:
            _run_local(todo, out_root, settings, options, reporter, result, fault)
    return result
