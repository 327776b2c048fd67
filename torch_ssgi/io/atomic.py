"""Atomic output files: written under a temporary name in the target folder, then renamed over the target.

A crash or an error mid-write leaves either the old file or none, never a half-written one (``os.replace``
is atomic within one file system, and the temporary name lives in the same folder).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "temp_beside", "write_atomic", "write_json_atomic"]


def temp_beside(target: str | Path) -> Path:
    """Creates (empty) and returns a unique temporary file in ``target``'s folder, with its suffix."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent)
    os.close(fd)
    os.chmod(name, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the mode open() would
    return Path(name)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yields a temporary path beside ``target`` (same suffix); renames it to ``target`` on success.

    On an exception the temporary file is removed and ``target`` is left as it was.

    Example:
        >>> import tempfile, pathlib
        >>> target = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
        >>> with atomic_path(target) as tmp:
        ...     _ = tmp.write_text("done")
        >>> target.read_text(), [p.name for p in target.parent.iterdir()]
        ('done', ['a.txt'])
    """
    tmp = temp_beside(target)
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(target: str | Path, write: Callable[[Path], object]) -> Path:
    """Calls ``write(tmp_path)`` and renames the result to ``target``; returns ``target`` as a Path."""
    with atomic_path(target) as tmp:
        write(tmp)
    return Path(target)


def write_json_atomic(target: str | Path, obj: object) -> None:
    """Writes ``obj`` as indented JSON to ``target`` atomically and durably (fsync before the rename)."""
    with atomic_path(target) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(obj, f, indent=2)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
