"""Tests for torch_ssgi.bilateral: the seed's formula, the strategies, dtypes, gradients, bad input."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from conftest import NATIVE, make_gbuffer
from reference import reference_bilateral_blur

import torch_ssgi
from torch_ssgi import BilateralBlur, bilateral_blur, gaussian_weights

# Every strategy but "compiled", whose torch.compile builds take seconds (its own tests are marked slow).
DIRECT = ["fused", "unfold", NATIVE]


# --- the seed's tests -------------------------------------------------------------------------------


def test_gaussian_weights_values():
    w = gaussian_weights(5, 2.0)
    assert len(w) == 25
    assert w[12] == 1.0  # centre
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            assert w[(dy + 2) * 5 + dx + 2] == pytest.approx(math.exp(-(dy * dy + dx * dx) / 8.0), rel=1e-15)
    # Hand value: corner of a 5x5 window, |q - p|^2 = 8, sigma 2 -> exp(-1).
    assert w[0] == pytest.approx(0.36787944117144233, rel=1e-15)


def test_weight_falls_as_depth_difference_grows():
    # A 1x2 image: pixel 0 holds 0, pixel 1 holds 1. With flat normals, out(0) = w / (1 + w) where
    # w = gaussian(1) * exp(-|dd| / sigma_depth), so it must fall strictly as |dd| grows.
    x = torch.tensor([[[[0.0, 1.0]]]])
    n = torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1).expand(1, 3, 1, 2)
    outs = []
    for dd in [0.0, 0.01, 0.05, 0.1, 0.3]:
        depth = torch.tensor([[[[1.0, 1.0 + dd]]]])
        outs.append(bilateral_blur(x, depth, n, kernel_size=3)[0, 0, 0, 0].item())
    assert all(a > b for a, b in zip(outs, outs[1:], strict=False))
    # Clamped coordinates: the 3x3 window at pixel 0 sees pixel 0 at 6 positions and pixel 1 at 3.
    g1, g2 = math.exp(-1 / 8), math.exp(-2 / 8)
    w_far = (g1 + 2 * g2) * math.exp(-0.3 / 0.1)
    w_near = 1 + 2 * g1 + 2 * g1 + g2 * 0  # centre column: dy = -1, 0, 1 (clamped), dx = -1 (clamped)
    w_near = 1 + 2 * g1 + (g1 + 2 * g2)
    assert outs[-1] == pytest.approx(w_far / (w_near + w_far), rel=1e-5)


# --- smoke, shapes, module == function -----------------------------------------------------------


@pytest.mark.parametrize("shape", [(1, 1, 1, 1), (2, 3, 7, 5), (1, 4, 17, 33), (3, 7, 5, 9), (1, 2, 1, 12)])
@pytest.mark.parametrize("strategy", DIRECT)
def test_shapes(shape, strategy):
    B, C, H, W = shape
    x, d, n = make_gbuffer(B, C, H, W)
    out = bilateral_blur(x, d, n, strategy=strategy)
    assert out.shape == x.shape and out.dtype == x.dtype
    assert torch.isfinite(out).all()


def test_module_equals_function(gbuffer):
    x, d, n = gbuffer
    blur = BilateralBlur(kernel_size=7, sigma_spatial=1.5, sigma_depth=0.2, sigma_normal=8.0)
    expected = bilateral_blur(x, d, n, kernel_size=7, sigma_spatial=1.5, sigma_depth=0.2, sigma_normal=8.0)
    torch.testing.assert_close(blur(x, d, n), expected, rtol=0, atol=0)
    assert "kernel_size=7" in repr(blur) and "strategy='auto'" in repr(blur)
    assert list(blur.state_dict()) == []


# --- the oracle --------------------------------------------------------------------------------------


@pytest.mark.parametrize("strategy", DIRECT)
@pytest.mark.parametrize(
    "size,kernel_size", [((1, 1), 5), ((7, 5), 5), ((17, 33), 5), ((5, 9), 3), ((9, 4), 7), ((6, 6), 1)]
)
def test_matches_float64_reference(size, kernel_size, strategy):
    x, d, n = make_gbuffer(2, 3, *size, dtype=torch.float64)
    ref = reference_bilateral_blur(x, d, n, kernel_size, tiny=torch.finfo(torch.float64).tiny)
    out = bilateral_blur(x, d, n, kernel_size=kernel_size, strategy=strategy)
    torch.testing.assert_close(out, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("strategy", DIRECT)
@pytest.mark.parametrize("sigmas", [(2.0, 0.1, 16.0), (0.7, 0.03, 0.5), (5.0, 1.0, 0.0), (1.0, 0.1, 3.3)])
def test_reference_other_sigmas(sigmas, strategy):
    s, sd, sn = sigmas
    x, d, n = make_gbuffer(1, 2, 9, 11, dtype=torch.float64, seed=3)
    ref = reference_bilateral_blur(x, d, n, 5, s, sd, sn, tiny=torch.finfo(torch.float64).tiny)
    out = bilateral_blur(x, d, n, sigma_spatial=s, sigma_depth=sd, sigma_normal=sn, strategy=strategy)
    torch.testing.assert_close(out, ref, rtol=1e-12, atol=1e-12)


# --- strategies agree ----------------------------------------------------------------------------


def test_strategies_agree_float32_multi_tile(monkeypatch):
    # Force many tiles on both tiled paths so tile seams are exercised.
    import torch_ssgi.bilateral as bilateral

    monkeypatch.setattr(bilateral, "FUSED_TILE_PIXELS", 3 * 37 * 2)
    x, d, n = make_gbuffer(2, 3, 29, 37, seed=5)
    fused = bilateral_blur(x, d, n, strategy="fused")
    unfold = bilateral_blur(x, d, n, strategy="unfold", tile_bytes=1)  # one row per tile
    whole = bilateral_blur(x, d, n, strategy="unfold", tile_bytes=2**30)  # one tile
    ref = reference_bilateral_blur(x, d, n).float()
    for out in (fused, unfold, whole):
        torch.testing.assert_close(out, ref, rtol=2e-6, atol=2e-6)
    torch.testing.assert_close(fused, unfold, rtol=1e-6, atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("kernel_size", [1, 3, 5, 7])
def test_compiled_matches_reference_across_tiles(monkeypatch, kernel_size):
    # Tiles of 8 rows over 2 x 29 rows: several tiles, an overlapping last tile and the eager edge strips.
    import torch_ssgi.bilateral as bilateral

    monkeypatch.setattr(bilateral, "COMPILED_TILE_PIXELS", 8 * 2 * 23)
    x, d, n = make_gbuffer(2, 3, 29, 23, seed=7)
    compiled = bilateral_blur(x, d, n, kernel_size=kernel_size, strategy="compiled")
    ref = reference_bilateral_blur(x, d, n, kernel_size=kernel_size).float()
    torch.testing.assert_close(compiled, ref, rtol=2e-6, atol=2e-6)
    fused = bilateral_blur(x, d, n, kernel_size=kernel_size, strategy="fused")
    torch.testing.assert_close(compiled, fused, rtol=1e-6, atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("size", [(1, 9), (5, 5), (6, 31), (13, 1)])
def test_compiled_small_images(size):
    # Fewer interior rows than the window radius fall back to the eager path; 6 rows has 2 interior rows.
    x, d, n = make_gbuffer(1, 2, *size, seed=3)
    out = bilateral_blur(x, d, n, strategy="compiled")
    torch.testing.assert_close(out.double(), reference_bilateral_blur(x, d, n), rtol=2e-6, atol=2e-6)


@pytest.mark.slow
def test_compiled_hard_cases_half_precision_and_channels_last():
    x, d, n = _hard_gbuffer()
    out = bilateral_blur(x, d, n, strategy="compiled")
    assert torch.isfinite(out).all()
    torch.testing.assert_close(out.double(), reference_bilateral_blur(x, d, n), rtol=2e-6, atol=2e-6)
    h = [t.half() for t in make_gbuffer(1, 3, 16, 21, seed=4)]
    torch.testing.assert_close(
        bilateral_blur(*h, strategy="compiled"), bilateral_blur(*h), rtol=1e-3, atol=1e-3
    )
    assert bilateral_blur(*h, strategy="compiled").dtype == torch.float16
    cl = [t.contiguous(memory_format=torch.channels_last) for t in make_gbuffer(1, 3, 16, 21, seed=5)]
    compiled = bilateral_blur(*cl, strategy="compiled")
    torch.testing.assert_close(compiled, bilateral_blur(*cl), rtol=1e-6, atol=1e-6)


@pytest.mark.slow
def test_compiled_gradients_match_fused():
    x, d, n = (t.double().requires_grad_() for t in make_gbuffer(1, 2, 11, 9, seed=6))
    for strategy in ("compiled", "fused"):
        out = bilateral_blur(x, d, n, kernel_size=3, strategy=strategy)
        grads = torch.autograd.grad((out * out).sum(), (x, d, n))
        if strategy == "compiled":
            compiled_grads = grads
    for a, b in zip(compiled_grads, grads, strict=True):
        assert torch.isfinite(a).all()
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-10)


@pytest.mark.slow
def test_module_under_torch_compile():
    x, d, n = make_gbuffer(1, 3, 12, 20, seed=8)
    blur = BilateralBlur()
    compiled = torch.compile(blur)
    torch.testing.assert_close(compiled(x, d, n), blur(x, d, n), rtol=1e-6, atol=1e-6)


# --- layouts, dtypes, devices ----------------------------------------------------------------------


@pytest.mark.parametrize("strategy", DIRECT)
def test_non_contiguous_and_channels_last(strategy):
    x, d, n = make_gbuffer(2, 3, 13, 21)
    expected = bilateral_blur(x, d, n, strategy=strategy)
    # Transposed storage: build (B, C, W, H) tensors and transpose back to (B, C, H, W).
    xt, dt, nt = (t.transpose(2, 3).contiguous().transpose(2, 3) for t in (x, d, n))
    assert not xt.is_contiguous()
    torch.testing.assert_close(bilateral_blur(xt, dt, nt, strategy=strategy), expected, rtol=1e-6, atol=1e-6)
    xc, dc, nc = (t.contiguous(memory_format=torch.channels_last) for t in (x, d, n))
    torch.testing.assert_close(bilateral_blur(xc, dc, nc, strategy=strategy), expected, rtol=1e-6, atol=1e-6)
    # A strided slice of a bigger tensor.
    big = torch.zeros(2, 6, 13, 42)
    big[:, ::2, :, ::2] = x
    torch.testing.assert_close(
        bilateral_blur(big[:, ::2, :, ::2], d, n, strategy=strategy), expected, rtol=1e-6, atol=1e-6
    )


# float16 / bfloat16: accumulated in float32, so the only error is the final rounding (half an ulp)
# plus the input's own rounding, which the reference sees too (it gets the same low-precision inputs).
@pytest.mark.parametrize(
    "dtype,tol",
    [(torch.float64, 1e-12), (torch.float32, 2e-6), (torch.float16, 2**-10), (torch.bfloat16, 2**-7)],
)
@pytest.mark.parametrize("strategy", DIRECT)
def test_dtypes(dtype, tol, strategy, device):
    if strategy == "native" and torch.device(device).type != "cpu":
        pytest.skip("strategy='native' is CPU only (its CUDA error is tested in test_native_bilateral)")
    x, d, n = make_gbuffer(2, 3, 9, 14, dtype=dtype, device=device, seed=11)
    out = bilateral_blur(x, d, n, strategy=strategy)
    assert out.dtype == dtype and out.device == x.device
    tiny = torch.finfo(torch.float64 if dtype == torch.float64 else torch.float32).tiny
    ref = reference_bilateral_blur(x, d, n, tiny=tiny)
    torch.testing.assert_close(out.double().cpu(), ref, rtol=tol, atol=tol)


# --- gradients -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("strategy", DIRECT)
@pytest.mark.parametrize("sigma_normal", [16.0, 0.5, 0.0])
def test_gradcheck(strategy, sigma_normal):
    x, d, n = (t.requires_grad_() for t in make_gbuffer(1, 2, 5, 6, dtype=torch.float64, seed=13))

    def fn(x, d, n):
        return bilateral_blur(x, d, n, kernel_size=3, sigma_normal=sigma_normal, strategy=strategy)

    assert torch.autograd.gradcheck(fn, (x, d, n), eps=1e-6, atol=1e-6)


# --- hard cases ------------------------------------------------------------------------------------


def _hard_gbuffer(dtype=torch.float32):
    """An 11x13 frame with every hard pixel at once: sky, NaN/Inf depth and radiance, zero normals."""
    x, d, n = make_gbuffer(1, 3, 11, 13, dtype=torch.float64, seed=17)
    n[:, :, 0:3, 0:4] = 0.0  # zero-length normals (sky patch)
    d[:, :, 0:3, 0:4] = math.inf  # sky at infinity
    d[:, :, 5, 5] = math.nan
    d[:, :, 6, 9] = 0.0  # depth 0 is an ordinary depth
    d[:, :, 8, 2] = -math.inf
    x[:, 1, 4, 7] = math.nan
    x[:, :, 9, 10] = math.inf
    x[:, 0, 2, 11] = -math.inf
    n[:, :, 7, 1] = math.nan
    return tuple(t.to(dtype) for t in (x, d, n))


@pytest.mark.parametrize("strategy", DIRECT)
def test_hard_cases_match_reference(strategy):
    x, d, n = _hard_gbuffer()
    out = bilateral_blur(x, d, n, strategy=strategy)
    assert torch.isfinite(out).all()
    torch.testing.assert_close(out.double(), reference_bilateral_blur(x, d, n), rtol=2e-6, atol=2e-6)


@pytest.mark.parametrize("strategy", DIRECT)
def test_non_finite_radiance_does_not_spread_and_heals(strategy):
    x, d, n = make_gbuffer(1, 3, 9, 9, seed=19)
    clean = bilateral_blur(x, d, n, strategy=strategy)
    x_bad = x.clone()
    x_bad[0, :, 4, 4] = math.nan
    out = bilateral_blur(x_bad, d, n, strategy=strategy)
    assert torch.isfinite(out).all()
    # The bad pixel is filtered from its neighbours: the same as excluding its sample.
    x_hole = x.clone()
    x_hole[0, :, 4, 4] = math.inf
    torch.testing.assert_close(out, bilateral_blur(x_hole, d, n, strategy=strategy))
    # Pixels outside its window are untouched by it.
    far = torch.ones(9, 9, dtype=torch.bool)
    far[2:7, 2:7] = False
    torch.testing.assert_close(out[..., far], clean[..., far], rtol=0, atol=0)


@pytest.mark.parametrize("strategy", DIRECT)
def test_sky_pixels_keep_their_value_and_take_no_weight(strategy):
    x, d, n = make_gbuffer(1, 3, 8, 10, seed=23)
    n[:, :, :, :5] = 0.0  # left half: no normal (sky)
    out = bilateral_blur(x, d, n, strategy=strategy)
    torch.testing.assert_close(out[..., :5], x[..., :5], rtol=0, atol=0)  # fallback: the centre value
    # The right half ignores the sky: same as blurring the right half alone with clamping at its edge,
    # except within r of the boundary, where clamping repeats the edge; compare interior columns.
    alone = bilateral_blur(x[..., 5:], d[..., 5:], n[..., 5:], strategy=strategy)
    torch.testing.assert_close(out[..., 7:], alone[..., 2:], rtol=1e-6, atol=1e-6)


def test_unnormalised_normals_equal_unit_normals():
    x, d, n = make_gbuffer(2, 3, 9, 12, seed=29)
    unit = F.normalize(n, dim=1)
    scaled = unit * torch.rand(2, 1, 9, 12).add(0.01) * 100
    torch.testing.assert_close(bilateral_blur(x, d, scaled), bilateral_blur(x, d, unit), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("sigma_depth,sigma_normal", [(1e-6, 16.0), (1e6, 16.0), (0.1, 0.0), (0.1, 1000.0)])
@pytest.mark.parametrize("strategy", DIRECT)
def test_extreme_sigmas(sigma_depth, sigma_normal, strategy):
    x, d, n = make_gbuffer(1, 3, 10, 11, seed=31)
    out = bilateral_blur(x, d, n, sigma_depth=sigma_depth, sigma_normal=sigma_normal, strategy=strategy)
    assert torch.isfinite(out).all()
    ref = reference_bilateral_blur(x, d, n, 5, 2.0, sigma_depth, sigma_normal)
    # float32 rounding of cos (~6e-8) is amplified sigma_normal times in cos^sigma_normal.
    tol = max(1e-5, sigma_normal * 1e-7)
    torch.testing.assert_close(out.double(), ref, rtol=tol, atol=tol)
    if sigma_depth == 1e-6:  # depths 0.01 apart: every neighbour weight underflows, out = centre
        distinct = 1.0 + 0.01 * torch.arange(110.0).view(1, 1, 10, 11)
        out = bilateral_blur(
            x, distinct, n, sigma_depth=sigma_depth, sigma_normal=sigma_normal, strategy=strategy
        )
        torch.testing.assert_close(out, x, rtol=1e-6, atol=0)


@pytest.mark.parametrize("strategy", DIRECT)
def test_all_weights_underflow_falls_back_to_centre(strategy):
    # The centre has a valid normal but a NaN radiance, and every neighbour's weight underflows
    # (depth steps of 1 with sigma_depth 1e-3 -> exp(-1000) = 0): fallback is the centre, sanitised to 0.
    x = torch.rand(1, 2, 3, 3)
    d = torch.arange(9.0).view(1, 1, 3, 3)
    n = torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1).expand(1, 3, 3, 3).contiguous()
    x[0, :, 1, 1] = math.nan
    out = bilateral_blur(x, d, n, kernel_size=3, sigma_depth=1e-3, strategy=strategy)
    assert out[0, :, 1, 1].tolist() == [0.0, 0.0]
    # And with a valid centre, the weight sum is the centre's weight 1: output equals input.
    x[0, :, 1, 1] = 0.25
    torch.testing.assert_close(
        bilateral_blur(x, d, n, kernel_size=3, sigma_depth=1e-3, strategy=strategy), x, rtol=2.4e-7, atol=0
    )


@pytest.mark.parametrize("size", [(1, 1), (1, 7), (7, 1), (2, 3)])
@pytest.mark.parametrize("strategy", DIRECT)
def test_images_smaller_than_kernel(size, strategy):
    x, d, n = make_gbuffer(1, 3, *size, seed=37)
    for k in (5, 9):
        out = bilateral_blur(x, d, n, kernel_size=k, strategy=strategy)
        torch.testing.assert_close(out.double(), reference_bilateral_blur(x, d, n, k), rtol=2e-6, atol=2e-6)
    if size == (1, 1):
        torch.testing.assert_close(bilateral_blur(x, d, n, strategy=strategy), x)


@pytest.mark.parametrize("strategy", DIRECT)
def test_hdr_values_stay_finite(strategy):
    x, d, n = make_gbuffer(1, 3, 12, 12, seed=41)
    hdr16 = (x * 3e4).half()  # up to 6e4: float16's largest finite value is 65504
    out16 = bilateral_blur(hdr16, d.half(), n.half(), strategy=strategy)
    assert out16.dtype == torch.float16 and torch.isfinite(out16).all()
    assert out16.float().max() <= hdr16.float().max()
    out32 = bilateral_blur(x * 5e5, d, n, strategy=strategy)  # up to 1e6
    assert torch.isfinite(out32).all()
    torch.testing.assert_close(out32, bilateral_blur(x, d, n, strategy=strategy) * 5e5, rtol=1e-5, atol=1e-3)


@pytest.mark.parametrize("strategy", DIRECT)
def test_gradients_finite_on_hard_cases(strategy):
    for sigma_normal in (16.0, 0.5, 0.0):
        x, d, n = (t.requires_grad_() for t in _hard_gbuffer(torch.float64))
        out = bilateral_blur(x, d, n, sigma_normal=sigma_normal, strategy=strategy)
        out.square().sum().backward()
        assert torch.isfinite(x.grad).all() and torch.isfinite(d.grad).all()
        # With sigma_normal = 0 the normals only decide validity, so their gradient is absent or zero.
        if sigma_normal == 0:
            assert n.grad is None or not n.grad.any()
        else:
            assert torch.isfinite(n.grad).all()


# --- bad input ---------------------------------------------------------------------------------------


def test_bad_tensors():
    x, d, n = make_gbuffer(2, 3, 8, 10)
    with pytest.raises(
        ValueError, match=r"radiance: expected a 4-D tensor \(B, C, H, W\), got shape \(3, 8, 10\)"
    ):
        bilateral_blur(x[0], d, n)
    with pytest.raises(
        ValueError, match=r"depth: expected shape \(B, 1, H, W\) with 1 channels, got \(2, 3, 8, 10\)"
    ):
        bilateral_blur(x, x, n)
    with pytest.raises(ValueError, match=r"normal: expected shape \(B, 3, H, W\) with 3 channels"):
        bilateral_blur(x, d, d)
    with pytest.raises(ValueError, match=r"depth: expected shape \(2, 1, 8, 10\) to match radiance"):
        bilateral_blur(x, d[:1], n)
    with pytest.raises(
        ValueError, match=r"normal: expected shape \(2, 3, 8, 10\) to match radiance .* got \(2, 3, 8, 9\)"
    ):
        bilateral_blur(x, d, n[..., :9])
    with pytest.raises(TypeError, match=r"radiance: expected a floating dtype .* got torch.int64"):
        bilateral_blur(x.long(), d, n)
    with pytest.raises(
        TypeError, match=r"depth: expected dtype torch.float32 to match radiance, got torch.float64"
    ):
        bilateral_blur(x, d.double(), n)
    with pytest.raises(TypeError, match=r"normal: expected a torch.Tensor, got list"):
        bilateral_blur(x, d, [1, 2, 3])
    with pytest.raises(ValueError, match=r"radiance: expected C, H, W >= 1, got shape \(2, 3, 0, 10\)"):
        bilateral_blur(x[:, :, :0], d[:, :, :0], n[:, :, :0])
    if torch.cuda.is_available():
        with pytest.raises(ValueError, match=r"depth: expected device cpu to match radiance"):
            bilateral_blur(x, d.cuda(), n)


def test_tensors_on_different_devices_are_rejected():
    x, d, n = make_gbuffer(1, 3, 4, 4)
    meta = d.to("meta")
    with pytest.raises(ValueError, match=r"depth: expected device cpu to match radiance, got meta"):
        bilateral_blur(x, meta, n)


@pytest.mark.parametrize(
    "kwargs,exc,pattern",
    [
        ({"kernel_size": 4}, ValueError, r"kernel_size: expected an odd int >= 1, got 4"),
        ({"kernel_size": 0}, ValueError, r"kernel_size: expected an odd int >= 1, got 0"),
        ({"kernel_size": -3}, ValueError, r"kernel_size: expected an odd int >= 1, got -3"),
        ({"kernel_size": 5.0}, TypeError, r"kernel_size: expected an odd int >= 1, got 5.0"),
        ({"sigma_spatial": 0.0}, ValueError, r"sigma_spatial: expected a number > 0, got 0.0"),
        ({"sigma_spatial": -1}, ValueError, r"sigma_spatial: expected a number > 0, got -1.0"),
        ({"sigma_depth": 0}, ValueError, r"sigma_depth: expected a number > 0, got 0.0"),
        ({"sigma_depth": math.nan}, ValueError, r"sigma_depth: expected a finite number, got nan"),
        ({"sigma_normal": -0.5}, ValueError, r"sigma_normal: expected a number >= 0, got -0.5"),
        ({"sigma_normal": "16"}, TypeError, r"sigma_normal: expected a real number, got '16'"),
        (
            {"strategy": "naive"},
            ValueError,
            r"strategy: expected one of 'auto', 'fused', 'unfold', 'compiled', 'native', got 'naive'",
        ),
    ],
)
def test_bad_parameters(kwargs, exc, pattern):
    x, d, n = make_gbuffer(1, 3, 4, 4)
    with pytest.raises(exc, match=pattern):
        bilateral_blur(x, d, n, **kwargs)
    with pytest.raises(exc, match=pattern):
        BilateralBlur(**kwargs)


def test_bad_tile_bytes():
    x, d, n = make_gbuffer(1, 3, 4, 4)
    with pytest.raises(ValueError, match=r"tile_bytes: expected an int >= 1, got 0"):
        bilateral_blur(x, d, n, strategy="unfold", tile_bytes=0)


def test_import_does_not_import_wgpu():
    import subprocess
    import sys

    code = (
        "import sys, torch_ssgi; assert 'wgpu' not in sys.modules, 'wgpu imported'; "
        "print(torch_ssgi.__version__)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == torch_ssgi.__version__


@pytest.mark.parametrize("sigma_normal", [16.0, 5.0, 0.5, 0.0])
def test_in_place_eager_path_equals_autograd_path(sigma_normal):
    # Without autograd the fused path computes its weights in place; with inputs that need gradients it
    # must not (autograd needs the overwritten values). Both must give the same values, bit for bit.
    x, d, n = make_gbuffer(2, 3, 13, 29, seed=21)
    with torch.no_grad():
        in_place = bilateral_blur(x, d, n, sigma_normal=sigma_normal, strategy="fused")
    xg, dg, ng = (t.clone().requires_grad_() for t in (x, d, n))
    tracked = bilateral_blur(xg, dg, ng, sigma_normal=sigma_normal, strategy="fused")
    assert tracked.requires_grad
    torch.testing.assert_close(tracked.detach(), in_place, rtol=0, atol=0)
    tracked.sum().backward()
    assert torch.isfinite(xg.grad).all() and torch.isfinite(dg.grad).all()
    assert (ng.grad is None) if sigma_normal == 0 else torch.isfinite(ng.grad).all()
