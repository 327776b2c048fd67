"""Choosing Mitsuba's variant: llvm_ad_rgb with libLLVM 19 (DRJIT_LIBLLVM_PATH set), else scalar_rgb."""

from __future__ import annotations

import sys

import pytest

from torch_ssgi.render import RendererUnavailable
from torch_ssgi.render import _mitsuba as backend


@pytest.fixture
def fresh(monkeypatch):
    """No variant chosen yet, drjit not imported, no user settings."""
    for name in (backend.LLVM_ENV, backend.VARIANT_ENV):  # set then unset: restored afterwards either way
        monkeypatch.setenv(name, "")
        monkeypatch.delenv(name)
    monkeypatch.delitem(sys.modules, "drjit", raising=False)
    return monkeypatch


def test_libllvm19_found_sets_the_path_and_picks_llvm(fresh, tmp_path):
    lib = tmp_path / "libLLVM.so.19.1"
    lib.write_bytes(b"")
    fresh.setattr(
        backend, "LLVM_PATTERNS", (str(tmp_path / "libLLVM-14.so*"), str(tmp_path / "libLLVM.so.19*"))
    )
    assert backend.find_libllvm19() == str(lib)
    assert backend._choose_variant() == "llvm_ad_rgb"
    import os

    assert os.environ[backend.LLVM_ENV] == str(lib)


def test_no_libllvm19_picks_scalar(fresh, tmp_path):
    fresh.setattr(backend, "LLVM_PATTERNS", (str(tmp_path / "libLLVM.so.19*"),))
    assert backend.find_libllvm19() is None
    assert backend._choose_variant() == "scalar_rgb"


def test_user_settings_win(fresh):
    fresh.setenv(backend.LLVM_ENV, "/opt/llvm/libLLVM.so")
    assert backend._choose_variant() == "llvm_ad_rgb"
    fresh.setenv(backend.VARIANT_ENV, "scalar_rgb")
    assert backend._choose_variant() == "scalar_rgb"
    fresh.setenv(backend.VARIANT_ENV, "cuda_ad_rgb")
    with pytest.raises(
        RendererUnavailable, match="TORCH_SSGI_MITSUBA_VARIANT: expected one of llvm_ad_rgb, scalar_rgb"
    ):
        backend._choose_variant()


def test_drjit_imported_without_an_llvm_path_is_scalar(fresh):
    fresh.setitem(sys.modules, "drjit", object())
    assert backend._choose_variant() == "scalar_rgb"


def test_versions_name_what_changes_a_render(mitsuba):
    v = backend.versions()
    assert set(v) == {"mitsuba", "drjit", "variant"} and v["variant"].endswith("_rgb")
