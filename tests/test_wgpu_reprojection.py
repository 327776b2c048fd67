"""wgpu moving mode (shaders/temporal_reproject.wgsl) vs torch ``TemporalAccumulation(..., motion=...)``.

Frame by frame over 10-20 frame sequences: sub-pixel random motion over a G-buffer with depth steps and
normal creases, a moving box with disocclusions, NaN / Inf / huge motion, NaN and Inf samples, sky pixels
(infinite depth, zero or NaN normals), all four combinations of history length and clamping, RGB and YCoCg
boxes, C = 1..4, float16 input, odd sizes down to 1x1.

Tolerance. The wgpu output is float16 (an ``rgba16float`` texture, rounded to nearest even in the shader),
the torch output float32; the float32 histories of both agree to float32 rounding (accumulation order,
fma contraction, ``1 / sqrt``), measured at <= 5e-7 absolute on values up to 2 (a few float32 ulp) after 15
frames. So each output is compared with torch's rounded to float16:
``|out - fp16(ref)| <= OUT_ULPS * ulp16(ref) + OUT_ATOL`` with ``OUT_ULPS = 2`` (two float32 values that
close round to the same float16 or to neighbours; measured: at most 1 ulp) and ``OUT_ATOL = 1e-6``
for values near zero, where a float16 ulp (down to 2^-24) is smaller than the float32 history's
difference. Histories: radiance ``rtol = atol = 4e-6``, same empty (NaN) pixels; history length and aux
(depth, normal) within 1e-6 and the same no-geometry (NaN) pixels (measured: identical). Tap acceptance
itself is exact: tap positions ``floor(x + motion)`` and the depth / normal tests run in float32 on the
same values, so one rejected tap of difference would show as an error of many ulp.

Skips without an adapter, except under CI=true, where it fails.
"""

from __future__ import annotations

import math

import pytest
import torch

import torch_ssgi

pytestmark = pytest.mark.wgpu

OUT_ULPS = 2
OUT_ATOL = 1e-6
HIST_TOL = 4e-6


@pytest.fixture(scope="module")
def tw(wgpu_device):
    import torch_ssgi.wgpu as tw

    return tw


def _ulp16(x):
    return torch.exp2(torch.floor(torch.log2(x.abs().double().clamp_min(2.0**-14))) - 10)


def _assert_output(out, ref):
    assert out.shape == ref.shape and out.dtype == ref.dtype
    assert torch.isfinite(out).all()
    r16 = ref.double().clamp(-65504, 65504).half().double()
    err = (out.double() - r16).abs()
    bound = OUT_ULPS * _ulp16(r16) + OUT_ATOL
    worst = (err / bound).max().item()
    assert worst <= 1.0, f"output off by {(err / _ulp16(r16)).max().item():.2f} float16 ulp"


def _assert_state(gpu, ref):
    """The wgpu float32 history (radiance, length, aux) against the torch module's state."""
    radiance, length, aux = gpu.read_history()
    want_r, want_len = ref.history, ref.history_length
    want_aux = torch.cat(ref.history_guides, dim=1)
    assert torch.equal(torch.isnan(radiance), torch.isnan(want_r)), "empty history pixels differ"
    torch.testing.assert_close(
        radiance.nan_to_num(), want_r.float().nan_to_num(), rtol=HIST_TOL, atol=HIST_TOL
    )
    torch.testing.assert_close(length, want_len.float(), rtol=1e-6, atol=1e-6)
    assert torch.equal(torch.isnan(aux[:, :1]), torch.isnan(want_aux[:, :1])), "no-geometry pixels differ"
    torch.testing.assert_close(aux.nan_to_num(), want_aux.float().nan_to_num(), rtol=1e-6, atol=1e-6)
    return length


def _both(tw, wgpu_device, blend=0.1, **options):
    return (
        tw.TensorReprojectingTemporalAccumulation(blend, device=wgpu_device, **options),
        torch_ssgi.TemporalAccumulation(blend, **options),
    )


def _scene(B, C, H, W, seed=0):
    """A depth plane with a step at W // 2 and normals with a crease at H // 2 (the base G-buffer)."""
    g = torch.Generator().manual_seed(seed)
    xs = torch.arange(W).view(1, 1, 1, W).expand(B, 1, H, W)
    ys = torch.arange(H).view(1, 1, H, 1).expand(B, 1, H, W)
    depth = 1.0 + 0.5 * (xs >= W // 2).float()
    normal = torch.zeros(B, 3, H, W)
    normal[:, 2] = 1.0
    normal[:, 0] = torch.where(ys >= H // 2, 0.75, 0.0)[:, 0]
    return g, depth, normal


def _frame(g, depth, normal, C, i, hard=True):
    """Frame ``i``: noisy radiance, sub-pixel random motion, jittered G-buffer, and the hard pixels."""
    B, _, H, W = depth.shape
    x = torch.rand(B, C, H, W, generator=g) * 2
    m = (torch.rand(B, 2, H, W, generator=g) - 0.5) * 3 + 0.3 * math.sin(i)
    d = depth + 0.02 * torch.rand(B, 1, H, W, generator=g)
    n = (normal + 0.1 * torch.randn(B, 3, H, W, generator=g)) * (0.5 + torch.rand(B, 1, H, W, generator=g))
    if hard and H * W >= 16:
        x[0, C - 1, i % H, (3 * i) % W] = math.nan  # one channel: the whole sample is invalid
        x[B - 1, 0, (i + 2) % H, i % W] = math.inf
        m[0, 0, (2 * i) % H, (i + 1) % W] = math.nan  # NaN motion: restart, never propagated
        m[B - 1, 1, (i + 3) % H, (2 * i) % W] = -math.inf
        m[0, :, (i + 1) % H, (i + 5) % W] = 1e30  # huge finite motion: off screen
        d[:, :, :2, : W // 4] = math.inf  # sky: infinite depth, zero normals
        n[:, :, :2, : W // 4] = 0.0
        n[:, :, H - 1, (2 * i) % W] = math.nan  # NaN normal: no geometry this frame
        if i % 4 == 3:
            x[:, :, H // 2, :] = math.nan  # a whole invalid row: histories held
    return x, m, d, n


@pytest.mark.parametrize("clamp", [True, False], ids=["clamp", "noclamp"])
@pytest.mark.parametrize("history_length", [True, False], ids=["length", "nolength"])
def test_random_subpixel_motion_all_modes(tw, wgpu_device, history_length, clamp):
    B, C, H, W = 2, 3, 17, 33
    gpu, ref = _both(tw, wgpu_device, history_length=history_length, clamp=clamp)
    g, depth, normal = _scene(B, C, H, W)
    lengths = []
    for i in range(16):
        if i == 10:
            gpu.blend_factor = ref.blend_factor = 0.3  # the public attribute, read each frame
        x, m, d, n = _frame(g, depth, normal, C, i)
        _assert_output(gpu(x, motion=m, depth=d, normal=n), ref(x, motion=m, depth=d, normal=n))
        lengths.append(_assert_state(gpu, ref))
        assert gpu.frames_accumulated == ref.frames_accumulated == i + 1
    # The sequence exercised both accumulation and disocclusion.
    assert lengths[-1].max() >= 6 and (lengths[-1] <= 1).any()


@pytest.mark.parametrize(
    ("C", "space"), [(1, "ycocg"), (2, "rgb"), (3, "rgb"), (4, "ycocg")], ids=["C1", "C2", "C3rgb", "C4"]
)
def test_channels_and_clip_space(tw, wgpu_device, C, space):
    B, H, W = 1, 9, 14
    gpu, ref = _both(tw, wgpu_device, 0.2, clamp_space=space, clamp_gamma=1.0, max_history=5)
    g, depth, normal = _scene(B, C, H, W, seed=C)
    for i in range(10):
        x, m, d, n = _frame(g, depth, normal, C, i)
        _assert_output(gpu(x, motion=m, depth=d, normal=n), ref(x, motion=m, depth=d, normal=n))
        _assert_state(gpu, ref)


@pytest.mark.parametrize(
    "size", [(1, 1), (1, 17), (33, 1), (16, 16), (17, 33)], ids=lambda s: f"{s[0]}x{s[1]}"
)
def test_odd_sizes(tw, wgpu_device, size):
    H, W = size
    gpu, ref = _both(tw, wgpu_device)
    g, depth, normal = _scene(1, 3, H, W, seed=H * 100 + W)
    for i in range(10):
        x, m, d, n = _frame(g, depth, normal, 3, i, hard=H * W > 1)
        if H * W == 1:  # the hard pixels one at a time: NaN motion, an invalid sample, sky
            m = torch.full_like(m, math.nan) if i == 4 else m
            x = torch.full_like(x, math.nan) if i in (5, 6) else x
            d = torch.full_like(d, math.inf) if i == 8 else d
        _assert_output(gpu(x, motion=m, depth=d, normal=n), ref(x, motion=m, depth=d, normal=n))
        _assert_state(gpu, ref)


def _box_scene(x0, H=20, W=40, box_w=10):
    radiance = torch.full((1, 3, H, W), 0.2)
    depth = torch.full((1, 1, H, W), 10.0)
    radiance[..., 5:15, x0 : x0 + box_w] = 1.0
    depth[..., 5:15, x0 : x0 + box_w] = 2.0
    normal = torch.zeros(1, 3, H, W)
    normal[:, 2] = 1.0
    return radiance, depth, normal


@pytest.mark.parametrize("noise", [0.0, 0.05], ids=["clean", "noisy"])
def test_moving_box_disocclusion(tw, wgpu_device, noise):
    g = torch.Generator().manual_seed(7)
    gpu, ref = _both(tw, wgpu_device)
    for step in range(12):
        x0 = 2 + 2 * step
        radiance, depth, normal = _box_scene(x0)
        radiance = radiance + noise * torch.rand(radiance.shape, generator=g)
        motion = torch.zeros(1, 2, 20, 40)
        motion[:, 0, 5:15, x0 : x0 + 10] = -2.0 - (0.25 if step % 2 else 0.0)  # box: 2 px, sometimes 2.25
        out = gpu(radiance, motion=motion, depth=depth, normal=normal)
        _assert_output(out, ref(radiance, motion=motion, depth=depth, normal=normal))
        length = _assert_state(gpu, ref)
        if step > 0:
            revealed = (Ellipsis, slice(5, 15), slice(x0 - 2, x0))
            assert (length[revealed] == 1).all()  # restarted this frame
            if noise == 0.0:
                assert torch.equal(out, radiance.half().float())  # no trail of the box, anywhere


def test_float16_input(tw, wgpu_device):
    B, C, H, W = 1, 3, 8, 12
    gpu, ref = _both(tw, wgpu_device)
    g, depth, normal = _scene(B, C, H, W, seed=5)
    for i in range(10):
        x, m, d, n = _frame(g, depth, normal, C, i)
        x, m, d, n = (t.half() for t in (x, m, d, n))
        out, want = gpu(x, motion=m, depth=d, normal=n), ref(x, motion=m, depth=d, normal=n)
        assert out.dtype == torch.float16
        _assert_output(out.float(), want.float())
        _assert_state(gpu, ref)


def test_reset_size_change_and_mode_switch(tw, wgpu_device, wgpu_assert_fp16_close):
    gpu, ref = _both(tw, wgpu_device)
    g, depth, normal = _scene(1, 3, 6, 7, seed=9)
    for i in range(12):
        if i == 3:
            gpu.reset()
            ref.reset()
        if i == 6:
            g, depth, normal = _scene(2, 3, 5, 9, seed=10)  # a size change restarts both
        x, m, d, n = _frame(g, depth, normal, 3, i)
        if i in (8, 9):  # the seed mode in between: a mode switch restarts both, each way
            wgpu_assert_fp16_close(gpu(x), ref(x))
            assert gpu.frames_accumulated == ref.frames_accumulated
            continue
        _assert_output(gpu(x, motion=m, depth=d, normal=n), ref(x, motion=m, depth=d, normal=n))
        _assert_state(gpu, ref)
        assert gpu.frames_accumulated == ref.frames_accumulated
    assert gpu.frames_accumulated == 2  # frames 10, 11 after the switch back


def test_bad_input(tw, wgpu_device):
    gpu = tw.TensorReprojectingTemporalAccumulation(device=wgpu_device)
    x, m = torch.rand(1, 3, 4, 5), torch.zeros(1, 2, 4, 5)
    d, n = torch.ones(1, 1, 4, 5), torch.ones(1, 3, 4, 5)
    with pytest.raises(ValueError, match="current channels: the wgpu moving mode takes 1 to 4 channels"):
        gpu(torch.rand(1, 5, 4, 5), motion=m, depth=d, normal=n)
    with pytest.raises(ValueError, match=r"motion: expected shape \(1, 2, 4, 5\)"):
        gpu(x, motion=torch.zeros(1, 2, 4, 6), depth=d, normal=n)
    with pytest.raises(ValueError, match="motion: expected shape"):
        gpu(x, motion=torch.zeros(1, 3, 4, 5), depth=d, normal=n)
    with pytest.raises(ValueError, match="normal: required in the moving mode"):
        gpu(x, motion=m, depth=d)
    with pytest.raises(ValueError, match="max_history: expected an int >= 1"):
        tw.TensorReprojectingTemporalAccumulation(device=wgpu_device, max_history=0)
    with pytest.raises(ValueError, match="clamp_gamma: expected a number > 0"):
        tw.TensorReprojectingTemporalAccumulation(device=wgpu_device, clamp_gamma=0.0)
    with pytest.raises(RuntimeError, match="read_history: no moving-mode frame"):
        gpu.read_history()


# --- the host struct: the caller's textures and encoder, ping-pong A/B ----------------------------------


def test_host_struct_dispatch_and_ping_pong(tw, wgpu_device):
    import wgpu

    from torch_ssgi.wgpu._transfer import Readback, create_texture, pack_rgba, upload

    H, W = 7, 10
    use = wgpu.TextureUsage
    sampled = use.TEXTURE_BINDING | use.COPY_DST
    cur, motion, normal = (create_texture(wgpu_device, W, H, "rgba32float", sampled) for _ in range(3))
    depth = create_texture(wgpu_device, W, H, "r32float", sampled)
    out = create_texture(wgpu_device, W, H, "rgba16float", use.STORAGE_BINDING | use.COPY_SRC)
    temporal = tw.ReprojectingTemporalAccumulation(wgpu_device, W, H, 0.1, channels=3)
    ref = torch_ssgi.TemporalAccumulation(0.1)
    rb = Readback(wgpu_device, W, H, 1)
    g, base_d, base_n = _scene(1, 3, H, W, seed=11)
    seen = []
    for i in range(6):
        x, m, d, n = _frame(g, base_d, base_n, 3, i, hard=False)
        for (tex, _), t in ((cur, x), (motion, m), (normal, n)):
            upload(wgpu_device.queue, tex, pack_rgba(t)[0, 0].numpy())
        upload(wgpu_device.queue, depth[0], d[0, 0].contiguous().numpy())
        read_before = temporal.read_index
        encoder = wgpu_device.create_command_encoder()
        temporal.dispatch(encoder, cur[1], motion[1], depth[1], normal[1], out[1], W, H)
        rb.copy(encoder, [out[0]])
        wgpu_device.queue.submit([encoder.finish()])
        temporal.swap_history()
        seen.append((read_before, temporal.read_index))
        _assert_output(rb.read().permute(0, 3, 1, 2)[:, :3].float(), ref(x, motion=m, depth=d, normal=n))
    assert seen == [(0, 1), (1, 0)] * 3 and temporal.frames_accumulated == 6
    with pytest.raises(RuntimeError, match="swap_history: no dispatch"):
        temporal.swap_history()
    encoder = wgpu_device.create_command_encoder()
    with pytest.raises(ValueError, match="width, height: expected the history size 10x7, got 9x7"):
        temporal.dispatch(encoder, cur[1], motion[1], depth[1], normal[1], out[1], 9, 7)
    with pytest.raises(TypeError, match="motion_view: expected a wgpu.GPUTextureView"):
        temporal.dispatch(encoder, cur[1], None, depth[1], normal[1], out[1], W, H)
    with pytest.raises(ValueError, match="channels: the wgpu moving mode takes 1 to 4 channels"):
        tw.ReprojectingTemporalAccumulation(wgpu_device, W, H, channels=5)
    temporal.reset()
    assert temporal.read_index == 0 and temporal.frames_accumulated == 0
