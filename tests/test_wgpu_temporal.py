"""wgpu temporal accumulation vs torch ``TemporalAccumulation``, frame by frame, and the seed's host struct.

Outputs are compared as the torch output rounded to float16 within 1 float16 ulp (see
``wgpu_assert_fp16_close`` in conftest.py); the float32 histories are compared directly. Skips without an
adapter, except under CI=true, where it fails.
"""

from __future__ import annotations

import math

import pytest
import torch

import torch_ssgi

pytestmark = pytest.mark.wgpu


@pytest.fixture(scope="module")
def tw(wgpu_device):
    import torch_ssgi.wgpu as tw

    return tw


def _frame(i, shape, dtype=torch.float32):
    g = torch.Generator().manual_seed(100 + i)
    x = torch.rand(shape, generator=g) * 4 - 1
    if i % 3 == 1:  # NaN / Inf samples, different pixels each time, sometimes only in one channel
        B, C, H, W = shape
        x[0, C - 1, i % H, (2 * i) % W] = math.nan
        x[B - 1, 0, (i + 1) % H, i % W] = math.inf
        x[:, :, 0, 0] = -math.inf
    return x.to(dtype)


def _history_of(tensor_module):
    """The wgpu runner's float32 history the next frame reads, as (B, C, H, W)."""
    from torch_ssgi.wgpu._transfer import Readback

    frames = tensor_module._frames
    B, C, H, W = frames.shape
    textures = [p.history_textures[p.read_index] for p in tensor_module._passes]
    rb = Readback(tensor_module.device, W, H, len(textures), "rgba32float")
    encoder = tensor_module.device.create_command_encoder()
    rb.copy(encoder, textures)
    tensor_module.device.queue.submit([encoder.finish()])
    packed = rb.read().view(B, frames.groups, H, W, 4)
    return packed.permute(0, 1, 4, 2, 3).reshape(B, -1, H, W)[:, :C]


def _assert_same_history(gpu, ref):
    nan_g, nan_r = torch.isnan(gpu), torch.isnan(ref)
    assert torch.equal(nan_g, nan_r), "empty history pixels differ"
    torch.testing.assert_close(gpu[~nan_g], ref[~nan_r], rtol=4e-6, atol=4e-6)


def test_twenty_frames_with_reset_and_size_change(tw, wgpu_device, wgpu_assert_fp16_close):
    gpu = tw.TensorTemporalAccumulation(blend_factor=0.1, device=wgpu_device)
    ref = torch_ssgi.TemporalAccumulation(blend_factor=0.1)
    shape = (2, 5, 9, 13)  # two RGBA groups, width not row-aligned
    for i in range(20):
        if i == 8:
            gpu.reset()
            ref.reset()
        if i == 13:
            shape = (1, 3, 7, 4)  # a size change resets both
        if i == 16:
            gpu.blend_factor = ref.blend_factor = 0.6  # the public attribute, read each frame
        x = _frame(i, shape)
        out, want = gpu(x), ref(x)
        assert out.shape == x.shape and out.dtype == x.dtype
        wgpu_assert_fp16_close(out, want)
        _assert_same_history(_history_of(gpu), ref.history)
        assert gpu.frames_accumulated == ref.frames_accumulated
    assert gpu.frames_accumulated == 7  # frames 13..19 after the size change


def test_nan_policy_table(tw, wgpu_device):
    gpu = tw.TensorTemporalAccumulation(blend_factor=0.25, device=wgpu_device)
    a = torch.tensor([1.0, math.nan, 2.0, math.nan]).view(1, 1, 1, 4).expand(1, 3, 1, 4).contiguous()
    a[0, 2, 0, 2] = math.inf  # one channel non-finite: the whole pixel is an invalid sample
    first = gpu(a)
    # valid+empty -> current; invalid+empty -> 0 (and stays empty)
    assert first[0, :, 0].tolist() == [[1.0, 0.0, 0.0, 0.0]] * 3
    b = torch.tensor([3.0, 5.0, math.nan, math.nan]).view(1, 1, 1, 4).expand(1, 3, 1, 4).contiguous()
    second = gpu(b)
    # valid+filled -> blend; valid+empty -> current (seeded now); invalid+empty -> 0
    assert second[0, 0, 0].tolist() == [1.5, 5.0, 0.0, 0.0]
    c = torch.full((1, 3, 1, 4), math.nan)
    third = gpu(c)  # invalid+filled -> history unchanged
    assert third[0, 0, 0].tolist() == [1.5, 5.0, 0.0, 0.0]
    assert torch.isnan(_history_of(gpu)[0, :, 0, 2:]).all()


def test_first_frame_is_current_and_constant_input_converges(tw, wgpu_device):
    gpu = tw.TensorTemporalAccumulation(blend_factor=0.1, device=wgpu_device)
    ref = torch_ssgi.TemporalAccumulation(blend_factor=0.1)
    start = torch.zeros(1, 4, 3, 5, dtype=torch.float16)
    assert torch.equal(gpu(start), start)
    ref(start)
    one = torch.full((1, 4, 3, 5), 0.7, dtype=torch.float16)
    for _ in range(200):  # a float16 history would stall ~5 ulp short of 0.7
        out, want = gpu(one), ref(one)
    assert out.dtype == torch.float16
    assert torch.equal(out, want)
    assert (out.float() - 0.7).abs().max() <= 2.0**-11  # within one float16 ulp of the input
    _assert_same_history(_history_of(gpu), ref.history)


def test_dtype_change_resets(tw, wgpu_device):
    gpu = tw.TensorTemporalAccumulation(device=wgpu_device)
    gpu(torch.ones(1, 3, 4, 4))
    gpu(torch.ones(1, 3, 4, 4))
    assert gpu.frames_accumulated == 2
    out = gpu(torch.zeros(1, 3, 4, 4, dtype=torch.float16))
    assert gpu.frames_accumulated == 1 and torch.equal(out, torch.zeros_like(out))


def test_bad_input(tw, wgpu_device):
    gpu = tw.TensorTemporalAccumulation(device=wgpu_device)
    with pytest.raises(ValueError, match="current: expected a 4-D tensor"):
        gpu(torch.ones(3, 4, 4))
    with pytest.raises(TypeError, match="current: expected a floating dtype"):
        gpu(torch.ones(1, 3, 4, 4, dtype=torch.int32))
    gpu.blend_factor = 1.5
    with pytest.raises(ValueError, match=r"blend_factor: expected a number in \[0, 1\], got 1.5"):
        gpu(torch.ones(1, 3, 4, 4))
    with pytest.raises(ValueError, match="blend_factor: expected a number in"):
        tw.TensorTemporalAccumulation(blend_factor=-0.1, device=wgpu_device)


# --- the seed's host struct: the caller's textures and encoder, ping-pong A/B --------------------------


def _user_textures(device, W, H, frames):
    import wgpu

    from torch_ssgi.wgpu._transfer import create_texture, upload

    current = create_texture(
        device, W, H, "rgba32float", wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST
    )
    output = create_texture(
        device, W, H, "rgba16float", wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC
    )
    return (
        current,
        output,
        lambda i: upload(device.queue, current[0], frames[i][0].permute(1, 2, 0).contiguous().numpy()),
    )


def test_seed_dispatch_and_ping_pong(tw, wgpu_device, wgpu_assert_fp16_close):
    from torch_ssgi.wgpu._transfer import Readback

    W, H = 11, 6
    frames = [_frame(i, (1, 4, H, W)) for i in range(6)]
    (cur_tex, cur_view), (out_tex, out_view), upload_frame = _user_textures(wgpu_device, W, H, frames)
    temporal = tw.TemporalAccumulation(wgpu_device, W, H)
    temporal.blend_factor = 0.1
    ref = torch_ssgi.TemporalAccumulation(0.1)
    rb = Readback(wgpu_device, W, H, 1)
    hist = Readback(wgpu_device, W, H, 1, "rgba32float")
    seen = []
    for i, x in enumerate(frames):
        upload_frame(i)
        read_before = temporal.read_index
        encoder = wgpu_device.create_command_encoder()
        temporal.dispatch(encoder, cur_view, out_view, W, H)
        rb.copy(encoder, [out_tex])
        hist.copy(encoder, [temporal.history_textures[1 - read_before]])  # the texture written this frame
        wgpu_device.queue.submit([encoder.finish()])
        temporal.swap_history()
        seen.append((read_before, temporal.read_index))
        want = ref(x)
        wgpu_assert_fp16_close(rb.read().permute(0, 3, 1, 2), want)
        _assert_same_history(hist.read().permute(0, 3, 1, 2), ref.history)
    # Frame N reads A and writes B, frame N+1 reads B and writes A.
    assert seen == [(0, 1), (1, 0)] * 3
    assert temporal.frames_accumulated == 6


def test_seed_dispatch_without_swap_recomputes_the_frame(tw, wgpu_device):
    from torch_ssgi.wgpu._transfer import Readback

    W, H = 5, 3
    frames = [torch.full((1, 4, H, W), 1.0), torch.full((1, 4, H, W), 0.0)]
    (_, cur_view), (out_tex, out_view), upload_frame = _user_textures(wgpu_device, W, H, frames)
    temporal = tw.TemporalAccumulation(wgpu_device, W, H, blend_factor=0.5)
    rb = Readback(wgpu_device, W, H, 1)

    def run(i):
        upload_frame(i)
        encoder = wgpu_device.create_command_encoder()
        temporal.dispatch(encoder, cur_view, out_view, W, H)
        rb.copy(encoder, [out_tex])
        wgpu_device.queue.submit([encoder.finish()])
        return rb.read()

    with pytest.raises(RuntimeError, match="swap_history: no dispatch"):
        temporal.swap_history()
    assert torch.all(run(0) == 1.0)
    temporal.swap_history()
    assert torch.all(run(1) == 0.5)
    assert torch.all(run(1) == 0.5)  # not swapped: the same history is read again
    temporal.swap_history()
    assert torch.all(run(1) == 0.25)
    temporal.reset()
    assert torch.all(run(1) == 0.0) and temporal.read_index == 0


def test_seed_dispatch_validates(tw, wgpu_device):
    temporal = tw.TemporalAccumulation(wgpu_device, 8, 4)
    view = temporal.history_view
    encoder = wgpu_device.create_command_encoder()
    with pytest.raises(ValueError, match="width, height: expected the history size 8x4, got 4x4"):
        temporal.dispatch(encoder, view, view, 4, 4)
    with pytest.raises(TypeError, match="current_view: expected a wgpu.GPUTextureView"):
        temporal.dispatch(encoder, None, view, 8, 4)
    with pytest.raises(ValueError, match="height: expected an int >= 1, got 0"):
        tw.TemporalAccumulation(wgpu_device, 8, 0)
    with pytest.raises(ValueError, match="blend_factor: expected a number in"):
        tw.TemporalAccumulation(wgpu_device, 8, 4, blend_factor=2.0)
