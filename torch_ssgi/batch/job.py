"""A whole ``denoise-many`` job: read the manifest, run the engine, write ``DIR/summary.json``."""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from .._version import __version__
from ..io.atomic import write_json_atomic
from ..sequence import DenoiseSettings
from .engines import BatchOptions, BatchReporter, EngineResult, run_engine
from .manifest import SequenceSpec, read_manifest
from .task import CrashAfter

__all__ = ["SUMMARY_FILE", "JobSummary", "run_job"]

SUMMARY_FILE = "summary.json"


@dataclass(frozen=True)
class JobSummary:
    """What a job did; :meth:`to_dict` is the content of ``DIR/summary.json``.

    Attributes:
        result: the done, skipped and failed sequences.
        seconds: the job's wall time; options, settings: how it ran; manifest: the manifest file or None.
    """

    result: EngineResult
    seconds: float
    options: BatchOptions
    settings: DenoiseSettings
    manifest: str | None

    @property
    def ok(self) -> bool:
        """True when no sequence failed (exit code 0)."""
        return not self.result.failed

    @property
    def exit_code(self) -> int:
        return 0 if self.ok else 1

    def to_dict(self) -> dict:
        done, skipped, failed = self.result.done, self.result.skipped, self.result.failed
        frames_done = sum(o.frames for o in done)
        return {
            "manifest": self.manifest,
            "engine": self.options.engine,
            "options": asdict(self.options),
            "settings": json.loads(json.dumps(self.settings.to_dict())),
            "sequences": len(done) + len(skipped) + len(failed),
            "done": [
                {"name": o.name, "input": o.input, "frames": o.frames, "seconds": round(o.seconds, 3)}
                for o in done
            ],
            "skipped": [{"name": s.name, "input": s.input, "frames": s.frames} for s in skipped],
            "failed": [{"name": f.name, "input": f.input, "error": f.error} for f in failed],
            "frames": {"denoised": frames_done, "skipped": sum(s.frames for s in skipped)},
            "seconds": round(self.seconds, 3),
            "frames_per_second": round(frames_done / self.seconds, 3) if self.seconds > 0 else None,
            "torch_ssgi": __version__,
        }


def run_job(
    manifest: str | Path | list[SequenceSpec],
    out: str | Path,
    settings: DenoiseSettings,
    options: BatchOptions | None = None,
    reporter: BatchReporter | None = None,
    *,
    manifest_path: str | Path | None = None,
    fault: CrashAfter | None = None,
) -> JobSummary:
    """Denoises every sequence of ``manifest`` into ``out/NAME/`` and writes ``out/summary.json``.

    Args:
        manifest: a manifest file (see :mod:`torch_ssgi.batch.manifest`) or its parsed specs.
        out: the job folder (created).
        settings: the denoiser settings, the same for every sequence.
        options: the engine and its resources (default: local, one torch thread per task).
        reporter: progress callbacks.
        manifest_path: the manifest file the specs came from, for the summary (when ``manifest`` is specs).
        fault: a test fault (:class:`~torch_ssgi.batch.task.CrashAfter`).

    Returns:
        The summary (``exit_code`` 0 when nothing failed, else 1).

    Raises:
        ManifestError: an unreadable or malformed manifest, or two inputs with one name (before any work).
        EngineError: the engine cannot start or its options do not fit it.

    Example:
        >>> import tempfile, pathlib, numpy as np
        >>> folder = pathlib.Path(tempfile.mkdtemp())
        >>> np.savez(folder / "a.npz", radiance=np.ones((2, 3, 8, 8)), depth=np.ones((2, 8, 8)),
        ...          normal=np.ones((2, 3, 8, 8)))
        >>> _ = (folder / "jobs.txt").write_text("a.npz\\n")
        >>> summary = run_job(folder / "jobs.txt", folder / "out", DenoiseSettings())
        >>> summary.exit_code, [d["name"] for d in summary.to_dict()["done"]]
        (0, ['a'])
        >>> run_job(folder / "jobs.txt", folder / "out", DenoiseSettings()).to_dict()["skipped"][0]["name"]
        'a'
    """
    options = options or BatchOptions()
    specs = manifest if isinstance(manifest, list) else read_manifest(manifest)
    source = manifest_path if isinstance(manifest, list) else manifest
    out = Path(out)
    start = time.perf_counter()
    result = run_engine(specs, out, settings, options, reporter, fault=fault)
    summary = JobSummary(
        result,
        time.perf_counter() - start,
        options,
        settings,
        None if source is None else str(Path(source).resolve()),
    )
    write_json_atomic(out / SUMMARY_FILE, summary.to_dict())
    return summary
