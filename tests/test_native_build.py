"""Tests for torch_ssgi.native.build: building, caching and the errors when no kernel can be built."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch
from conftest import needs_native

from torch_ssgi.native import build


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    """An empty kernel cache and no library loaded in this process."""
    monkeypatch.setenv("TORCH_SSGI_CACHE", str(tmp_path))
    monkeypatch.setattr(build, "_loaded", {})
    return tmp_path


@needs_native
def test_builds_once_into_the_cache_and_reuses_it(fresh_cache, monkeypatch):
    lib = build.load_kernel("bilateral_blur.cpp")
    assert hasattr(lib, "ssgi_bilateral_blur_f32") and hasattr(lib, "ssgi_bilateral_blur_f64")
    (built,) = fresh_cache.glob("bilateral_blur-*.so")
    assert not list(fresh_cache.glob("*.tmp"))  # the temporary file was renamed, not left behind
    assert build.load_kernel("bilateral_blur.cpp") is lib  # same process: no reload
    # A new process (here: a cleared in-process table) loads the cached library instead of rebuilding.
    mtime = built.stat().st_mtime_ns
    monkeypatch.setattr(build, "_loaded", {})
    monkeypatch.setattr(build, "_build", lambda *a: pytest.fail("rebuilt a cached kernel"))
    build.load_kernel("bilateral_blur.cpp")
    assert built.stat().st_mtime_ns == mtime


def test_no_compiler_is_a_clear_error(fresh_cache, monkeypatch):
    monkeypatch.setattr(build, "find_compiler", lambda: None)
    with pytest.raises(build.NativeBuildError, match=r"needs a C\+\+ compiler .*set CXX.*strategy='fused'"):
        build.load_kernel("bilateral_blur.cpp")


def test_failed_compile_quotes_the_compiler(fresh_cache, monkeypatch, tmp_path):
    fake = tmp_path / "fake-cxx"
    fake.write_text("#!/bin/sh\necho 'fake-cxx: error: no such luck' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CXX", str(fake))
    with pytest.raises(build.NativeBuildError, match=r"building bilateral_blur.cpp with .*fake-cxx failed"):
        build.load_kernel("bilateral_blur.cpp")
    assert not list(fresh_cache.glob("*.so*"))  # nothing half-built left in the cache


@needs_native
def test_unwritable_cache_is_a_clear_error(monkeypatch, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("TORCH_SSGI_CACHE", str(blocker / "cache"))  # a directory under a file
    monkeypatch.setattr(build, "_loaded", {})
    with pytest.raises(build.NativeBuildError, match=r"is not writable .*TORCH_SSGI_CACHE"):
        build.load_kernel("bilateral_blur.cpp")


def test_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("TORCH_SSGI_CACHE", str(tmp_path / "a"))
    assert build.cache_dir() == tmp_path / "a"
    monkeypatch.delenv("TORCH_SSGI_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert build.cache_dir() == tmp_path / "xdg" / "torch_ssgi"


@needs_native
def test_a_header_change_rebuilds(fresh_cache, monkeypatch):
    # The kernels include the shared headers (common.h): a change to one must not load a stale library.
    build.load_kernel("bilateral_blur.cpp")
    real = build._header_texts()
    assert any(text.startswith("common.h\n") for text in real)
    monkeypatch.setattr(build, "_loaded", {})
    monkeypatch.setattr(build, "_header_texts", lambda: [*real, "extra.h\n// changed"])
    build.load_kernel("bilateral_blur.cpp")
    assert len(list(fresh_cache.glob("bilateral_blur-*.so"))) == 2


def _loaded_openmp_runtimes() -> set[str]:
    with open("/proc/self/maps") as maps:
        return {
            line.split()[-1] for line in maps if "libgomp" in line or "libomp" in line or "libiomp" in line
        }


@needs_native
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/maps")
@pytest.mark.skipif(not torch.backends.openmp.is_available(), reason="torch is not built with OpenMP")
def test_kernels_share_torchs_openmp_runtime(fresh_cache):
    # The kernels' bands run on torch's OpenMP team: one runtime in the process, not a second pool of
    # threads competing with torch's spin-waiting workers.
    before = _loaded_openmp_runtimes()
    assert build.openmp_flags() == build.OPENMP_FLAGS
    lib = build.load_kernel("bilateral_blur.cpp")
    assert lib is not None
    assert _loaded_openmp_runtimes() == before and len(before) == 1


@needs_native
def test_a_compiler_without_openmp_falls_back(fresh_cache, monkeypatch):
    real = build._compile
    tried = []

    def no_openmp(compiler, source, target, flags):
        tried.append(flags)
        if any(f in build.OPENMP_FLAGS for f in flags):
            return subprocess.CompletedProcess([compiler], 1, "", "error: unsupported option '-fopenmp'")
        return real(compiler, source, target, flags)

    monkeypatch.setattr(build, "_compile", no_openmp)
    monkeypatch.setattr(build, "openmp_flags", lambda: build.OPENMP_FLAGS)
    lib = build.load_kernel("bilateral_blur.cpp")
    assert lib is not None
    assert any(build.OPENMP_FLAGS[0] in f for f in tried) and build.OPENMP_FLAGS[0] not in tried[-1]
