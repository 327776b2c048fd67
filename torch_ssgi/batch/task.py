"""The task for one sequence, the same function in both engines: denoise it from its first frame, then mark it
done.

Nothing lost, nothing twice: every frame is written atomically by :func:`torch_ssgi.sequence.denoise_sequence`
(temporary name + rename), and the done marker ``DIR/NAME/done.json`` (the input, the settings, the frame
count and the output files) is written atomically **only after all frames are**. A task that dies part-way
leaves no marker, so it is run again from the first frame (the temporal history is per sequence), rewriting
the frames it had written under the same names. A rerun skips a sequence whose marker records the same input
and settings and redoes one whose marker records others (the old marker is removed first, so a crash while
redoing never leaves a marker that claims the new settings); the files the old marker lists and the redo
did not write again (a sequence that lost frames) are removed after it.
"""

from __future__ import annotations

import errno
import json
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

from .._version import __version__
from ..io.atomic import write_json_atomic
from ..sequence import DenoiseSettings, FrameProgress, denoise_sequence
from .manifest import SequenceSpec

__all__ = [
    "DONE_MARKER",
    "CrashAfter",
    "SequenceOutcome",
    "TransientError",
    "denoise_one",
    "done_record",
]

#: The marker file in each sequence's folder.
DONE_MARKER = "done.json"
MARKER_FORMAT = 1

#: errno values of I/O errors worth retrying (network file systems, busy devices); any other error is the
#: input's or the setup's and fails at once.
TRANSIENT_ERRNOS = frozenset(
    getattr(errno, name)
    for name in ("EIO", "EAGAIN", "EBUSY", "EINTR", "ESTALE", "ETIMEDOUT", "ECONNRESET", "ECONNABORTED")
    if hasattr(errno, name)
)


class TransientError(RuntimeError):
    """An error worth retrying (an I/O hiccup, a lost connection), raised by the task from the original."""


@dataclass(frozen=True)
class SequenceOutcome:
    """What one finished task did.

    Attributes:
        name, input: the sequence (see :class:`~torch_ssgi.batch.manifest.SequenceSpec`).
        frames: frames denoised; seconds: the task's wall time (read, denoise, write).
        outputs: the files written, relative to the sequence folder.
    """

    name: str
    input: str
    frames: int
    seconds: float
    outputs: tuple[str, ...]


@dataclass(frozen=True)
class CrashAfter:
    """A fault for tests: the task of sequence ``name`` ends its process (``os._exit``) right after frame
    ``frame`` (0-based) is written, on its first attempt only: the attempt creates ``marker`` first, so the
    retry (which finds it) runs through. ``io_error=True``: it raises ``OSError(EIO)`` instead (a transient
    error, retried by Ray)."""

    name: str
    frame: int
    marker: Path
    io_error: bool = False


def _settings_json(settings: DenoiseSettings) -> dict:
    """The settings as the marker stores them (a JSON round trip: tuples become lists)."""
    return json.loads(json.dumps(settings.to_dict()))


def _marker_path(out_root: Path, spec: SequenceSpec) -> Path:
    return Path(out_root) / spec.name / DONE_MARKER


def done_record(spec: SequenceSpec, out_root: Path, settings: DenoiseSettings) -> dict | None:
    """The sequence's done marker when it records this input and these settings, else None (no marker, an
    unreadable one, or other input or settings: the sequence is to be redone)."""
    try:
        record = json.loads(_marker_path(out_root, spec).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("format") != MARKER_FORMAT:
        return None
    same = record.get("input") == str(spec.input) and record.get("settings") == _settings_json(settings)
    return record if same else None


#: The temporary names of :func:`torch_ssgi.io.atomic.temp_beside` (``.STEM.XXXXXXXX.tmp.SUFFIX``).
_TEMP_NAME = re.compile(r"\..*\.[A-Za-z0-9_]{8}\.tmp(\.[A-Za-z0-9]+)?")


def _remove_stale_temps(folder: Path) -> None:
    """Removes the temporary files a killed attempt left in ``folder`` (a live writer renames its own)."""
    for path in folder.iterdir():
        if _TEMP_NAME.fullmatch(path.name) and path.is_file():
            path.unlink(missing_ok=True)


def _recorded_outputs(marker: Path) -> set[str]:
    """The output names a (previous) marker lists, only plain names inside the folder; empty if none."""
    try:
        record = json.loads(marker.read_text(encoding="utf-8"))
        names = record.get("outputs", []) if isinstance(record, dict) else []
    except (OSError, ValueError):
        return set()
    return {
        n
        for n in names
        if isinstance(n, str) and n not in ("", ".", "..", DONE_MARKER) and "/" not in n and "\\" not in n
    }


def _relative(paths, folder: Path) -> tuple[str, ...]:
    out = []
    for p in paths:
        p = Path(p)
        try:
            out.append(str(p.resolve().relative_to(folder.resolve())))
        except ValueError:
            out.append(str(p))
    return tuple(out)


def denoise_one(
    spec: SequenceSpec,
    out_root: Path,
    settings: DenoiseSettings,
    threads: int,
    *,
    on_frame: Callable[[int], None] | None = None,
    fault: CrashAfter | None = None,
) -> SequenceOutcome:
    """Denoises one sequence into ``out_root / spec.name`` and marks it done.

    Runs with ``threads`` torch threads (the same in both engines, so their outputs are bitwise equal) and
    puts the previous count back afterwards.

    Args:
        spec: the sequence.
        out_root: the job's ``--out`` folder.
        settings: the denoiser settings (recorded in the marker).
        threads: torch threads for this task (>= 1).
        on_frame: called with the number of frames written so far, after each frame (progress).
        fault: a test fault (see :class:`CrashAfter`); None in real jobs.

    Returns:
        The outcome: frames, seconds, outputs.

    Raises:
        TransientError: an I/O error worth retrying (the original is its ``__cause__``).
        FramesError, ValueError, OSError: anything else; the input or the setup is at fault.

    Example:
        >>> import tempfile, numpy as np
        >>> folder = Path(tempfile.mkdtemp())
        >>> np.savez(folder / "a.npz", radiance=np.ones((2, 3, 8, 8)), depth=np.ones((2, 8, 8)),
        ...          normal=np.ones((2, 3, 8, 8)))
        >>> spec = SequenceSpec("a", folder / "a.npz", "jobs.txt:1")
        >>> outcome = denoise_one(spec, folder / "out", DenoiseSettings(), threads=1)
        >>> outcome.frames, outcome.outputs, done_record(spec, folder / "out", DenoiseSettings())["frames"]
        (2, ('denoised.npz', 'preview.png'), 2)
    """
    folder = Path(out_root) / spec.name
    marker = folder / DONE_MARKER
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    start = time.perf_counter()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        old_outputs = _recorded_outputs(marker)
        marker.unlink(missing_ok=True)  # other settings, or a stale marker: not done until redone
        _remove_stale_temps(folder)
        written = 0

        def frame_written(progress: FrameProgress) -> None:
            nonlocal written
            written = progress.index + 1
            if fault is not None and fault.name == spec.name and written == fault.frame + 1:
                if not fault.marker.exists():
                    fault.marker.write_text(f"crashed after frame {fault.frame}\n", encoding="utf-8")
                    if fault.io_error:
                        raise OSError(errno.EIO, "injected I/O error", str(spec.input))
                    os._exit(70)
            if on_frame is not None:
                on_frame(written)

        result = denoise_sequence(spec.input, folder, settings, on_frame=frame_written)
    except OSError as err:
        if err.errno in TRANSIENT_ERRNOS or isinstance(err, (TimeoutError, ConnectionError)):
            raise TransientError(f"{spec.input}: {err}") from err
        raise
    finally:
        torch.set_num_threads(previous_threads)
    seconds = time.perf_counter() - start
    outputs = _relative((*result.outputs, result.preview), folder)
    for name in old_outputs - set(outputs):  # a previous run's file this run did not write (fewer frames)
        if (folder / name).is_file():
            (folder / name).unlink()
    outcome = SequenceOutcome(spec.name, str(spec.input), int(result.frames), seconds, outputs)
    write_json_atomic(
        marker,
        {
            "format": MARKER_FORMAT,
            "name": spec.name,
            "input": str(spec.input),
            "settings": _settings_json(settings),
            "frames": outcome.frames,
            "outputs": list(outcome.outputs),
            "seconds": round(seconds, 3),
            "torch_ssgi": __version__,
            "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        },
    )
    return outcome
