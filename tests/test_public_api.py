"""The top-level ``torch_ssgi`` namespace: what it re-exports, and what ``import torch_ssgi`` leaves out."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import torch_ssgi
from torch_ssgi import sequence


@pytest.mark.parametrize("name", ["denoise_sequence", "DenoiseSettings"])
def test_sequence_api_is_re_exported(name):
    assert getattr(torch_ssgi, name) is getattr(sequence, name)
    assert name in torch_ssgi.__all__


def test_every_exported_name_exists():
    missing = [n for n in torch_ssgi.__all__ if not hasattr(torch_ssgi, n)]
    assert missing == []


def test_denoise_sequence_from_the_top_level(tmp_path):
    n = np.zeros((2, 3, 7, 9), np.float32)
    n[:, 2] = 1
    src = tmp_path / "f.npz"
    rng = np.random.default_rng(0)
    np.savez(src, radiance=rng.random((2, 3, 7, 9)), depth=np.ones((2, 7, 9)), normal=n)
    result = torch_ssgi.denoise_sequence(src, tmp_path / "out", torch_ssgi.DenoiseSettings(kernel_size=3))
    assert result.frames == 2
    out = np.load(tmp_path / "out" / "denoised.npz")["denoised"]
    assert out.shape == (2, 3, 7, 9) and np.isfinite(out).all()


def test_import_leaves_the_optional_backends_out():
    optional = ("wgpu", "mitsuba", "pyoidn")
    code = f"import sys, torch_ssgi; print(sorted(m for m in {optional!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
