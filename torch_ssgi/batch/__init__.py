"""Many sequences at once: ``torch-ssgi denoise-many`` on this process (``local``) or on Ray (``ray``).

:func:`run_job` reads a manifest (:mod:`~torch_ssgi.batch.manifest`), denoises every sequence that is not
already done into ``DIR/NAME/`` with :func:`torch_ssgi.sequence.denoise_sequence` (one task per sequence,
:mod:`~torch_ssgi.batch.task`), on the engine of :class:`BatchOptions` (:mod:`~torch_ssgi.batch.engines`),
and writes ``DIR/summary.json`` (:mod:`~torch_ssgi.batch.job`). Ray is imported only by the ``ray`` engine
(extra ``distributed``).
"""

from .engines import ENGINES, BatchOptions, BatchReporter, EngineError, Failure, Skipped
from .job import SUMMARY_FILE, JobSummary, run_job
from .manifest import ManifestError, SequenceSpec, default_name, read_manifest
from .task import DONE_MARKER, CrashAfter, SequenceOutcome, TransientError, denoise_one, done_record

__all__ = [
    "DONE_MARKER",
    "ENGINES",
    "SUMMARY_FILE",
    "BatchOptions",
    "BatchReporter",
    "CrashAfter",
    "EngineError",
    "Failure",
    "JobSummary",
    "ManifestError",
    "SequenceOutcome",
    "SequenceSpec",
    "Skipped",
    "TransientError",
    "default_name",
    "denoise_one",
    "done_record",
    "read_manifest",
    "run_job",
]
