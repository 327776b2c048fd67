"""wgpu bilateral blur vs the torch op on the same inputs, including every hard case of the core issue.

Tolerance: the torch result rounded to float16 within 1 float16 ulp (``wgpu_assert_fp16_close`` in
conftest.py says why). Skips without an adapter, except under CI=true, where it fails.
"""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from conftest import make_gbuffer

import torch_ssgi

pytestmark = pytest.mark.wgpu


@pytest.fixture(scope="module")
def tw(wgpu_device):
    import torch_ssgi.wgpu as tw

    return tw


@pytest.fixture(scope="module")
def runner(tw, wgpu_device):
    return tw.TensorBilateralBlur(wgpu_device)


def _both(runner, x, d, n, **kw):
    return runner(x, d, n, **kw), torch_ssgi.bilateral_blur(x, d, n, **kw)


def _hard_gbuffer(B=1, C=3, H=11, W=13, seed=17):
    """Every hard pixel at once: sky, NaN/+-Inf depth, depth 0, NaN/Inf radiance, zero and NaN normals."""
    x, d, n = make_gbuffer(B, C, H, W, seed=seed)
    n[:, :, 0:3, 0:4] = 0.0
    d[:, :, 0:3, 0:4] = math.inf
    d[:, :, 5, 5] = math.nan
    d[:, :, 6, 9] = 0.0
    d[:, :, 8, 2] = -math.inf
    x[:, 1 % C, 4, 7] = math.nan
    x[:, :, 9, 10] = math.inf
    x[:, 0, 2, 11] = -math.inf
    n[:, :, 7, 1] = math.nan
    n[:, :, 10, 0:3] = 0.0  # zero normals with finite depth
    return x, d, n


@pytest.mark.parametrize("size", [(1, 1), (7, 5), (17, 33), (300, 200)])
def test_random_gbuffers(runner, wgpu_assert_fp16_close, size):
    x, d, n = make_gbuffer(2, 3, *size, seed=1)
    out, ref = _both(runner, x, d, n)
    assert out.dtype == torch.float32 and out.shape == x.shape
    wgpu_assert_fp16_close(out, ref)


@pytest.mark.parametrize("channels", [1, 2, 4, 5, 9])
@pytest.mark.parametrize("kernel_size", [1, 3, 9, 11])
def test_channels_and_kernel_sizes(runner, wgpu_assert_fp16_close, channels, kernel_size):
    x, d, n = make_gbuffer(2, channels, 13, 21, seed=channels + kernel_size)
    out, ref = _both(runner, x, d, n, kernel_size=kernel_size, sigma_spatial=1.5)
    wgpu_assert_fp16_close(out, ref)


@pytest.mark.parametrize("width", [1, 31, 32, 33, 64, 97])
def test_row_alignment(runner, wgpu_assert_fp16_close, width):
    # rgba16float readback rows are width * 8 bytes, padded to 256: 32 and 64 are aligned, the rest not.
    x, d, n = make_gbuffer(1, 3, 6, width, seed=width)
    wgpu_assert_fp16_close(*_both(runner, x, d, n))


def test_hard_cases(runner, wgpu_assert_fp16_close):
    x, d, n = _hard_gbuffer()
    for sigma_normal in (16.0, 0.0, 0.5, 2.5):
        out, ref = _both(runner, x, d, n, sigma_normal=sigma_normal)
        wgpu_assert_fp16_close(out, ref)
    # No-geometry pixels keep their own value; NaN/Inf radiance pixels are healed, not spread.
    assert torch.equal(out[..., 0:3, 0:4], x[..., 0:3, 0:4].half().float())
    assert torch.isfinite(out).all()


def test_hard_cases_batched_many_channels(runner, wgpu_assert_fp16_close):
    x, d, n = _hard_gbuffer(B=2, C=7, seed=3)
    x[1, 6, 3, 3] = math.nan  # only in the second RGBA group: the whole pixel is invalid in every group
    out, ref = _both(runner, x, d, n)
    wgpu_assert_fp16_close(out, ref)
    clean = x.clone()
    clean[1, :, 3, 3] = math.nan  # per-pixel policy: same as every channel being NaN
    torch.testing.assert_close(runner(clean, d, n), out, rtol=0, atol=0)


def test_zero_and_unnormalised_normals(runner, wgpu_assert_fp16_close):
    x, d, n = make_gbuffer(2, 3, 9, 12, seed=29)
    unit = F.normalize(n, dim=1)
    scaled = unit * torch.rand(2, 1, 9, 12).add(0.01) * 100
    scaled[:, :, 2:4, 5:8] = 0.0
    out, ref = _both(runner, x, d, scaled)
    wgpu_assert_fp16_close(out, ref)
    unit[:, :, 2:4, 5:8] = 0.0
    wgpu_assert_fp16_close(runner(x, d, unit), ref)


@pytest.mark.parametrize("depth_value", [0.0, math.inf, math.nan])
def test_special_depth_everywhere(runner, wgpu_assert_fp16_close, depth_value):
    x, d, n = make_gbuffer(1, 3, 7, 9, seed=5)
    d[:, :, ::2] = depth_value
    wgpu_assert_fp16_close(*_both(runner, x, d, n))


@pytest.mark.parametrize(
    "sigma_depth,sigma_normal",
    [(1e-6, 16.0), (1e6, 16.0), (0.1, 0.0), (0.1, 1000.0), (1e6, 0.0), (0.1, 0.25)],
)
def test_extreme_sigmas(runner, wgpu_assert_fp16_close, sigma_depth, sigma_normal):
    x, d, n = make_gbuffer(2, 3, 10, 11, seed=31)
    wgpu_assert_fp16_close(*_both(runner, x, d, n, sigma_depth=sigma_depth, sigma_normal=sigma_normal))


@pytest.mark.parametrize("size", [(1, 1), (1, 7), (7, 1), (2, 3)])
def test_images_smaller_than_kernel(runner, wgpu_assert_fp16_close, size):
    x, d, n = make_gbuffer(1, 3, *size, seed=37)
    for k in (5, 9):
        wgpu_assert_fp16_close(*_both(runner, x, d, n, kernel_size=k))


def test_float16_hdr(runner, wgpu_assert_fp16_close):
    x, d, n = make_gbuffer(2, 3, 12, 12, seed=41)
    hdr = (x * 3e4).clamp_max(6e4).half()  # up to 6e4: float16's largest finite value is 65504
    d16, n16 = d.half(), n.half()
    out, ref = _both(runner, hdr, d16, n16)
    assert out.dtype == torch.float16
    wgpu_assert_fp16_close(out, ref)


def test_float32_beyond_float16_range_is_clamped(runner, wgpu_assert_fp16_close):
    x, d, n = make_gbuffer(1, 3, 8, 9, seed=43)
    big = x * 5e5  # up to 1e6
    big[0, 0, 0, 0] = -1e6
    d[0, 0, 0, 0] = math.nan  # no geometry: the fallback value itself is out of range
    out, ref = _both(runner, big, d, n)
    assert out.abs().max() == 65504.0  # clamped, never inf
    wgpu_assert_fp16_close(out, ref)


def test_all_weights_underflow_falls_back_to_centre(runner):
    x = torch.rand(1, 2, 3, 3)
    d = torch.arange(9.0).view(1, 1, 3, 3)
    n = torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1).expand(1, 3, 3, 3).contiguous()
    x[0, :, 1, 1] = math.nan
    out = runner(x, d, n, kernel_size=3, sigma_depth=1e-3)
    assert out[0, :, 1, 1].tolist() == [0.0, 0.0]  # the centre, sanitised, never 0/0
    x[0, :, 1, 1] = 0.25
    assert torch.equal(runner(x, d, n, kernel_size=3, sigma_depth=1e-3), x.half().float())
    # Zero normal at a finite depth with sigma_normal > 0: even the centre's own weight is 0.
    n0 = n.clone()
    n0[0, :, 1, 1] = 0.0
    out = runner(x, d, n0, kernel_size=3, sigma_depth=10.0)
    assert out[0, :, 1, 1].tolist() == [0.25, 0.25]


def test_dtypes_and_layouts(runner, wgpu_assert_fp16_close):
    x, d, n = make_gbuffer(2, 3, 9, 14, seed=11)
    ref = torch_ssgi.bilateral_blur(x, d, n)
    out64 = runner(x.double(), d.double(), n.double())
    assert out64.dtype == torch.float64
    wgpu_assert_fp16_close(out64, ref)
    outbf = runner(x.bfloat16(), d.bfloat16(), n.bfloat16())
    assert outbf.dtype == torch.bfloat16
    torch.testing.assert_close(
        outbf.float(),
        torch_ssgi.bilateral_blur(x.bfloat16(), d.bfloat16(), n.bfloat16()).float(),
        rtol=1e-2,
        atol=1e-2,
    )  # bfloat16 output: one bfloat16 ulp (2^-8 relative)
    cl = [t.contiguous(memory_format=torch.channels_last) for t in (x, d, n)]
    wgpu_assert_fp16_close(runner(*cl), ref)
    wide = [torch.stack([t, -t], dim=-1)[..., 0] for t in (x, d, n)]  # non-contiguous, same values
    assert not wide[0].is_contiguous()
    wgpu_assert_fp16_close(runner(*wide), ref)


def test_runner_reuses_resources_per_size(runner):
    x, d, n = make_gbuffer(2, 3, 9, 14, seed=2)
    first = runner(x, d, n)
    frames, guides = runner._frames, runner._guides
    again = runner(x, d, n, sigma_normal=4.0)
    assert runner._frames is frames and runner._guides is guides
    assert not torch.equal(first, again)
    runner(*make_gbuffer(1, 3, 9, 14))
    assert runner._frames is not frames
    assert torch.equal(runner(x, d, n), first)


def test_function_form(tw, wgpu_assert_fp16_close):
    x, d, n = make_gbuffer(1, 4, 6, 10, seed=9)
    kw = dict(kernel_size=3, sigma_spatial=1.0, sigma_depth=0.2, sigma_normal=8.0)
    wgpu_assert_fp16_close(tw.bilateral_blur(x, d, n, **kw), torch_ssgi.bilateral_blur(x, d, n, **kw))


def test_bad_input(runner):
    x, d, n = make_gbuffer(1, 3, 6, 10)
    with pytest.raises(ValueError, match=r"depth: expected shape \(1, 1, 6, 10\)"):
        runner(x, d[..., :5], n)
    with pytest.raises(ValueError, match=r"normal: expected shape \(B, 3, H, W\) with 3 channels"):
        runner(x, d, n[:, :2])
    with pytest.raises(ValueError, match="radiance: expected a 4-D tensor"):
        runner(x[0], d, n)
    with pytest.raises(TypeError, match="radiance: expected a floating dtype"):
        runner(x.int(), d, n)
    with pytest.raises(TypeError, match="depth: expected dtype torch.float32"):
        runner(x, d.double(), n)
    with pytest.raises(ValueError, match="kernel_size: expected an odd int >= 1, got 4"):
        runner(x, d, n, kernel_size=4)
    with pytest.raises(ValueError, match="sigma_depth: expected a number > 0, got 0.0"):
        runner(x, d, n, sigma_depth=0)
    with pytest.raises(ValueError, match="sigma_normal: expected a number >= 0, got -1.0"):
        runner(x, d, n, sigma_normal=-1)


# --- the seed's host struct: the caller's textures and encoder -----------------------------------------


def _texture(device, array, fmt):
    import wgpu

    from torch_ssgi.wgpu._transfer import create_texture, upload

    usage = wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST
    H, W = array.shape[:2]
    tex, view = create_texture(device, W, H, fmt, usage)
    upload(device.queue, tex, array)
    return tex, view


def _output(device, W, H):
    import wgpu

    from torch_ssgi.wgpu._transfer import create_texture

    return create_texture(
        device, W, H, "rgba16float", wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC
    )


def _read(device, textures, W, H):
    from torch_ssgi.wgpu._transfer import Readback

    rb = Readback(device, W, H, len(textures))
    encoder = device.create_command_encoder()
    rb.copy(encoder, textures)
    device.queue.submit([encoder.finish()])
    return rb.read().permute(0, 3, 1, 2)  # (count, 4, H, W)


def test_seed_dispatch_into_user_textures(tw, wgpu_device, wgpu_assert_fp16_close):
    W, H = 37, 19
    x, d, n = make_gbuffer(1, 4, H, W, seed=13)
    x16 = x.half()  # an SSGI target in rgba16float, as a renderer would have it
    ssgi = _texture(wgpu_device, x16[0].permute(1, 2, 0).contiguous().numpy(), "rgba16float")
    depth = _texture(wgpu_device, d[0, 0].contiguous().numpy(), "r32float")
    n4 = torch.cat([n, torch.zeros(1, 1, H, W)], dim=1)
    normal = _texture(wgpu_device, n4[0].permute(1, 2, 0).contiguous().numpy(), "rgba32float")
    out_a, out_b = _output(wgpu_device, W, H), _output(wgpu_device, W, H)
    blur = tw.BilateralBlur(wgpu_device)  # the seed's defaults: 5, 2.0, 0.1, 16.0
    encoder = wgpu_device.create_command_encoder()
    blur.dispatch(encoder, ssgi[1], depth[1], normal[1], out_a[1], W, H)
    blur.sigma_normal, blur.kernel_size = 0.0, 3  # a second dispatch in the same encoder, other params
    blur.dispatch(encoder, ssgi[1], depth[1], normal[1], out_b[1], W, H)
    wgpu_device.queue.submit([encoder.finish()])
    got = _read(wgpu_device, [out_a[0], out_b[0]], W, H)
    xs = x16.float()
    wgpu_assert_fp16_close(got[0:1], torch_ssgi.bilateral_blur(xs, d, n))
    wgpu_assert_fp16_close(got[1:2], torch_ssgi.bilateral_blur(xs, d, n, kernel_size=3, sigma_normal=0.0))


def test_seed_dispatch_validates(tw, wgpu_device):
    blur = tw.BilateralBlur(wgpu_device)
    small, big = _output(wgpu_device, 4, 4)[1], _output(wgpu_device, 8, 4)[1]
    encoder = wgpu_device.create_command_encoder()
    with pytest.raises(ValueError, match="output_view: expected a texture of at least 8x4, got 4x4"):
        blur.dispatch(encoder, big, big, big, small, 8, 4)
    with pytest.raises(TypeError, match="ssgi_view: expected a wgpu.GPUTextureView"):
        blur.dispatch(encoder, "tex", small, small, small, 4, 4)
    with pytest.raises(ValueError, match="width: expected an int >= 1, got 0"):
        blur.dispatch(encoder, small, small, small, small, 0, 4)
    blur.sigma_spatial = -1.0
    with pytest.raises(ValueError, match="sigma_spatial: expected a number > 0"):
        blur.dispatch(encoder, small, small, small, small, 4, 4)
    with pytest.raises(TypeError, match="device: expected a wgpu.GPUDevice"):
        tw.BilateralBlur("cpu")


@pytest.mark.parametrize("mapped_range", [True, False])
def test_staged_uploads_keep_padding_zero_across_calls(
    tw, wgpu_device, wgpu_assert_fp16_close, monkeypatch, mapped_range
):
    # Uploads fill a persistent mapped buffer in place (or, without wgpu-py's mapped-range view, a host
    # copy that write_mapped sends); RGBA packing of 3 or 5 channels never writes the padding channels, so
    # they must stay 0 from call to call or a NaN/garbage texel would mark valid pixels invalid.
    import torch_ssgi.wgpu._transfer as transfer

    monkeypatch.setattr(transfer, "USE_MAPPED_RANGE", mapped_range)
    runner = tw.TensorBilateralBlur(wgpu_device)
    for seed, channels in [(1, 3), (2, 3), (3, 3), (4, 5), (5, 5)]:
        x, d, n = make_gbuffer(2, channels, 9, 70, seed=seed)
        frames, _ = runner._resources(x)
        assert frames.staged._direct is (
            mapped_range and hasattr(frames.staged.buffer, "_experimental_get_mapped_range")
        )
        wgpu_assert_fp16_close(*_both(runner, x, d, n))
