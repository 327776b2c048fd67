"""Tests for torch_ssgi.temporal: the seed's blend, ping-pong history, first frame, NaN policy, precision."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import NATIVE

from torch_ssgi import TemporalAccumulation, temporal_blend

# --- the seed's tests: the pure blend --------------------------------------------------------------


@pytest.fixture(params=["eager", NATIVE])
def strategy(request):
    """Every test that runs the torch temporal path on a hard case runs the native kernels too."""
    return request.param


def test_blend_factor_endpoints_and_seed_value():
    g = torch.Generator().manual_seed(0)
    history, current = torch.rand(2, 3, 5, 7, generator=g), torch.rand(2, 3, 5, 7, generator=g)
    torch.testing.assert_close(temporal_blend(history, current, 0.0), history, rtol=0, atol=0)
    torch.testing.assert_close(temporal_blend(history, current, 1.0), current, rtol=0, atol=0)
    torch.testing.assert_close(temporal_blend(history, current, 0.1), 0.9 * history + 0.1 * current)
    # Hand value: 90% of 10 plus 10% of 20.
    assert temporal_blend(torch.full((1, 1, 1, 1), 10.0), torch.full((1, 1, 1, 1), 20.0), 0.1).item() == 11.0


def test_blend_bad_input():
    h = torch.zeros(1, 3, 4, 4)
    with pytest.raises(ValueError, match=r"blend_factor: expected a number in \[0, 1\], got 1.5"):
        temporal_blend(h, h, 1.5)
    with pytest.raises(ValueError, match=r"current: expected shape \(1, 3, 4, 4\) to match history"):
        temporal_blend(h, torch.zeros(1, 3, 4, 5), 0.1)
    with pytest.raises(TypeError, match=r"history: expected a floating dtype"):
        temporal_blend(h.int(), h, 0.1)


# --- the module: first frame, ping-pong, resets ----------------------------------------------------


def _frames(n, shape=(1, 3, 6, 9), seed=0, dtype=torch.float32):
    g = torch.Generator().manual_seed(seed)
    return [torch.rand(shape, generator=g).to(dtype) for _ in range(n)]


def _expected_sequence(frames, blend):
    """The seed's recurrence with the documented first frame, in float64."""
    out, h = [], None
    for f in frames:
        f = f.double()
        h = f if h is None else h + blend * (f - h)
        out.append(h)
    return out


def test_first_frame_returns_current_then_recurrence(strategy):
    frames = _frames(12)
    temporal = TemporalAccumulation(0.1, strategy=strategy)
    first = temporal(frames[0])
    torch.testing.assert_close(first, frames[0], rtol=0, atol=0)
    outs = [first] + [temporal(f) for f in frames[1:]]
    for got, want in zip(outs, _expected_sequence(frames, 0.1), strict=True):
        torch.testing.assert_close(got.double(), want, rtol=1e-6, atol=1e-6)
    assert temporal.frames_accumulated == 12


def test_ping_pong_alternates_buffers_without_copies(strategy):
    frames = _frames(4)
    temporal = TemporalAccumulation(strategy=strategy)
    assert temporal.history is None
    temporal(frames[0])  # frame 0: reads A (empty), writes B
    assert temporal.history is temporal.history_b and temporal.history_a is None
    b0 = temporal.history_b
    temporal(frames[1])  # frame 1: reads B, writes A
    assert temporal.history is temporal.history_a and temporal.history_b is b0
    a1 = temporal.history_a
    out2 = temporal(frames[2])  # frame 2: reads A, writes B
    assert temporal.history is temporal.history_b and temporal.history_a is a1
    torch.testing.assert_close(temporal.history_b, out2, rtol=0, atol=0)
    # The returned tensor is never written again by later frames.
    kept = out2.clone()
    temporal(frames[3])
    torch.testing.assert_close(out2, kept, rtol=0, atol=0)


def test_advance_false_then_swap_history_equals_forward(strategy):
    frames = _frames(3)
    a, b = TemporalAccumulation(0.3, strategy=strategy), TemporalAccumulation(0.3, strategy=strategy)
    for f in frames:
        out_a = a(f)
        out_b = b(f, advance=False)
        out_b2 = b(f, advance=False)  # re-running the frame overwrites the write buffer, nothing more
        b.swap_history()
        torch.testing.assert_close(out_a, out_b, rtol=0, atol=0)
        torch.testing.assert_close(out_b2, out_b, rtol=0, atol=0)
    torch.testing.assert_close(a.history, b.history, rtol=0, atol=0)
    with pytest.raises(RuntimeError, match="swap_history: no frame has been written"):
        TemporalAccumulation(strategy=strategy).swap_history()


def test_reset_and_layout_changes_reset_history(strategy):
    temporal = TemporalAccumulation(0.5, strategy=strategy)
    temporal(torch.zeros(1, 3, 4, 4))
    temporal.reset()
    assert temporal.history is None and temporal.frames_accumulated == 0
    ones = torch.ones(1, 3, 4, 4)
    torch.testing.assert_close(temporal(ones), ones)  # first frame again
    # Shape change -> first frame.
    twos = torch.full((1, 3, 4, 5), 2.0)
    torch.testing.assert_close(temporal(twos), twos, rtol=0, atol=0)
    # Channel count change -> first frame.
    torch.testing.assert_close(temporal(torch.full((1, 2, 4, 5), 3.0)), torch.full((1, 2, 4, 5), 3.0))
    # Dtype change -> first frame (float64 history for float64 input).
    f64 = torch.full((1, 2, 4, 5), 4.0, dtype=torch.float64)
    torch.testing.assert_close(temporal(f64), f64, rtol=0, atol=0)
    assert temporal.history.dtype == torch.float64
    # The same layout blends.
    assert temporal(torch.zeros_like(f64)).mean().item() == 2.0


def test_history_not_in_state_dict_and_moves_with_module(strategy):
    temporal = TemporalAccumulation(strategy=strategy)
    temporal(torch.rand(1, 3, 4, 4))
    assert temporal.state_dict() == {}
    assert "blend_factor=0.1" in repr(temporal)
    temporal.to(torch.float64)  # buffers follow .to(); a float32 input then restarts cleanly
    out = temporal(torch.ones(1, 3, 4, 4))
    torch.testing.assert_close(out, torch.ones(1, 3, 4, 4))


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float32, torch.float64])
def test_dtypes_and_devices(dtype, device, strategy):
    frames = [f.to(device) for f in _frames(6, dtype=dtype)]
    temporal = TemporalAccumulation(0.2, strategy=strategy).to(device)
    outs = [temporal(f) for f in frames]
    assert all(o.dtype == dtype and o.device == frames[0].device for o in outs)
    assert temporal.history.dtype == (torch.float64 if dtype == torch.float64 else torch.float32)
    want = _expected_sequence([f.cpu() for f in frames], 0.2)[-1]
    tol = {torch.float16: 2**-10, torch.bfloat16: 2**-7}.get(dtype, 1e-6)
    torch.testing.assert_close(outs[-1].cpu().double(), want, rtol=tol, atol=tol)


def test_non_contiguous_input(strategy):
    frames = _frames(3, shape=(1, 3, 7, 5))
    a, b = TemporalAccumulation(strategy=strategy), TemporalAccumulation(strategy=strategy)
    for f in frames:
        ft = f.transpose(2, 3).contiguous().transpose(2, 3)
        assert not ft.is_contiguous()
        torch.testing.assert_close(a(f), b(ft), rtol=0, atol=0)


# --- gradients and memory --------------------------------------------------------------------------


def test_gradcheck_current_frame(strategy):
    temporal = TemporalAccumulation(0.25, strategy=strategy)
    temporal(torch.rand(1, 2, 3, 4, dtype=torch.float64))
    x = torch.rand(1, 2, 3, 4, dtype=torch.float64, requires_grad=True)

    def fn(x):
        return temporal(x, advance=False)

    assert torch.autograd.gradcheck(fn, (x,))


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096


@pytest.mark.skipif(not __import__("os").path.exists("/proc/self/statm"), reason="needs /proc (Linux)")
def test_history_keeps_no_graph_memory_flat_over_1000_frames(strategy):
    temporal = TemporalAccumulation(strategy=strategy)
    g = torch.Generator().manual_seed(1)
    base = torch.rand(1, 3, 128, 128, generator=g)
    rss = []
    for i in range(1000):
        x = (base + 0.01 * i).requires_grad_()
        out = temporal(x)
        if i in (99, 999):
            rss.append(_rss_bytes())
    assert out.requires_grad and not temporal.history.requires_grad and temporal.history.grad_fn is None
    # A graph kept alive through the history would hold ~1000 frames x 196 KiB = ~190 MiB by now.
    assert rss[1] - rss[0] < 32 * 2**20, f"RSS grew by {(rss[1] - rss[0]) / 2**20:.1f} MiB"


# --- hard cases ----------------------------------------------------------------------------------------


def test_non_finite_pixel_does_not_poison_history(strategy):
    frames = _frames(110, shape=(1, 3, 8, 8), seed=3)
    clean, dirty = TemporalAccumulation(strategy=strategy), TemporalAccumulation(strategy=strategy)
    skipped = TemporalAccumulation(
        strategy=strategy
    )  # the bad pixel's expected history: frame 5 never happened there
    for i, f in enumerate(frames):
        bad = f.clone()
        if i == 5:
            bad[0, 1, 3, 4] = math.nan
            bad[0, :, 6, 2] = math.inf
        out_clean, out_dirty = clean(f), dirty(bad)
        if i != 5:
            out_skipped = skipped(f)
        if i == 5:
            assert torch.isfinite(out_dirty).all()
            # Rejected samples return the history, unchanged.
            torch.testing.assert_close(out_dirty[0, :, 3, 4], skipped.history[0, :, 3, 4])
    assert torch.isfinite(out_dirty).all()
    mask = torch.ones(8, 8, dtype=torch.bool)
    mask[3, 4] = mask[6, 2] = False
    torch.testing.assert_close(out_dirty[..., mask], out_clean[..., mask], rtol=0, atol=0)
    torch.testing.assert_close(out_dirty[..., ~mask], out_skipped[..., ~mask], rtol=0, atol=0)


def test_non_finite_first_frame_pixel_stays_empty_until_a_valid_sample(strategy):
    temporal = TemporalAccumulation(0.1, strategy=strategy)
    first = torch.ones(1, 3, 2, 2)
    first[0, 0, 0, 0] = math.nan
    out = temporal(first)
    assert out[0, :, 0, 0].tolist() == [0.0, 0.0, 0.0]  # nothing known yet: 0, not NaN
    second = torch.full((1, 3, 2, 2), 5.0)
    out = temporal(second)
    assert out[0, :, 0, 0].tolist() == [5.0, 5.0, 5.0]  # seeded by its first valid sample
    assert out[0, 0, 1, 1].item() == pytest.approx(1.4)


def test_float16_history_stall_is_avoided(strategy):
    # 10,000 frames of a constant after a different first frame converge to the constant exactly,
    # while a float16 history with the same recurrence stalls several ulp away.
    target = torch.full((1, 4, 2, 2), 0.3, dtype=torch.float16)
    temporal = TemporalAccumulation(0.1, strategy=strategy)
    temporal(torch.zeros_like(target))
    naive = torch.zeros_like(target)
    for _ in range(10_000):
        out = temporal(target)
        naive = torch.lerp(naive, target, 0.1)
    torch.testing.assert_close(out, target, rtol=0, atol=0)
    ulp = 2.0**-12  # float16 spacing in [0.25, 0.5)
    naive_bias = (target.float() - naive.float()).abs().max().item()
    assert naive_bias >= 2 * ulp, "a float16 history should stall; this test would not see the problem"


def test_constant_input_converges_float32(strategy):
    temporal = TemporalAccumulation(0.1, strategy=strategy)
    temporal(torch.full((1, 3, 4, 4), 100.0))
    for _ in range(10_000):
        out = temporal(torch.full((1, 3, 4, 4), 0.7))
    # Steady state of float32 lerp: within a few ulp of the constant.
    assert (out - 0.7).abs().max().item() <= 8 * 2**-24


# --- bad input ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", [-0.1, 1.01, math.nan])
def test_bad_blend_factor(value, strategy):
    with pytest.raises(ValueError, match="blend_factor: expected"):
        TemporalAccumulation(value, strategy=strategy)
    temporal = TemporalAccumulation(strategy=strategy)
    x = torch.rand(1, 3, 4, 4)
    temporal(x)
    before = temporal.history.clone()
    temporal.blend_factor = value
    with pytest.raises(ValueError, match="blend_factor: expected"):
        temporal(torch.zeros_like(x))
    torch.testing.assert_close(temporal.history, before, rtol=0, atol=0)  # state untouched
    assert temporal.frames_accumulated == 1


def test_bad_current_leaves_history_untouched(strategy):
    temporal = TemporalAccumulation(strategy=strategy)
    x = torch.rand(1, 3, 4, 4)
    temporal(x)
    before = temporal.history.clone()
    with pytest.raises(
        ValueError, match=r"current: expected a 4-D tensor \(B, C, H, W\), got shape \(3, 4, 4\)"
    ):
        temporal(x[0])
    with pytest.raises(TypeError, match=r"current: expected a floating dtype .* got torch.int32"):
        temporal(x.int())
    with pytest.raises(TypeError, match=r"current: expected a torch.Tensor, got ndarray"):
        temporal(x.numpy())
    torch.testing.assert_close(temporal.history, before, rtol=0, atol=0)
    with pytest.raises(TypeError, match="blend_factor: expected a real number"):
        TemporalAccumulation("0.1", strategy=strategy)
