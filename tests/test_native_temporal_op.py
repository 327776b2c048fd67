"""Tests for torch_ssgi.native.temporal_op: the C++ kernels of ``TemporalAccumulation(strategy="native")``.

The native path also runs through every strategy-parametrised test of test_temporal.py and
test_reprojection.py (policy, hard cases, dtypes, layouts, gradcheck); these tests cover what is particular
to the kernels: threading (bitwise for 1 vs N threads), batches, channel counts and clip spaces, paths mixed
from frame to frame, the custom operators' registration and their CPU-only device rule.
"""

from __future__ import annotations

import math

import pytest
import torch
from conftest import needs_native

from torch_ssgi import TemporalAccumulation
from torch_ssgi.native import temporal_op

pytestmark = needs_native


def _hard_scene(B, C, H, W, seed):
    """A depth step, sky pixels, an infinite depth, random motion with NaN vectors."""
    g = torch.Generator().manual_seed(seed)
    d = (
        1.0
        + 0.5 * (torch.arange(W) >= W // 2).float().expand(B, 1, H, W)
        + 0.01 * torch.rand(B, 1, H, W, generator=g)
    )
    d[:, :, H // 3, W // 4] = math.inf
    n = torch.nn.functional.normalize(
        torch.randn(B, 3, H, W, generator=g) + torch.tensor([0, 0, 3.0]).view(1, 3, 1, 1), dim=1
    )
    n[:, :, : H // 4, : W // 5] = 0.0  # sky

    def frame(i):
        x = torch.rand(B, C, H, W, generator=g) * 2
        x[0, i % C, i % H, (3 * i) % W] = math.nan
        x[-1, 0, (i + 2) % H, (5 * i) % W] = math.inf
        motion = torch.randn(B, 2, H, W, generator=g) * 1.5
        motion[-1, :, H // 2, W // 3] = math.nan
        return x, motion

    return d, n, frame


def _run(strategy, frames, d, n, moving, threads=None, **kwargs):
    old = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        t = TemporalAccumulation(0.1, strategy=strategy, **kwargs)
        outs = []
        for x, motion in frames:
            out = t(x, motion=motion, depth=d, normal=n) if moving else t(x)
            outs.append((out, t._read_slot.clone()))
        return outs
    finally:
        torch.set_num_threads(old)


@pytest.mark.parametrize("moments", [False, True])
@pytest.mark.parametrize("moving", [False, True])
def test_one_and_many_threads_agree_bitwise(moving, moments):
    # 37 columns: two full vectors and a scalar tail per row on AVX-512 (one kernel body for both).
    d, n, frame = _hard_scene(2, 3, 37, 37, seed=1)
    frames = [frame(i) for i in range(4)]
    one = _run("native", frames, d, n, moving, threads=1, moments=moments)
    many = _run("native", frames, d, n, moving, threads=3, moments=moments)
    for (o1, s1), (o2, s2) in zip(one, many, strict=True):
        assert torch.equal(o1, o2)
        assert torch.equal(s1.nan_to_num(nan=-7.0), s2.nan_to_num(nan=-7.0))


@pytest.mark.parametrize("moments", [False, True])
@pytest.mark.parametrize("channels", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("options", [{}, {"clamp_space": "rgb"}, {"clamp": False, "history_length": False}])
def test_channels_and_options_match_the_torch_path(channels, options, moments):
    d, n, frame = _hard_scene(2, channels, 13, 35, seed=channels)
    frames = [frame(i) for i in range(5)]
    eager = _run("eager", frames, d, n, True, moments=moments, **options)
    native = _run("native", frames, d, n, True, moments=moments, **options)
    for (oe, se), (on, sn) in zip(eager, native, strict=True):
        assert torch.isfinite(on).all()
        torch.testing.assert_close(on, oe, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(sn, se, rtol=1e-5, atol=1e-6, equal_nan=True)


@pytest.mark.parametrize("moments", [False, True])
@pytest.mark.parametrize("moving", [False, True])
def test_batch_equals_images_one_by_one(moving, moments):
    d, n, frame = _hard_scene(3, 3, 11, 17, seed=4)
    frames = [frame(i) for i in range(3)]
    batched = _run("native", frames, d, n, moving, moments=moments)
    for b in range(3):
        one = [(x[b : b + 1], m[b : b + 1]) for x, m in frames]
        single = _run("native", one, d[b : b + 1], n[b : b + 1], moving, moments=moments)
        for (ob, sb), (os_, ss) in zip(batched, single, strict=True):
            assert torch.equal(ob[b : b + 1], os_)
            assert torch.equal(sb[b : b + 1].nan_to_num(nan=-7.0), ss.nan_to_num(nan=-7.0))


@pytest.mark.parametrize("moments", [False, True])
@pytest.mark.parametrize("moving", [False, True])
def test_paths_can_change_from_frame_to_frame(moving, moments):
    # The paths share the history format: eager, native, eager, native... equals eager throughout.
    d, n, frame = _hard_scene(1, 3, 15, 21, seed=7)
    frames = [frame(i) for i in range(6)]
    eager = _run("eager", frames, d, n, moving, moments=moments)
    mixed = TemporalAccumulation(0.1, moments=moments)
    for i, ((x, motion), (want, _)) in enumerate(zip(frames, eager, strict=True)):
        mixed.strategy = "native" if i % 2 else "eager"
        got = mixed(x, motion=motion, depth=d, normal=n) if moving else mixed(x)
        assert mixed.last_path == mixed.strategy
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6)


def test_write_buffer_is_reused_without_gradients_and_fresh_with_them():
    d, n, frame = _hard_scene(1, 3, 8, 9, seed=2)
    t = TemporalAccumulation(strategy="native")
    for i in range(3):
        x, motion = frame(i)
        t(x, motion=motion, depth=d, normal=n)
    a, b = t.history_a.data_ptr(), t.history_b.data_ptr()
    x, motion = frame(3)
    t(x, motion=motion, depth=d, normal=n)
    assert (t.history_a.data_ptr(), t.history_b.data_ptr()) == (a, b)  # one was overwritten in place
    x.requires_grad_()
    out = t(x, motion=motion, depth=d, normal=n)
    assert t.history_b.data_ptr() != b and not t.history_b.requires_grad  # frame 4 writes B afresh
    out.sum().backward()
    assert torch.isfinite(x.grad).all()


def test_native_rejects_non_cpu_tensors():
    t = TemporalAccumulation(strategy="native")
    with pytest.raises(ValueError, match=r"current: strategy='native' runs on CPU tensors, got device meta"):
        t(torch.empty(1, 3, 4, 4, device="meta"))


def test_buffer_errors_name_the_buffer():
    x = torch.rand(1, 3, 4, 5)
    with pytest.raises(
        ValueError, match=r"next_slot: expected a contiguous torch.float32 buffer of shape \(1, 8, 4, 5\)"
    ):
        temporal_op.temporal_moving_native_(
            None,
            x,
            torch.zeros(1, 2, 4, 5),
            torch.ones(1, 1, 4, 5),
            torch.ones(1, 3, 4, 5),
            torch.empty(1, 10, 4, 5),
            0.1,
            True,
            32,
            True,
            2.0,
            "ycocg",
            0.1,
            0.9,
            False,
        )


def test_custom_ops_pass_opcheck():
    # Geometry everywhere and finite inputs: opcheck compares outputs without equal_nan, and the slot
    # stores NaN depth for pixels without geometry.
    g = torch.Generator().manual_seed(3)
    x, motion = torch.rand(1, 3, 6, 7, generator=g), torch.randn(1, 2, 6, 7, generator=g)
    d = 1 + torch.rand(1, 1, 6, 7, generator=g)
    n = torch.nn.functional.normalize(torch.rand(1, 3, 6, 7, generator=g) + 1, dim=1)
    hist = torch.rand(1, 3, 6, 7)
    torch.library.opcheck(temporal_op.temporal_seed_native, (hist, x, 0.1))
    torch.library.opcheck(temporal_op.temporal_seed_native_, (hist, x, torch.empty(1, 3, 6, 7), 0.1))
    for moments in (False, True):
        slot = temporal_op._new_slot(x, moments)
        params = (0.1, True, 32, True, 2.0, "ycocg", 0.1, 0.9, moments)
        temporal_op.temporal_moving_native_(None, x, motion, d, n, slot, *params)
        torch.library.opcheck(temporal_op.temporal_moving_native, (slot, x, motion, d, n, *params))
        fresh = temporal_op._new_slot(x, moments)
        torch.library.opcheck(temporal_op.temporal_moving_native_, (slot, x, motion, d, n, fresh, *params))


@pytest.mark.parametrize("moments", [False, True])
@pytest.mark.parametrize("shift", [(0.25, -0.5), (1.0, 0.0), (-3.0, 2.0)])
def test_smooth_motion_matches_the_torch_path(shift, moments):
    # A uniform shift: whole vectors of taps are consecutive pixels (plain loads instead of gathers), up to
    # the image's edges, where taps fall off screen (gathers of clamped coordinates).
    d, n, frame = _hard_scene(2, 3, 9, 53, seed=11)
    frames = []
    for i in range(4):
        x, motion = frame(i)
        motion = torch.tensor(shift).view(1, 2, 1, 1).expand_as(motion).clone()
        motion[-1, :, 4, 7] = math.nan
        frames.append((x, motion))
    eager = _run("eager", frames, d, n, True, moments=moments)
    native = _run("native", frames, d, n, True, moments=moments)
    for (oe, se), (on, sn) in zip(eager, native, strict=True):
        torch.testing.assert_close(on, oe, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(sn, se, rtol=1e-5, atol=1e-6, equal_nan=True)


@pytest.mark.parametrize("moments", [False, True])
def test_plain_calls_equal_the_operators_bitwise(moments):
    # temporal_*_into: the module's no-gradient calls, the kernels without the operators' dispatch.
    d, n, frame = _hard_scene(2, 3, 7, 37, seed=4)
    x, motion = frame(1)
    hist = torch.rand(2, 3, 7, 37)
    a, b = torch.empty(2, 3, 7, 37), torch.empty(2, 3, 7, 37)
    version = b._version
    out_op = temporal_op.temporal_seed_native_(hist, x, a, 0.1)
    out_plain = temporal_op.temporal_seed_into(hist, x, b, 0.1)
    assert torch.equal(out_op, out_plain) and torch.equal(a, b)
    assert b._version > version  # as the mutating operator's
    params = (0.1, True, 32, True, 2.0, "ycocg", 0.1, 0.9, moments)
    prev = temporal_op._new_slot(x, moments)
    temporal_op.temporal_moving_native_(None, x, motion, d, n, prev, *params)
    sa, sb = temporal_op._new_slot(x, moments), temporal_op._new_slot(x, moments)
    out_op = temporal_op.temporal_moving_native_(prev, x, motion, d, n, sa, *params)
    out_plain = temporal_op.temporal_moving_into(prev, x, motion, d, n, sb, *params)
    assert torch.equal(out_op, out_plain)
    assert torch.equal(sa.view(torch.int32), sb.view(torch.int32))
    with pytest.raises(ValueError, match="next_slot"):
        temporal_op.temporal_moving_into(prev, x, motion, d, n, sb[:, :-1], *params)
