"""Tests for ``TemporalAccumulation(moments=True)``: the luminance moments accumulated in the radiance's pass.

The contract the fusion keeps: :attr:`TemporalAccumulation.moments` equals what a second, unclipped
accumulator of ``luminance_moments(current)`` (same other settings, same strategy) returns, frame by frame,
in both modes and on the hard cases; the radiance is what ``moments=False`` returns. Every test runs the
torch path and the native kernel (threads, batches, channel counts and mixed paths: test_native_temporal_op).
"""

from __future__ import annotations

import math

import pytest
import torch
from conftest import NATIVE
from test_native_temporal_op import _hard_scene

from torch_ssgi import TemporalAccumulation
from torch_ssgi.variance import luminance_moments


@pytest.fixture(params=["eager", NATIVE])
def strategy(request):
    return request.param


def _pair(strategy, frames, d, n, moving, dtype=torch.float32, **kwargs):
    """Per frame: (fused output, fused moments, plain output, separate moments)."""
    fused = TemporalAccumulation(0.1, strategy=strategy, moments=True, **kwargs)
    plain = TemporalAccumulation(0.1, strategy=strategy, **kwargs)
    separate = TemporalAccumulation(0.1, strategy=strategy, **{**kwargs, "clamp": False})
    rows = []
    for x, motion in frames:
        x, motion = x.to(dtype), motion.to(dtype)
        geo = {"motion": motion, "depth": d.to(dtype), "normal": n.to(dtype)} if moving else {}
        out = fused(x, **geo)
        rows.append((out, fused.moments.clone(), plain(x, **geo), separate(luminance_moments(x), **geo)))
    return fused, rows


@pytest.mark.parametrize("moving", [False, True])
@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("options", [{}, {"clamp": False}, {"clamp_space": "rgb", "history_length": False}])
def test_moments_equal_a_separate_unclipped_accumulation(strategy, moving, channels, options):
    d, n, frame = _hard_scene(2, channels, 11, 17, seed=channels)
    frames = [frame(i) for i in range(5)]
    _, rows = _pair(strategy, frames, d, n, moving, **options)
    for out, moments, plain_out, separate in rows:
        assert moments.shape == (2, 2, 11, 17) and moments.dtype == torch.float32
        assert torch.isfinite(moments).all() and torch.isfinite(out).all()
        torch.testing.assert_close(moments, separate, rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(out, plain_out, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("moving", [False, True])
def test_float64_odd_sizes_and_the_history_length(strategy, moving):
    d, n, frame = _hard_scene(1, 3, 7, 13, seed=9)
    frames = [frame(i) for i in range(4)]
    fused, rows = _pair(strategy, frames, d, n, moving, dtype=torch.float64)
    for out, moments, plain_out, separate in rows:
        assert moments.dtype == torch.float64 and out.dtype == torch.float64
        torch.testing.assert_close(moments, separate, rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(out, plain_out, rtol=1e-12, atol=1e-12)
    assert fused.history.shape == (1, 3, 7, 13)
    if moving:  # one length for both groups: the radiance's
        assert fused.history_length.shape == (1, 1, 7, 13) and fused.history_length.max() == 4
        assert fused.history_guides[1].shape == (1, 3, 7, 13)


def test_compiled_strategy_matches_eager():
    d, n, frame = _hard_scene(1, 3, 9, 12, seed=5)
    frames = [frame(i) for i in range(3)]
    _, eager = _pair("eager", frames, d, n, True)
    _, compiled = _pair("compiled", frames, d, n, True)
    for (oe, me, *_), (oc, mc, *_) in zip(eager, compiled, strict=True):
        torch.testing.assert_close(oc, oe, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(mc, me, rtol=1e-5, atol=1e-6)


def test_moments_are_none_without_the_option_and_after_reset(strategy):
    x = torch.rand(1, 3, 4, 5)
    plain = TemporalAccumulation(strategy=strategy)
    plain(x)
    assert plain.moments is None and "moments" not in repr(plain)
    fused = TemporalAccumulation(strategy=strategy, moments=True)
    assert fused.moments is None and "moments=True" in repr(fused)
    fused(x)
    torch.testing.assert_close(fused.moments, luminance_moments(x))  # the first frame: its own moments
    fused.reset()
    assert fused.moments is None and fused.history is None


def test_switching_modes_restarts_both_groups(strategy):
    d, n, frame = _hard_scene(1, 3, 6, 8, seed=2)
    fused = TemporalAccumulation(strategy=strategy, moments=True)
    x0, m0 = frame(0)
    fused(x0)
    x1, m1 = frame(1)
    fused(x1, motion=m1, depth=d, normal=n)  # a first frame again: its own moments, length 1
    valid = torch.isfinite(x1).all(dim=1, keepdim=True)
    torch.testing.assert_close(fused.moments, torch.where(valid, luminance_moments(x1), 0.0).nan_to_num())
    assert fused.history_length.max() == 1


def test_gradients_flow_into_the_current_frame_only(strategy):
    g = torch.Generator().manual_seed(1)
    d = 1 + torch.rand(1, 1, 5, 6, generator=g, dtype=torch.float64)
    n = torch.nn.functional.normalize(torch.rand(1, 3, 5, 6, generator=g, dtype=torch.float64) + 1, dim=1)
    motion = 0.3 * torch.randn(1, 2, 5, 6, generator=g, dtype=torch.float64)
    x0 = torch.rand(1, 3, 5, 6, generator=g, dtype=torch.float64)
    x = torch.rand(1, 3, 5, 6, generator=g, dtype=torch.float64, requires_grad=True)

    def second_frame(cur, module=None):
        t = module or TemporalAccumulation(strategy=strategy, moments=True)
        t(x0, motion=motion, depth=d, normal=n)
        return t(cur, motion=motion, depth=d, normal=n)

    assert torch.autograd.gradcheck(second_frame, (x,))
    fused = TemporalAccumulation(strategy=strategy, moments=True)
    second_frame(x, fused).sum().backward()
    assert torch.isfinite(x.grad).all() and not fused.moments.requires_grad


def test_a_sample_whose_moments_overflow_is_rejected_in_both_groups(strategy):
    # A finite radiance whose luminance squared overflows float32 counts as an invalid sample: the
    # history (radiance and moments) holds, as for a NaN sample.
    d, n, frame = _hard_scene(1, 3, 5, 6, seed=4)
    fused = TemporalAccumulation(strategy=strategy, moments=True)
    x0, m0 = frame(0)
    x0 = x0.nan_to_num(1.0, posinf=1.0)
    fused(x0, motion=torch.zeros_like(m0), depth=d, normal=n)
    before, moments_before = fused.history.clone(), fused.moments.clone()
    x1 = x0.clone()
    x1[0, :, 2, 3] = 1e30
    out = fused(x1, motion=torch.zeros_like(m0), depth=d, normal=n)
    torch.testing.assert_close(out[0, :, 2, 3], before[0, :, 2, 3])
    torch.testing.assert_close(fused.moments[0, :, 2, 3], moments_before[0, :, 2, 3])
    assert math.isfinite(fused.moments.abs().max().item())


def test_bad_moments_argument():
    with pytest.raises(TypeError, match=r"moments: expected a bool, got 1 \(int\)"):
        TemporalAccumulation(moments=1)
