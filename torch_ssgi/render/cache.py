"""The on-disk cache of renders: one ``.npz`` per rendered item, named by a hash of what changes it.

Folder: ``$TORCH_SSGI_RENDER_CACHE`` when set, else ``$XDG_CACHE_HOME/torch_ssgi/renders`` (``XDG_CACHE_HOME``
defaults to ``~/.cache``). Each entry's key (a JSON object: what was rendered, the scene as seen from the
frame's camera, size, samples per pixel, seeds, path depth, the mitsuba/drjit versions and variant, and this
module's :data:`FORMAT`) is hashed into its file name and stored inside it; a file whose stored key differs,
or that cannot be read, is a miss and is rendered again. Writes are atomic (a temporary name in the same
folder, then a rename), so an interrupted render never leaves a broken entry. Delete the folder to clear it.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

__all__ = ["CACHE_ENV", "FORMAT", "RenderCache", "default_cache_folder"]

CACHE_ENV = "TORCH_SSGI_RENDER_CACHE"
#: Bumped whenever what an entry holds or how it is computed changes.
FORMAT = 1
_KEY = "__key__"


def default_cache_folder() -> Path:
    """``$TORCH_SSGI_RENDER_CACHE``, else ``$XDG_CACHE_HOME/torch_ssgi/renders`` (``~/.cache`` by default).

    Example:
        >>> folder = default_cache_folder()
        >>> folder == Path(os.environ[CACHE_ENV]) if os.environ.get(CACHE_ENV) else folder.name == "renders"
        True
    """
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "torch_ssgi" / "renders"


class RenderCache:
    """Loads and stores named arrays under a key; ``folder=None`` disables caching (every load misses).

    Example:
        >>> import tempfile
        >>> cache = RenderCache(tempfile.mkdtemp())
        >>> cache.store("noisy", {"spp": 2}, {"radiance": np.ones((2, 3), np.float32)})
        >>> cache.load("noisy", {"spp": 2})["radiance"].shape, cache.load("noisy", {"spp": 4})
        ((2, 3), None)
    """

    def __init__(self, folder: str | Path | None):
        self.folder = None if folder is None else Path(folder)

    def __repr__(self) -> str:
        return f"RenderCache({str(self.folder) if self.folder else None!r})"

    @staticmethod
    def _text(kind: str, key: dict) -> str:
        return json.dumps({"kind": kind, "format": FORMAT, **key}, sort_keys=True, separators=(",", ":"))

    def path(self, kind: str, key: dict) -> Path | None:
        """Where the entry lives (None when caching is off)."""
        if self.folder is None:
            return None
        digest = hashlib.sha256(self._text(kind, key).encode()).hexdigest()[:40]
        return self.folder / f"{kind}-{digest}.npz"

    def load(self, kind: str, key: dict) -> dict[str, np.ndarray] | None:
        """The arrays stored under ``key``, or None (off, absent, unreadable, or another key's file)."""
        path = self.path(kind, key)
        if path is None or not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError):
            return None
        stored = arrays.pop(_KEY, None)
        if stored is None or str(stored) != self._text(kind, key):
            return None
        return arrays

    def store(self, kind: str, key: dict, arrays: dict[str, np.ndarray]) -> None:
        """Writes the entry atomically (temporary file + rename); a no-op when caching is off."""
        path = self.path(kind, key)
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".npz.tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez_compressed(fh, **arrays, **{_KEY: np.array(self._text(kind, key))})
            os.chmod(tmp, 0o644)  # mkstemp's 0600 would hide the entry from other users of the folder
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
