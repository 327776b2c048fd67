"""Tests for torch_ssgi.peers: Open Image Denoise (pyoidn) on torch tensors."""

from __future__ import annotations

import math
import os

import pytest
import torch
from conftest import make_gbuffer

from torch_ssgi.peers import OIDN_QUALITIES, OIDNDenoiser, PeerUnavailable, oidn_denoise


@pytest.fixture(autouse=True)
def pyoidn():
    """Skips without pyoidn; under CI=true (the test extra installs it) fails instead."""
    try:
        import pyoidn
    except ImportError as err:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but pyoidn is missing: {err}")
        pytest.skip(f"needs pyoidn (the bench extra): {err}")
    return pyoidn


def _frame(B=1, H=24, W=32, seed=0):
    x, d, n = make_gbuffer(B, 3, H, W, seed=seed)
    clean = torch.full_like(x, 0.5)
    g = torch.Generator().manual_seed(seed)
    noisy = clean * (-torch.rand(x.shape, generator=g).clamp_min(1e-6).log())  # exponential noise, mean 0.5
    albedo = torch.full_like(x, 0.7)
    return noisy, clean, albedo, torch.nn.functional.normalize(n, dim=1)


@pytest.mark.parametrize("quality", OIDN_QUALITIES)
def test_denoises(quality):
    noisy, clean, albedo, normal = _frame()
    for aux in ((), (albedo, normal)):
        out = oidn_denoise(noisy, *aux, quality=quality)
        assert out.shape == noisy.shape and out.dtype == noisy.dtype and torch.isfinite(out).all()
        assert (out - clean).square().mean() < 0.25 * (noisy - clean).square().mean()


@pytest.mark.parametrize("shape", [(2, 3, 7, 5), (1, 3, 1, 9), (3, 3, 13, 17)])
def test_shapes_batch_items_are_independent(shape):
    noisy = torch.rand(shape)
    out = oidn_denoise(noisy, quality="fast")
    assert out.shape == shape
    torch.testing.assert_close(out[-1:], oidn_denoise(noisy[-1:], quality="fast"))


def test_dtypes_noncontiguous_and_non_finite():
    noisy, _, albedo, normal = _frame(H=20, W=20)
    want = oidn_denoise(noisy, albedo, normal, quality="fast")
    nt = noisy.permute(0, 1, 3, 2).contiguous().permute(0, 1, 3, 2)  # same values, other strides
    torch.testing.assert_close(oidn_denoise(nt, albedo, normal, quality="fast"), want)
    for dtype in (torch.float16, torch.float64):
        out = oidn_denoise(noisy.to(dtype), albedo, normal, quality="fast")
        assert out.dtype == dtype
        torch.testing.assert_close(out.float(), want, rtol=2e-2, atol=2e-2)
    bad = noisy.clone()
    bad[:, :, 3, 4] = math.nan
    bad[:, :, 5, 6] = math.inf
    assert torch.isfinite(oidn_denoise(bad, quality="fast")).all()


def test_module_matches_function():
    noisy, _, albedo, normal = _frame(seed=2)
    mod = OIDNDenoiser("balanced")
    want = oidn_denoise(noisy, albedo, normal, quality="balanced")
    torch.testing.assert_close(mod(noisy, albedo, normal), want)
    assert repr(mod) == "OIDNDenoiser(quality='balanced')"


def test_bad_input():
    noisy, _, albedo, normal = _frame()
    with pytest.raises(ValueError, match="quality: expected one of 'fast', 'balanced', 'high', got 'best'"):
        oidn_denoise(noisy, quality="best")
    with pytest.raises(ValueError, match="albedo, normal: expected both or neither"):
        oidn_denoise(noisy, albedo)
    with pytest.raises(ValueError, match=r"radiance: expected shape \(B, 3, H, W\) with 3 channels"):
        oidn_denoise(noisy[:, :2])
    with pytest.raises(ValueError, match="normal: expected shape"):
        oidn_denoise(noisy, albedo, normal[:, :, :5])
    with pytest.raises(ValueError, match="quality"):
        OIDNDenoiser("slow")


def test_missing_package_says_how_to_install(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_pyoidn(name, *args, **kwargs):
        if name == "pyoidn":
            raise ImportError("No module named 'pyoidn'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pyoidn)
    with pytest.raises(PeerUnavailable, match=r"pip install 'torch-ssgi\[bench\]'"):
        oidn_denoise(torch.rand(1, 3, 4, 4))
