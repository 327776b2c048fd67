"""Compiles a C++ source of this folder into a shared library for the host CPU, caches it, loads it.

Each kernel (``bilateral_blur.cpp``, ``atrous.cpp``, ...) is its own translation unit and library, over the
shared headers of this folder (``common.h``: vector type, exp, sanitising, rows, threads), so a kernel builds
in a few seconds and a change to one kernel rebuilds only that one. A library is built once per (source, the
headers, compiler, flags, CPU) and cached under ``$TORCH_SSGI_CACHE`` (default
``$XDG_CACHE_HOME/torch_ssgi`` or ``~/.cache/torch_ssgi``); later processes only load it. The compiler is
``$CXX``, else the first of ``c++``, ``g++``, ``clang++`` on ``PATH``. Flags: ``-O3 -fno-math-errno
-march=native`` (the kernels rely on the compiler vectorising their loops, ``sqrt`` included, for the host's
vector width), retried without ``-march=native`` for compilers that lack it; ``-fopenmp`` where torch runs
its own parallel work on OpenMP (:func:`openmp_flags`), retried without it for compilers that lack it.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import torch

__all__ = ["NativeBuildError", "cache_dir", "find_compiler", "load_kernel"]

SOURCE_DIR = Path(__file__).resolve().parent
BASE_FLAGS = ("-std=c++17", "-O3", "-fno-math-errno", "-shared", "-fPIC", "-pthread")
HOST_FLAGS = ("-march=native",)
OPENMP_FLAGS = ("-fopenmp",)

_lock = threading.Lock()
_loaded: dict[tuple[str, Path], ctypes.CDLL] = {}  # (source name, cache folder) -> library


class NativeBuildError(RuntimeError):
    """The native kernel could not be built or loaded (no compiler, a failed compile, an unwritable cache)."""


def cache_dir() -> Path:
    if os.environ.get("TORCH_SSGI_CACHE"):
        return Path(os.environ["TORCH_SSGI_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "torch_ssgi"


def find_compiler() -> str | None:
    """``$CXX`` or the first C++ compiler on ``PATH``; None when there is none."""
    if os.environ.get("CXX"):
        return shutil.which(os.environ["CXX"]) or os.environ["CXX"]
    for name in ("c++", "g++", "clang++"):
        found = shutil.which(name)
        if found:
            return found
    return None


def openmp_flags() -> tuple[str, ...]:
    """``("-fopenmp",)`` where torch's parallel backend is OpenMP, else ``()``.

    A kernel built with it runs its row bands on the process's one OpenMP team (the ``libgomp.so.1`` torch
    loaded, which the kernel's library binds to by its soname): torch's workers spin-wait after each torch op,
    so threads of the kernel's own would compete with them for the cores until they sleep.
    """
    return OPENMP_FLAGS if torch.backends.openmp.is_available() else ()


def _flag_sets() -> list[tuple[str, ...]]:
    """The flag sets to try, best first: host CPU and OpenMP, then without each (deduplicated)."""
    omp = openmp_flags()
    sets = [BASE_FLAGS + omp + HOST_FLAGS, BASE_FLAGS + HOST_FLAGS, BASE_FLAGS + omp, BASE_FLAGS]
    return list(dict.fromkeys(sets))


def _cpu_signature() -> str:
    """What a ``-march=native`` binary depends on: the machine and, on Linux, the CPU's feature flags."""
    flags = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                flags = line
                break
    except OSError:
        pass
    return f"{platform.machine()} {platform.processor()} {flags}"


def _header_texts() -> list[str]:
    """Every header of this folder (name and text), in name order: any change to one rebuilds the kernels."""
    return [f"{h.name}\n{h.read_text()}" for h in sorted(SOURCE_DIR.glob("*.h"))]


def _compile(
    compiler: str, source: Path, target: Path, flags: tuple[str, ...]
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [compiler, *flags, str(source), "-o", str(target)], capture_output=True, text=True, check=False
    )


def load_kernel(source_name: str, cache: Path | None = None) -> ctypes.CDLL:
    """The shared library built from ``source_name`` (a ``.cpp`` file of this folder), building it if needed.

    ``cache``: the folder to build into and load from (default :func:`cache_dir`); each folder's library is
    loaded once per process.

    Raises:
        NativeBuildError: no compiler, the compile failed (its error output is quoted), or the cache is not
            writable.
    """
    folder = cache_dir() if cache is None else Path(cache)
    with _lock:
        if (source_name, folder) in _loaded:
            return _loaded[(source_name, folder)]
        source = SOURCE_DIR / source_name
        compiler = find_compiler()
        if compiler is None:
            raise NativeBuildError(
                f"strategy='native' needs a C++ compiler to build {source_name} (none found: set CXX, or "
                "install one, e.g. `apt-get install g++`); strategy='fused' needs none"
            )
        try:
            version = subprocess.run(
                [compiler, "--version"], capture_output=True, text=True, check=False
            ).stdout
        except OSError as e:
            raise NativeBuildError(f"C++ compiler {compiler!r} could not be run: {e}") from e
        key = hashlib.sha256(
            b"\0".join(
                s.encode()
                for s in (
                    source.read_text(),
                    *_header_texts(),
                    compiler,
                    version,
                    " ".join(_flag_sets()[0]),
                    _cpu_signature(),
                )
            )
        ).hexdigest()[:16]
        target = folder / f"{source.stem}-{key}.so"
        if not target.exists():
            _build(compiler, source, target)
        lib = ctypes.CDLL(str(target))
        _loaded[(source_name, folder)] = lib
        return lib


def _build(compiler: str, source: Path, target: Path) -> None:
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=".so.tmp")
        os.close(fd)
    except OSError as e:
        raise NativeBuildError(
            f"native kernel cache {target.parent} is not writable ({e}); set TORCH_SSGI_CACHE"
        ) from e
    try:
        for flags in _flag_sets():
            result = _compile(compiler, source, Path(tmp), flags)
            if result.returncode == 0:
                break
        if result.returncode != 0:
            raise NativeBuildError(f"building {source.name} with {compiler} failed:\n{result.stderr[-4000:]}")
        os.replace(tmp, target)  # atomic: a concurrent process sees no half-written library
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
