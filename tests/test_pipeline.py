"""Tests for torch_ssgi.pipeline.SSGIDenoiser: the seed's pass order as one module."""

from __future__ import annotations

import torch
from conftest import make_gbuffer, needs_native

from torch_ssgi import SSGIDenoiser, TemporalAccumulation, bilateral_blur


def test_denoiser_is_blur_then_temporal():
    frames = [make_gbuffer(1, 3, 12, 16, seed=s) for s in range(4)]
    denoiser = SSGIDenoiser(kernel_size=3, sigma_depth=0.2, blend_factor=0.25)
    manual = TemporalAccumulation(0.25)
    for x, d, n in frames:
        want = manual(bilateral_blur(x, d, n, kernel_size=3, sigma_depth=0.2))
        torch.testing.assert_close(denoiser(x, d, n), want, rtol=0, atol=0)
    assert denoiser.blur.kernel_size == 3 and denoiser.temporal.blend_factor == 0.25


def test_reset_restarts_accumulation():
    x, d, n = make_gbuffer(1, 3, 8, 8)
    denoiser = SSGIDenoiser()
    first = denoiser(x, d, n)
    denoiser(x * 0, d, n)
    denoiser.reset()
    torch.testing.assert_close(denoiser(x, d, n), first, rtol=0, atol=0)


def test_gradients_flow_to_the_current_frame():
    x, d, n = (t.double().requires_grad_() for t in make_gbuffer(1, 2, 6, 7))
    denoiser = SSGIDenoiser(kernel_size=3)
    denoiser(x.detach(), d.detach(), n.detach())
    denoiser(x, d, n).sum().backward()
    assert all(torch.isfinite(t.grad).all() and t.grad.abs().sum() > 0 for t in (x, d, n))


@needs_native
def test_native_strategy_denoises_like_the_default():
    # The C++ blur in front of the same temporal stage: the same frames within float32 rounding, and
    # gradients (through the fused recomputation) still reach the current frame.
    frames = [make_gbuffer(1, 3, 12, 20, seed=s) for s in range(4)]
    default, native = SSGIDenoiser(), SSGIDenoiser(strategy="native")
    for x, d, n in frames:
        torch.testing.assert_close(native(x, d, n), default(x, d, n), rtol=2e-6, atol=2e-6)
    x, d, n = (t.requires_grad_() for t in frames[0])
    native(x, d, n).sum().backward()
    assert all(torch.isfinite(t.grad).all() and t.grad.abs().sum() > 0 for t in (x, d, n))


def test_compiled_strategy_compiles_the_moving_temporal_mode_too():
    eager, compiled = SSGIDenoiser(), SSGIDenoiser(strategy="compiled", preset="quality")
    assert not eager.temporal.moving["compiled"]
    assert compiled.blur.strategy == "compiled"
    assert compiled.temporal.moving["compiled"] and compiled.temporal.moving["moments"]
    old_order = SSGIDenoiser(strategy="compiled", preset="quality", accumulate_first=False)
    assert old_order.moments.moving["compiled"] and not old_order.temporal.moving["moments"]
    assert "compiled=True" in repr(compiled.temporal)
