"""Tests for torch_ssgi.strategy: what ``strategy="auto"`` runs for (device, gradient, compiler), its one
warning, and how the choice shows (``last_path``, ``SSGIDenoiser.paths``, ``extra_repr``)."""

from __future__ import annotations

import subprocess
import sys
import warnings

import pytest
import torch
from conftest import make_gbuffer, needs_native

from torch_ssgi import BilateralBlur, SSGIDenoiser, TemporalAccumulation, bilateral_blur, strategy
from torch_ssgi.native.build import NativeBuildError


@pytest.fixture
def no_compiler(monkeypatch):
    """The native kernels cannot be built in this process (as without a C++ compiler)."""

    def fail(kernel):
        raise NativeBuildError(f"strategy='native' needs a C++ compiler to build {kernel} (none found)")

    monkeypatch.setattr(strategy, "_load", fail)
    monkeypatch.setattr(strategy, "_ready", {})
    monkeypatch.setattr(strategy, "_warned", False)


@needs_native
def test_auto_runs_native_on_cpu_inference():
    x, d, n = make_gbuffer(1, 3, 9, 14)
    blur = BilateralBlur()
    assert blur.strategy == "auto" and "strategy='auto'" in repr(blur)
    out = blur(x, d, n)
    assert blur.last_path == "native"
    torch.testing.assert_close(out, bilateral_blur(x, d, n, strategy="native"), rtol=0, atol=0)
    torch.testing.assert_close(out, bilateral_blur(x, d, n, strategy="fused"), rtol=2e-6, atol=2e-6)
    with torch.no_grad():  # grad mode off: a leaf that requires grad needs no gradient here
        blur(x.requires_grad_(), d, n)
    assert blur.last_path == "native"


def test_auto_takes_the_torch_path_where_gradients_flow():
    x, d, n = make_gbuffer(1, 3, 7, 10)
    x.requires_grad_()
    blur = BilateralBlur()
    out = blur(x, d, n)
    assert blur.last_path == "fused"
    out.sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()
    assert strategy.resolve("auto", "fused", "bilateral_blur.cpp", x.detach(), d.requires_grad_()) == "fused"


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA")
def test_auto_takes_the_torch_path_on_cuda():
    x, d, n = make_gbuffer(1, 3, 7, 10, device="cuda")
    blur = BilateralBlur()
    blur(x, d, n)
    assert blur.last_path == "fused"


def test_without_a_compiler_auto_falls_back_with_one_warning(no_compiler):
    x, d, n = make_gbuffer(1, 3, 7, 10)
    blur = BilateralBlur()
    with pytest.warns(
        strategy.NativeFallbackWarning, match=r"install a C\+\+ compiler .*apt-get install g\+\+"
    ):
        out = blur(x, d, n)
    assert blur.last_path == "fused"
    torch.testing.assert_close(out, bilateral_blur(x, d, n, strategy="fused"), rtol=0, atol=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the second call (and any other op) warns no more
        blur(x, d, n)
        assert strategy.resolve("auto", "eager", "temporal.cpp", x) == "eager"


def test_without_a_compiler_explicit_native_still_raises(no_compiler, monkeypatch):
    from torch_ssgi.native import bilateral_op

    def fail(name, cache=None):
        raise NativeBuildError("strategy='native' needs a C++ compiler to build bilateral_blur.cpp")

    bilateral_op._entry.cache_clear()
    monkeypatch.setattr(bilateral_op, "load_kernel", fail)
    x, d, n = make_gbuffer(1, 3, 7, 10, seed=3)
    try:
        with pytest.raises(NativeBuildError, match="needs a C\\+\\+ compiler"):
            bilateral_blur(x, d, n, strategy="native")
    finally:
        bilateral_op._entry.cache_clear()


def test_explicit_strategies_are_kept():
    x, d, n = make_gbuffer(1, 3, 7, 10)
    for name in ("fused", "unfold"):
        blur = BilateralBlur(strategy=name)
        blur(x, d, n)
        assert blur.last_path == name
    assert strategy.resolve("compiled", "fused", "bilateral_blur.cpp", x) == "compiled"


def test_bad_strategy_names_the_argument():
    with pytest.raises(ValueError, match=r"strategy: expected one of .*auto.*got 'fast'"):
        BilateralBlur(strategy="fast")
    with pytest.raises(ValueError, match=r"strategy: expected one of .*auto.*got 'fused'"):
        TemporalAccumulation(strategy="fused")
    with pytest.raises(ValueError, match=r"compiled=True means strategy='compiled', got strategy='eager'"):
        TemporalAccumulation(strategy="eager", compiled=True)


def test_temporal_strategy_and_compiled_flag():
    assert TemporalAccumulation().strategy == "auto"
    legacy = TemporalAccumulation(compiled=True)
    assert legacy.strategy == "compiled" and "strategy='compiled'" in repr(legacy)
    t = TemporalAccumulation(strategy="eager")
    t(torch.rand(1, 3, 4, 5))
    assert t.last_path == "eager"


def test_denoiser_records_the_path_of_each_pass():
    x, d, n = make_gbuffer(1, 3, 9, 12)
    den = SSGIDenoiser(time_passes=True, strategy="fused")
    assert "strategy='fused'" in repr(den)
    den(x, d, n)
    assert den.paths == {"blur": "fused", "temporal": "eager"} and set(den.timings) == {"blur", "temporal"}
    assert SSGIDenoiser().blur.strategy == "auto" and SSGIDenoiser().temporal.strategy == "auto"
    assert SSGIDenoiser(strategy="compiled").temporal.strategy == "compiled"
    assert SSGIDenoiser(strategy="unfold").temporal.strategy == "eager"


@needs_native
def test_denoiser_default_paths_on_cpu():
    x, d, n = make_gbuffer(1, 3, 9, 12)
    den = SSGIDenoiser(time_passes=True)
    den(x, d, n)
    assert den.paths["blur"] == "native"
    den.train()
    den(x.requires_grad_(), d, n)
    assert den.paths["blur"] == "fused"


def test_import_builds_and_loads_nothing_native():
    code = (
        "import sys, torch_ssgi; print(sorted(m for m in sys.modules if m.startswith('torch_ssgi.native')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
