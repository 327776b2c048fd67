"""``torch.compile`` of the public modules at sizes where tracing the eager tile loops never finished.

Every torch path's row-tile loop is a ``torch.compiler.disable`` boundary and every native path an opaque
custom op, so a compiled module's first call costs seconds at any image size and returns what eager returns
(within float32 rounding). The benchmark (benchmarks/bench_pipeline.py) times every public callable at
1920x1080; these tests hold the behaviour at 256x256 and larger.
"""

from __future__ import annotations

import pytest
import torch
from conftest import needs_native

from torch_ssgi import BilateralBlur, SSGIDenoiser, TemporalAccumulation, spatial_variance


def _scene(H, W, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(1, 3, H, W, generator=g)
    x[0, 1, 7, 9] = float("nan")
    d = 1 + 0.5 * (torch.arange(W) >= W // 2).float().expand(1, 1, H, W)
    n = torch.nn.functional.normalize(torch.rand(1, 3, H, W, generator=g) + 0.5, dim=1)
    n[:, :, :4, :6] = 0.0  # sky
    motion = 0.5 + 0.3 * torch.randn(1, 2, H, W, generator=g)
    return x, d, n, motion


def _close(got, want):
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)


@pytest.mark.slow
@needs_native
def test_compiled_quality_denoiser_equals_eager_at_256():
    torch._dynamo.reset()
    x, d, n, motion = _scene(256, 272)
    eager, model = SSGIDenoiser(preset="quality"), SSGIDenoiser(preset="quality")
    compiled = torch.compile(model)
    for frame in range(3):
        xf = x.roll(frame, dims=3)
        _close(compiled(xf, d, n, motion), eager(xf, d, n, motion))
    assert model.temporal.last_path == "native" and model.blur.strategy == "auto"


@pytest.mark.slow
def test_compiled_blur_trains_through_the_eager_tile_loop():
    # A gradient flows: "auto" takes the fused path, whose tile loop runs eagerly inside the compiled graph.
    torch._dynamo.reset()
    x, d, n, _ = _scene(256, 320, seed=1)
    blur = BilateralBlur()
    compiled = torch.compile(blur)
    xg = x.nan_to_num().requires_grad_()
    out = compiled(xg, d, n)
    assert blur.last_path == "fused"
    _close(out, BilateralBlur(strategy="fused")(xg, d, n))
    out.square().sum().backward()
    assert torch.isfinite(xg.grad).all()


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["eager", pytest.param("native", marks=needs_native)])
def test_compiled_moving_temporal_equals_eager(strategy):
    torch._dynamo.reset()
    x, d, n, motion = _scene(260, 300, seed=2)
    eager = TemporalAccumulation(strategy=strategy)
    compiled = torch.compile(TemporalAccumulation(strategy=strategy))
    for frame in range(3):
        xf = x.roll(frame, dims=2)
        _close(compiled(xf, motion=motion, depth=d, normal=n), eager(xf, motion=motion, depth=d, normal=n))


@pytest.mark.slow
def test_compiled_spatial_variance_equals_eager():
    # E[l^2] - E[l]^2 cancels: traced by inductor (one multiply-add), it moved by up to 5e-5 relative.
    torch._dynamo.reset()
    x, d, n, _ = _scene(256, 264, seed=3)
    x = x * 2 + 0.5  # means well above the spread: the cancellation that showed the difference
    compiled = torch.compile(spatial_variance)
    _close(compiled(x, d, n), spatial_variance(x, d, n))
