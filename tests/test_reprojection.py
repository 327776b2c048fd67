"""Tests for the moving mode of TemporalAccumulation: reprojection, disocclusion, history length, clamping."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import NATIVE

from torch_ssgi import TemporalAccumulation
from torch_ssgi.clamping import clip_box, clip_history, rgb_to_ycocg
from torch_ssgi.reprojection import reproject, unit_normals


@pytest.fixture(params=["eager", NATIVE])
def strategy(request):
    """Every test that runs the torch temporal path on a hard case runs the native kernels too."""
    return request.param


def _flat_gbuffer(B=1, H=16, W=20, depth=5.0):
    d = torch.full((B, 1, H, W), depth)
    n = torch.zeros(B, 3, H, W)
    n[:, 2] = 1.0
    return d, n


def _texture(H, W, shift_x=0.0, C=3):
    """A smooth texture (low frequencies, so bilinear interpolation is nearly exact) moved by shift_x."""
    y = torch.arange(H).view(1, 1, H, 1).float() + 0.5
    x = torch.arange(W).view(1, 1, 1, W).float() + 0.5 - shift_x
    chans = [torch.sin(x * 0.21 + k) * torch.cos(y * 0.17 - k) * 0.4 + 0.5 for k in range(C)]
    return torch.cat(chans, dim=1)


def test_static_moving_mode_without_features_equals_seed_mode(strategy):
    g = torch.Generator().manual_seed(0)
    frames = [torch.rand(1, 3, 9, 11, generator=g) for _ in range(8)]
    d, n = _flat_gbuffer(H=9, W=11)
    seed = TemporalAccumulation(0.1, strategy=strategy)
    moving = TemporalAccumulation(0.1, history_length=False, clamp=False, strategy=strategy)
    zero = torch.zeros(1, 2, 9, 11)
    for f in frames:
        torch.testing.assert_close(moving(f, motion=zero, depth=d, normal=n), seed(f), rtol=1e-6, atol=1e-7)


def test_history_length_gives_running_mean_then_blend_factor(strategy):
    g = torch.Generator().manual_seed(1)
    frames = [torch.rand(1, 3, 6, 7, generator=g) for _ in range(14)]
    d, n = _flat_gbuffer(H=6, W=7)
    temporal = TemporalAccumulation(0.1, clamp=False, strategy=strategy)
    zero = torch.zeros(1, 2, 6, 7)
    expected = None
    for i, f in enumerate(frames):
        out = temporal(f, motion=zero, depth=d, normal=n)
        alpha = max(0.1, 1.0 / (i + 1))
        expected = f if expected is None else expected + alpha * (f - expected)
        torch.testing.assert_close(out, expected, rtol=1e-5, atol=1e-6)
        if i < 9:  # 1/(n+1) >= 0.1: exactly the running mean so far
            torch.testing.assert_close(out, torch.stack(frames[: i + 1]).mean(0), rtol=1e-5, atol=1e-6)
    assert temporal.history_length.unique().tolist() == [14.0]
    capped = TemporalAccumulation(max_history=4, strategy=strategy)
    for f in frames[:6]:
        capped(f, motion=zero, depth=d, normal=n)
    assert capped.history_length.unique().tolist() == [4.0]


def test_subpixel_translation_reprojects_previous_frame():
    H, W, t = 24, 32, 1.35  # content moves right by 1.35 px: prev_pixel = pixel - 1.35
    d, n = _flat_gbuffer(H=H, W=W)
    prev = _texture(H, W)
    current = _texture(H, W, shift_x=t)
    slot = torch.cat([prev, torch.ones(1, 1, H, W), d, n], dim=1)
    motion = torch.zeros(1, 2, H, W)
    motion[:, 0] = -t
    history, length, weight = reproject(
        slot, 3, motion, d, unit_normals(n), depth_threshold=0.1, normal_threshold=0.9
    )
    inner = (Ellipsis, slice(None), slice(2, None))  # columns 0, 1 come from off screen
    # Linear interpolation error bound in x: max|f''| / 8 = 0.4 * 0.21^2 / 8 = 2.2e-3.
    torch.testing.assert_close(history[inner], current[inner], rtol=0, atol=2.3e-3)
    assert torch.isnan(history[..., 0]).all() and (length[..., 0] == 0).all()  # off screen: restart
    assert (weight[inner] > 0.999).all()


def _box_scene(x0, H=20, W=40, box_w=10):
    """Background at depth 10 (value 0.2), a box at depth 2 (value 1.0) over columns [x0, x0 + box_w)."""
    radiance = torch.full((1, 3, H, W), 0.2)
    depth = torch.full((1, 1, H, W), 10.0)
    radiance[..., 5:15, x0 : x0 + box_w] = 1.0
    depth[..., 5:15, x0 : x0 + box_w] = 2.0
    n = torch.zeros(1, 3, H, W)
    n[:, 2] = 1.0
    return radiance, depth, n


def test_disocclusion_restarts_and_leaves_no_trail(strategy):
    temporal = TemporalAccumulation(0.1, strategy=strategy)
    for step in range(4):
        x0 = 10 + 3 * step
        radiance, depth, n = _box_scene(x0)
        motion = torch.zeros(1, 2, 20, 40)
        motion[:, 0, 5:15, x0 : x0 + 10] = -3.0  # box pixels came from 3 px to the left
        out = temporal(radiance, motion=motion, depth=depth, normal=n)
        if step > 0:
            revealed = (Ellipsis, slice(5, 15), slice(x0 - 3, x0))
            assert (temporal.history_length[revealed] == 1).all()  # restarted this frame
            torch.testing.assert_close(out[revealed], radiance[revealed], rtol=0, atol=0)  # no trail
            torch.testing.assert_close(out, radiance, rtol=0, atol=1e-6)  # the whole frame is clean
    assert temporal.history_length[..., 0, 0].item() == 4  # background kept accumulating


def test_seed_mode_smears_under_the_same_motion(strategy):
    # The reason the moving mode exists: the seed blend leaves a trail of the box behind it.
    temporal = TemporalAccumulation(0.1, strategy=strategy)
    for step in range(2):
        radiance, _, _ = _box_scene(10 + 3 * step)
        out = temporal(radiance)
    assert (out[..., 5:15, 10:13] - 0.2).abs().min() > 0.5


def test_clipped_history_stays_in_the_clip_box(strategy):
    g = torch.Generator().manual_seed(3)
    current = torch.rand(2, 3, 12, 15, generator=g)
    valid = torch.rand(2, 1, 12, 15, generator=g) > 0.1
    history = torch.rand(2, 3, 12, 15, generator=g) * 3 - 1
    for space in ("ycocg", "rgb"):
        low, high = clip_box(current, valid, 1.0, space)
        clipped = clip_history(history, low, high, space)
        inner = clipped if space == "rgb" else rgb_to_ycocg(clipped)
        assert (inner >= low - 1e-5).all() and (inner <= high + 1e-5).all()
    # In the module: the output lies between the clipped history and the current sample.
    d, n = _flat_gbuffer(2, 12, 15)
    temporal = TemporalAccumulation(
        0.1, clamp_space="rgb", clamp_gamma=1.0, history_length=False, strategy=strategy
    )
    zero = torch.zeros(2, 2, 12, 15)
    temporal(history, motion=zero, depth=d, normal=n)
    out = temporal(current, motion=zero, depth=d, normal=n)
    low, high = clip_box(current, torch.ones_like(valid), 1.0, "rgb")
    lo, hi = low - 1e-5, high + 1e-5
    assert ((out >= lo) & (out <= hi)).all()


def test_clamping_removes_ghosting_of_a_changed_surface(strategy):
    d, n = _flat_gbuffer(H=10, W=10)
    zero = torch.zeros(1, 2, 10, 10)
    ghosty = TemporalAccumulation(0.1, clamp=False, history_length=False, strategy=strategy)
    clamped = TemporalAccumulation(0.1, clamp=True, history_length=False, strategy=strategy)
    for t in (ghosty, clamped):
        for _ in range(5):
            t(torch.full((1, 3, 10, 10), 1.0), motion=zero, depth=d, normal=n)
    after = torch.full((1, 3, 10, 10), 0.1)  # lighting changed, same surface: no disocclusion
    assert (ghosty(after, motion=zero, depth=d, normal=n) - 0.1).abs().min() > 0.5
    torch.testing.assert_close(clamped(after, motion=zero, depth=d, normal=n), after, rtol=0, atol=1e-4)


def test_nan_motion_restarts_and_is_not_propagated(strategy):
    d, n = _flat_gbuffer(H=8, W=8)
    temporal = TemporalAccumulation(0.1, clamp=False, strategy=strategy)
    motion = torch.zeros(1, 2, 8, 8)
    temporal(torch.full((1, 3, 8, 8), 1.0), motion=motion, depth=d, normal=n)
    motion[0, 0, 3, 3] = math.nan
    motion[0, 1, 4, 5] = math.inf
    out = temporal(torch.full((1, 3, 8, 8), 0.5), motion=motion, depth=d, normal=n)
    assert torch.isfinite(out).all()
    assert out[0, 0, 3, 3].item() == 0.5 and out[0, 0, 4, 5].item() == 0.5  # restarted: the current sample
    assert out[0, 0, 0, 0].item() == pytest.approx(0.75)  # elsewhere: mean of two frames (length 1 -> 1/2)


def test_sky_accumulates_with_sky_and_not_with_geometry(strategy):
    d, n = _flat_gbuffer(H=6, W=6)
    d[..., :, :3] = math.inf
    n[..., :, :3] = 0.0
    temporal = TemporalAccumulation(0.1, clamp=False, history_length=False, strategy=strategy)
    zero = torch.zeros(1, 2, 6, 6)
    temporal(torch.ones(1, 3, 6, 6), motion=zero, depth=d, normal=n)
    out = temporal(torch.zeros(1, 3, 6, 6), motion=zero, depth=d, normal=n)
    torch.testing.assert_close(out, torch.full_like(out, 0.9))  # sky to sky and surface to surface
    # Geometry appears where the sky was: it must not inherit the sky's history.
    d2, n2 = _flat_gbuffer(H=6, W=6)
    out = temporal(torch.zeros(1, 3, 6, 6), motion=zero, depth=d2, normal=n2)
    assert (out[..., :3] == 0).all() and (out[..., 3:] > 0.8).all()


def test_gradcheck_moving_mode(strategy):
    d, n = (t.double() for t in _flat_gbuffer(H=4, W=5))
    motion = torch.full((1, 2, 4, 5), 0.3, dtype=torch.float64)
    temporal = TemporalAccumulation(0.2, strategy=strategy)
    temporal(torch.rand(1, 3, 4, 5, dtype=torch.float64), motion=motion, depth=d, normal=n)
    x = torch.rand(1, 3, 4, 5, dtype=torch.float64, requires_grad=True)

    def fn(x):
        return temporal(x, motion=motion, depth=d, normal=n, advance=False)

    assert torch.autograd.gradcheck(fn, (x,))


@pytest.mark.skipif(not __import__("os").path.exists("/proc/self/statm"), reason="needs /proc (Linux)")
def test_long_random_motion_run_stays_finite_and_flat(strategy):
    g = torch.Generator().manual_seed(5)
    H, W = 48, 64
    d = 1.0 + torch.rand(1, 1, H, W, generator=g)
    n = torch.nn.functional.normalize(
        torch.randn(1, 3, H, W, generator=g) + torch.tensor([0, 0, 3.0]).view(1, 3, 1, 1), dim=1
    )
    temporal = TemporalAccumulation(0.1, strategy=strategy)
    rss = []
    for i in range(1000):
        x = torch.rand(1, 3, H, W, generator=g).requires_grad_()
        motion = torch.randn(1, 2, H, W, generator=g) * 2
        out = temporal(x, motion=motion, depth=d, normal=n)
        if i in (99, 999):
            with open("/proc/self/statm") as f:
                rss.append(int(f.read().split()[1]) * 4096)
    assert torch.isfinite(out).all() and not temporal.history_length.requires_grad
    assert rss[1] - rss[0] < 32 * 2**20


def test_bad_moving_inputs(strategy):
    d, n = _flat_gbuffer(H=8, W=8)
    x = torch.rand(1, 3, 8, 8)
    temporal = TemporalAccumulation(strategy=strategy)
    temporal(x, motion=torch.zeros(1, 2, 8, 8), depth=d, normal=n)
    before = temporal.history.clone()
    with pytest.raises(
        ValueError, match=r"motion: expected shape \(B, 2, H, W\) with 2 channels, got \(1, 3, 8, 8\)"
    ):
        temporal(x, motion=torch.zeros(1, 3, 8, 8), depth=d, normal=n)
    with pytest.raises(
        ValueError,
        match=r"motion: expected shape \(1, 2, 8, 8\) to match current \(1, 3, 8, 8\), got \(1, 2, 8, 7\)",
    ):
        temporal(x, motion=torch.zeros(1, 2, 8, 7), depth=d, normal=n)
    with pytest.raises(ValueError, match=r"depth: required in the moving mode"):
        temporal(x, motion=torch.zeros(1, 2, 8, 8), normal=n)
    with pytest.raises(ValueError, match=r"normal: expected shape \(1, 3, 8, 8\) to match current"):
        temporal(x, motion=torch.zeros(1, 2, 8, 8), depth=d, normal=n[:, :, :4])
    torch.testing.assert_close(temporal.history, before, rtol=0, atol=0)
    for kwargs, pattern in [
        ({"max_history": 0}, r"max_history: expected an int >= 1, got 0"),
        ({"clamp_gamma": 0}, r"clamp_gamma: expected a number > 0, got 0.0"),
        ({"clamp_space": "hsv"}, r"clamp_space: expected one of 'ycocg', 'rgb', got 'hsv'"),
        ({"depth_threshold": -1}, r"depth_threshold: expected a number > 0"),
        ({"normal_threshold": 2}, r"normal_threshold: expected a number in \[-1, 1\], got 2"),
    ]:
        with pytest.raises(ValueError, match=pattern):
            TemporalAccumulation(**kwargs, strategy=strategy)


def test_switching_modes_restarts_history(strategy):
    d, n = _flat_gbuffer(H=4, W=4)
    temporal = TemporalAccumulation(strategy=strategy)
    temporal(torch.ones(1, 3, 4, 4))
    out = temporal(torch.zeros(1, 3, 4, 4), motion=torch.zeros(1, 2, 4, 4), depth=d, normal=n)
    assert (out == 0).all() and temporal.frames_accumulated == 1


@pytest.mark.slow
def test_compiled_moving_mode_equals_eager_frame_by_frame(monkeypatch):
    # Tiles of 5 rows over 23 rows (an overlapping last tile), B = 2, random motion with NaN vectors,
    # NaN radiance, sky pixels and a depth step (disocclusion): the compiled reprojection must give the
    # eager results on every frame.
    import torch_ssgi.temporal_moving as temporal_module

    monkeypatch.setattr(temporal_module, "MOVING_TILE_PIXELS", 5 * 2 * 17)
    g = torch.Generator().manual_seed(11)
    B, H, W = 2, 23, 17
    d = (
        1.0
        + 0.5 * (torch.arange(W) >= 9).float().expand(B, 1, H, W)
        + 0.01 * torch.rand(B, 1, H, W, generator=g)
    )
    n = torch.nn.functional.normalize(
        torch.randn(B, 3, H, W, generator=g) + torch.tensor([0, 0, 3.0]).view(1, 3, 1, 1), dim=1
    )
    n[:, :, :3, :4] = 0.0  # sky
    eager, compiled = TemporalAccumulation(0.1), TemporalAccumulation(0.1, compiled=True)
    assert "compiled=True" in repr(compiled)
    for frame in range(6):
        x = torch.rand(B, 3, H, W, generator=g)
        x[0, 1, frame, frame] = math.nan
        motion = torch.randn(B, 2, H, W, generator=g) * 1.5
        motion[1, :, 4, 5] = math.nan
        want = eager(x, motion=motion, depth=d, normal=n)
        got = compiled(x, motion=motion, depth=d, normal=n)
        torch.testing.assert_close(got, want, rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(compiled.history_length, eager.history_length, rtol=0, atol=1e-6)
