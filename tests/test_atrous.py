"""Tests for torch_ssgi.atrous: the variance-guided a-trous filter (formula, policy, dtypes, gradients)."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import NATIVE, make_gbuffer, tiny_weight_sum_gbuffer
from reference import reference_atrous_pass

from torch_ssgi import bilateral_blur
from torch_ssgi.atrous import ATrousFilter, atrous_filter, prefilter_variance
from torch_ssgi.variance import spatial_variance

#: The a-trous paths that every hard-case test runs (the native kernel where a compiler exists).
STRATEGIES = ["fused", NATIVE]


def _var(x, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (0.05 + 0.2 * torch.rand(x.shape[0], 1, *x.shape[2:], generator=g)).to(x.dtype)


@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("shape", [(1, 1, 1, 1), (2, 3, 7, 5), (1, 4, 17, 33), (1, 2, 1, 12)])
def test_shapes(shape, strategy):
    x, d, n = make_gbuffer(*shape)
    out = atrous_filter(x, d, n, strategy=strategy)
    assert out.shape == x.shape and out.dtype == x.dtype and torch.isfinite(out).all()


@pytest.mark.parametrize("C", [1, 3])
@pytest.mark.parametrize("step", [1, 2])
def test_one_pass_matches_float64_reference(C, step):
    x, d, n = (t.double() for t in make_gbuffer(1, C, 6, 9, seed=C + step))
    var = _var(x, step)
    # Pass `step` = 2^i is pass i; run it alone through the public function by feeding pass 0 / pass 1.
    ref, ref_var = reference_atrous_pass(x, d, n, var, step=1, kernel_size=3)
    out, out_var = atrous_filter(x, d, n, var, passes=1, kernel_size=3, return_variance=True)
    torch.testing.assert_close(out, ref, rtol=1e-10, atol=1e-12)
    torch.testing.assert_close(out_var, ref_var, rtol=1e-10, atol=1e-14)
    if step == 2:
        ref2, ref2_var = reference_atrous_pass(ref, d, n, ref_var, step=2, kernel_size=3)
        out2, out2_var = atrous_filter(x, d, n, var, passes=2, kernel_size=3, return_variance=True)
        torch.testing.assert_close(out2, ref2, rtol=1e-10, atol=1e-12)
        torch.testing.assert_close(out2_var, ref2_var, rtol=1e-10, atol=1e-14)


def test_reference_on_hard_pixels():
    x, d, n = (t.double() for t in make_gbuffer(1, 3, 7, 8, seed=5))
    d[:, :, 0:2, 0:3] = math.inf
    n[:, :, 0:2, 0:3] = 0.0
    x[:, 1, 4, 4] = math.nan
    n[:, :, 6, 1] = 0.0
    var = _var(x)
    ref, _ = reference_atrous_pass(x, d, n, var, kernel_size=5)
    out = atrous_filter(x, d, n, var, passes=1)
    torch.testing.assert_close(out, ref, rtol=1e-10, atol=1e-12)


def test_without_luminance_one_pass_is_the_seed_blur():
    x, d, n = make_gbuffer(2, 3, 13, 21)
    out = atrous_filter(x, d, n, passes=1, sigma_luminance=None)
    torch.testing.assert_close(out, bilateral_blur(x, d, n), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(
    ("dtype", "strategy"),
    [
        (torch.float32, "fused"),
        pytest.param(torch.float32, "native", marks=NATIVE.marks),
        (torch.float64, "fused"),
    ],
)
def test_default_variance_is_the_spatial_estimate(dtype, strategy):
    # The default estimate is computed on the filter's own prepared guides (not by calling
    # spatial_variance), so the two agree to rounding, not bit for bit.
    x, d, n = (t.to(dtype) for t in make_gbuffer(2, 3, 11, 14))
    x[0, :, 3, 4] = float("nan")
    d[1, :, 5, 6] = float("inf")
    var = spatial_variance(x, d, n, kernel_size=3)
    tol = {"rtol": 1e-5, "atol": 1e-6} if dtype == torch.float32 else {"rtol": 1e-12, "atol": 1e-14}
    own, own_var = atrous_filter(x, d, n, return_variance=True, strategy=strategy)
    given, given_var = atrous_filter(x, d, n, var, return_variance=True, strategy=strategy)
    torch.testing.assert_close(own, given, **tol)
    torch.testing.assert_close(own_var, given_var, **tol)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_luminance_term_protects_a_bright_region(strategy):
    # An emitter next to a dim surface with the same geometry: the seed smears it, the filter keeps it.
    x = torch.full((1, 3, 16, 16), 0.5)
    x[:, :, :, 8:] = 10.0
    d, n = torch.ones(1, 1, 16, 16), torch.zeros(1, 3, 16, 16)
    n[:, 2] = 1
    var = torch.full((1, 1, 16, 16), 0.01)
    out = atrous_filter(x, d, n, var, strategy=strategy)
    seed = bilateral_blur(x, d, n)
    assert (out - x).abs().max() < 1e-3 < (seed - x).abs().max()


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_variance_shrinks_through_passes(strategy):
    x, d, n = make_gbuffer(1, 3, 24, 24)
    var = _var(x)
    _, v1 = atrous_filter(x, d, n, var, passes=1, return_variance=True, strategy=strategy)
    _, v3 = atrous_filter(x, d, n, var, passes=3, return_variance=True, strategy=strategy)
    assert v1.mean() < var.mean() and v3.mean() < v1.mean()
    _, none = atrous_filter(x, d, n, passes=1, sigma_luminance=None, return_variance=True, strategy=strategy)
    assert none is None


def test_prefilter_keeps_constants_and_mean():
    assert torch.equal(prefilter_variance(torch.full((1, 1, 4, 5), 0.25)), torch.full((1, 1, 4, 5), 0.25))


# --- bad input ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"passes": 0}, ValueError, "passes: expected an int >= 1, got 0"),
        ({"passes": 1.5}, ValueError, "passes"),
        ({"kernel_size": 4}, ValueError, "kernel_size: expected an odd int"),
        ({"sigma_luminance": 0.0}, ValueError, "sigma_luminance: expected a number > 0, got 0.0"),
        ({"sigma_luminance": "4"}, TypeError, "sigma_luminance"),
        ({"sigma_depth": -1.0}, ValueError, "sigma_depth"),
        ({"variance_kernel_size": 2}, ValueError, "variance_kernel_size"),
    ],
)
def test_bad_params(kwargs, exc, match):
    x, d, n = make_gbuffer(1, 3, 5, 6)
    with pytest.raises(exc, match=match):
        atrous_filter(x, d, n, **kwargs)
    if "variance_kernel_size" not in kwargs or True:
        with pytest.raises(exc, match=match.split(":")[0]):
            ATrousFilter(**kwargs)


def test_bad_tensors():
    x, d, n = make_gbuffer(1, 3, 5, 6)
    with pytest.raises(ValueError, match=r"depth: expected shape \(B, 1, H, W\)"):
        atrous_filter(x, n, n)
    with pytest.raises(ValueError, match=r"variance: expected shape \(1, 1, 5, 6\)"):
        atrous_filter(x, d, n, torch.ones(1, 1, 5, 7))
    with pytest.raises(ValueError, match="variance: expected shape"):
        atrous_filter(x, d, n, torch.ones(1, 2, 5, 6))
    with pytest.raises(TypeError, match="radiance: expected a torch.Tensor, got list"):
        atrous_filter([1.0], d, n)


# --- layout, module, dtypes, gradients ---------------------------------------------------------------


def test_non_contiguous_inputs():
    x, d, n = make_gbuffer(1, 3, 12, 10)
    xt, dt, nt = (t.transpose(2, 3).contiguous().transpose(2, 3) for t in (x, d, n))
    xs = torch.cat([x, x], dim=1)[:, ::2]
    assert not xs.is_contiguous() and not xt.is_contiguous()
    want = atrous_filter(x, d, n)
    torch.testing.assert_close(atrous_filter(xt, dt, nt), want, rtol=0, atol=0)
    torch.testing.assert_close(
        atrous_filter(xs, d, n), atrous_filter(x[:, [0, 2, 1]].contiguous(), d, n), rtol=0, atol=0
    )


def test_module_equals_function():
    x, d, n = make_gbuffer(2, 3, 9, 13)
    var = _var(x)
    m = ATrousFilter(passes=3, kernel_size=3, sigma_luminance=2.0)
    want = atrous_filter(x, d, n, var, passes=3, kernel_size=3, sigma_luminance=2.0)
    torch.testing.assert_close(m(x, d, n, var), want, rtol=0, atol=0)
    assert "passes=3" in repr(m)


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float64])
def test_dtypes(dtype):
    x, d, n = make_gbuffer(1, 3, 11, 13)
    out = atrous_filter(x.to(dtype), d.to(dtype), n.to(dtype))
    assert out.dtype == dtype and torch.isfinite(out).all()
    ref = atrous_filter(*(t.to(dtype).float() for t in (x, d, n)))
    tol = {torch.float16: 2e-2, torch.bfloat16: 8e-2, torch.float64: 1e-5}[dtype]
    torch.testing.assert_close(out.float(), ref, rtol=tol, atol=tol)


def test_gradcheck():
    x, d, n = (t.double().requires_grad_() for t in make_gbuffer(1, 2, 3, 4, seed=3))
    var = _var(x).double().requires_grad_()
    assert torch.autograd.gradcheck(
        lambda *a: atrous_filter(*a, passes=2, kernel_size=3), (x, d, n, var), eps=1e-6, atol=1e-5
    )


def test_grad_path_equals_no_grad_path():
    x, d, n = make_gbuffer(1, 3, 9, 11)
    with torch.no_grad():  # the torch path's in-place form against its autograd form
        fast = atrous_filter(x, d, n, strategy="fused")
    slow = atrous_filter(x.requires_grad_(), d, n, strategy="fused")
    torch.testing.assert_close(slow.detach(), fast, rtol=1e-6, atol=1e-7)


# --- hard cases --------------------------------------------------------------------------------------


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_flat_noise_free_image_is_unchanged(strategy):
    x = torch.full((1, 3, 12, 14), 0.7)
    d, n = torch.ones(1, 1, 12, 14), torch.zeros(1, 3, 12, 14)
    n[:, 2] = 1
    out, var = atrous_filter(x, d, n, passes=3, return_variance=True, strategy=strategy)
    torch.testing.assert_close(out, x, rtol=1e-6, atol=0)
    assert torch.isfinite(var).all() and var.abs().max() < 1e-10


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_nan_inf_sky_and_fp16_hdr_stay_finite(strategy):
    x, d, n = make_gbuffer(1, 3, 16, 18, seed=9)
    d[:, :, 0:4, :] = math.inf  # sky rows
    n[:, :, 0:4, :] = 0.0
    x[:, :, 0:4, :] = 3.0
    x[:, 0, 8, 8] = math.nan
    x[:, :, 9, 3] = math.inf
    x[:, :, 12, 12] = 6e4  # near float16 max
    for dtype in (torch.float32, torch.float16):
        out = atrous_filter(x.to(dtype), d.to(dtype), n.to(dtype), passes=3, strategy=strategy)
        assert torch.isfinite(out).all()
        torch.testing.assert_close(out[:, :, 0:4].float(), x[:, :, 0:4])  # sky keeps its own value
        assert out[:, 0, 8, 8].float().item() < 2.1  # healed from neighbours in [0, 2]
        # a variance that is NaN / negative counts as 0
    var = torch.full((1, 1, 16, 18), math.nan)
    assert torch.isfinite(atrous_filter(x, d, n, var, strategy=strategy)).all()


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_variance_stays_finite_when_a_weight_sum_is_tiny(strategy):
    # The propagated variance (vacc / den / den) must stay finite, where vacc / den^2 gave 0/0.
    x, d, n = tiny_weight_sum_gbuffer()
    kw = {"passes": 2, "kernel_size": 3, "sigma_depth": 0.02, "return_variance": True, "strategy": strategy}
    out, var = atrous_filter(x, d, n, **kw)
    assert torch.isfinite(out).all() and torch.isfinite(var).all()
    assert (var >= 0).all()


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_overflowing_pass_output_is_sanitised_by_the_next_pass(strategy):
    # Two adjacent values near float32's max: pass 0's weighted sums overflow to inf around them. Later
    # passes skip the non-finite sanitising only when a pass's output is checked finite, so these infs are
    # healed from their finite neighbours instead of spreading.
    x = make_gbuffer(1, 3, 12, 14, seed=5)[0]
    d, n = torch.ones(1, 1, 12, 14), torch.zeros(1, 3, 12, 14)
    n[:, 2] = 1  # one flat surface: every neighbour keeps its full weight
    x[0, :, 6, 6:8] = 3e38
    first = atrous_filter(x, d, n, passes=1, sigma_luminance=None, strategy=strategy)
    assert not torch.isfinite(first).all()  # the case the check exists for
    out = atrous_filter(x, d, n, passes=3, sigma_luminance=None, strategy=strategy)
    assert torch.isfinite(out).all()  # without the check, inf * 0 in the next pass's select gives NaN


def _exclude_mask(B, H, W):
    m = torch.zeros(B, 1, H, W, dtype=torch.bool)
    m[:, :, 2:4, 3:6] = True
    m[:, :, H - 1, W - 1] = True
    return m


@pytest.mark.parametrize("variance_given", [False, True])
def test_exclude_is_no_geometry(variance_given):
    x, d, n = make_gbuffer(2, 3, 11, 13, seed=3)
    m = _exclude_mask(2, 11, 13)
    var = _var(x) if variance_given else None
    out, out_var = atrous_filter(x, d, n, var, passes=3, exclude=m, return_variance=True)
    d_sky = torch.where(m, math.inf, d)
    want, want_var = atrous_filter(x, d_sky, n, var, passes=3, return_variance=True)
    torch.testing.assert_close(out, want, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(out_var, want_var, rtol=1e-5, atol=1e-7)
    # Excluded pixels keep their values; the others never read them.
    assert torch.equal(out[:, :, 2:4, 3:6], x[:, :, 2:4, 3:6])
    y = x.clone()
    y[:, :, 2:4, 3:6] = 1e4
    out_y = atrous_filter(y, d, n, var, passes=3, exclude=m)
    torch.testing.assert_close(out_y.masked_select(~m), out.masked_select(~m))


def test_exclude_module_noncontiguous_and_dtypes():
    x, d, n = make_gbuffer(1, 3, 9, 14, seed=4)
    m = _exclude_mask(1, 9, 14)
    f = ATrousFilter(passes=2, kernel_size=3)
    torch.testing.assert_close(
        f(x, d, n, exclude=m), atrous_filter(x, d, n, passes=2, kernel_size=3, exclude=m), rtol=0, atol=0
    )
    mt = m.transpose(2, 3).contiguous().transpose(2, 3)
    xt = x.transpose(2, 3).contiguous().transpose(2, 3)
    torch.testing.assert_close(f(xt, d, n, exclude=mt), f(x, d, n, exclude=m), rtol=0, atol=0)
    for dtype in (torch.float16, torch.bfloat16, torch.float64):
        out = f(x.to(dtype), d.to(dtype), n.to(dtype), exclude=m)
        assert out.dtype == dtype and torch.equal(out[:, :, 2:4, 3:6], x.to(dtype)[:, :, 2:4, 3:6])


def test_exclude_gradcheck():
    x, d, n = (t.double() for t in make_gbuffer(1, 2, 5, 6, seed=6))
    m = torch.zeros(1, 1, 5, 6, dtype=torch.bool)
    m[:, :, 1, 2] = True
    var = _var(x).requires_grad_()

    def fn(x, var):
        return atrous_filter(x, d, n, var, passes=2, kernel_size=3, exclude=m)

    assert torch.autograd.gradcheck(fn, (x.requires_grad_(), var))


# --- temporal moments: the variance chosen per pixel inside the filter ----------------------------------


def _moments(x, seed=0):
    """Temporal-like moments ``(B, 2, H, W)`` and a history length ``(B, 1, H, W)`` with every case: long,
    short, 0, NaN and beyond max_frames; a variance m2 - m1^2 that is negative or non-finite at a few pixels;
    whole rows trusted (the native kernel skips its moments blur there) and rows with one short pixel."""
    g = torch.Generator().manual_seed(seed)
    B, _, H, W = x.shape
    lum = x.float().mean(1, keepdim=True).nan_to_num(0.0, 0.0, 0.0)
    m = torch.cat([lum, lum.square() + 0.3 * torch.rand(B, 1, H, W, generator=g)], dim=1)
    h = torch.randint(0, 30, (B, 1, H, W), generator=g).float()
    h[:, :, 1::3] = 25.0  # rows that trust every pixel
    h[:, :, 2::6, W // 2] = 2.0  # rows with one pixel that takes the spatial estimate
    if H * W > 8:
        h.view(-1)[3] = math.nan
        m.view(B, 2, -1)[0, 1, 5] = -1.0  # m2 - m1^2 < 0: variance 0
        m.view(B, 2, -1)[0, 0, 7] = math.inf  # a non-finite variance: 0
    return m.to(x.dtype), h


def _want_variance(x, d, n, m, h, max_frames, exclude=None):
    """Pass 0's variance written out: the moments' where the history is trusted, else spatial_variance."""
    d_sky = d if exclude is None else torch.where(exclude, math.inf, d)
    own = spatial_variance(x, d_sky, n, kernel_size=3)
    m = m.to(own.dtype)
    temporal = ((m[:, 1:2] - m[:, 0:1].square()) / h.to(own.dtype).clamp(1.0, max_frames)).nan_to_num(0, 0, 0)
    return torch.where(h >= 4, temporal.clamp_min(0.0), own)


@pytest.mark.parametrize(
    ("dtype", "strategy"),
    [
        (torch.float32, "fused"),
        pytest.param(torch.float32, "native", marks=NATIVE.marks),
        (torch.float64, "fused"),
    ],
)
@pytest.mark.parametrize("max_frames", [math.inf, 9.0, 1.0])
def test_moments_take_their_variance_where_trusted_and_the_estimate_elsewhere(dtype, strategy, max_frames):
    x, d, n = (t.to(dtype) for t in make_gbuffer(2, 3, 19, 23, seed=5))
    x[0, :, 3, 4] = math.nan
    d[1, :, 5, 6] = math.inf
    m, h = _moments(x)
    exclude = _exclude_mask(2, 19, 23)
    want_var = _want_variance(x, d, n, m, h, max_frames, exclude)
    tol = {"rtol": 1e-5, "atol": 1e-6} if dtype == torch.float32 else {"rtol": 1e-12, "atol": 1e-14}
    kw = {"passes": 3, "kernel_size": 3, "return_variance": True, "strategy": strategy, "exclude": exclude}
    got = atrous_filter(x, d, n, moments=m, history_length=h, max_frames=max_frames, **kw)
    want = atrous_filter(x, d, n, want_var, **kw)
    torch.testing.assert_close(got[0], want[0], **tol)
    torch.testing.assert_close(got[1], want[1], **tol)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_moments_all_trusted_or_all_short(strategy):
    x, d, n = make_gbuffer(1, 3, 12, 17, seed=2)
    m, _ = _moments(x)
    kw = {"passes": 2, "kernel_size": 3, "strategy": strategy}
    short = atrous_filter(x, d, n, moments=m, history_length=torch.zeros(1, 1, 12, 17), **kw)
    torch.testing.assert_close(short, atrous_filter(x, d, n, **kw), rtol=0, atol=0)
    long = torch.full((1, 1, 12, 17), 8.0)
    got = atrous_filter(x, d, n, moments=m, history_length=long, max_frames=4.0, **kw)
    var = (m[:, 1:2] - m[:, 0:1].square()).clamp_min(0.0) / 4.0
    torch.testing.assert_close(got, atrous_filter(x, d, n, var, **kw), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("shape", [(1, 1, 1, 1), (2, 3, 7, 5), (1, 4, 17, 33), (1, 2, 1, 12)])
def test_moments_shapes(shape, strategy):
    x, d, n = make_gbuffer(*shape)
    m, h = _moments(x)
    out, var = atrous_filter(x, d, n, moments=m, history_length=h, return_variance=True, strategy=strategy)
    assert out.shape == x.shape and var.shape == (shape[0], 1, *shape[2:])
    assert torch.isfinite(out).all() and torch.isfinite(var).all() and (var >= 0).all()


@pytest.mark.parametrize(
    ("change", "exc", "match"),
    [
        ("variance too", ValueError, "moments: give either variance or moments"),
        ("no history", ValueError, "moments: needs history_length"),
        ("no moments", ValueError, "history_length: only used with moments, got no moments"),
        ("3-channel moments", ValueError, r"moments: expected shape \(B, 2, H, W\)"),
        ("small moments", ValueError, r"moments: expected shape \(1, 2, 5, 6\)"),
        ("small history", ValueError, r"history_length: expected shape \(1, 1, 5, 6\)"),
        ("int history", TypeError, r"history_length: expected a floating dtype .*got torch.int64"),
        ("max_frames 0.5", ValueError, r"max_frames: expected a number >= 1 \(inf allowed\), got 0.5"),
        ("max_frames nan", ValueError, "max_frames: expected a number >= 1"),
        ("max_frames bool", ValueError, "max_frames: expected a number >= 1"),
    ],
)
def test_moments_bad_input(change, exc, match):
    x, d, n = make_gbuffer(1, 3, 5, 6)
    m, h = _moments(x)
    args = {"variance": None, "moments": m, "history_length": h}
    args.update(
        {
            "variance too": {"variance": _var(x)},
            "no history": {"history_length": None},
            "no moments": {"moments": None},
            "3-channel moments": {"moments": torch.ones(1, 3, 5, 6)},
            "small moments": {"moments": m[..., :5]},
            "small history": {"history_length": h[..., :5]},
            "int history": {"history_length": h.long()},
            "max_frames 0.5": {"max_frames": 0.5},
            "max_frames nan": {"max_frames": math.nan},
            "max_frames bool": {"max_frames": True},
        }[change]
    )
    with pytest.raises(exc, match=match):
        atrous_filter(x, d, n, args.pop("variance"), **args)


def test_moments_module_equals_function_and_non_contiguous():
    x, d, n = make_gbuffer(2, 3, 9, 13, seed=1)
    m, h = _moments(x)
    f = ATrousFilter(passes=3, kernel_size=3)
    want = atrous_filter(x, d, n, passes=3, kernel_size=3, moments=m, history_length=h, max_frames=9.0)
    torch.testing.assert_close(f(x, d, n, moments=m, history_length=h, max_frames=9.0), want, rtol=0, atol=0)
    mt, ht = (t.transpose(2, 3).contiguous().transpose(2, 3) for t in (m, h))
    m_strided = torch.cat([m, m], dim=1)[:, ::2]
    assert not (mt.is_contiguous() or ht.is_contiguous() or m_strided.is_contiguous())
    got = f(x, d, n, moments=mt, history_length=ht, max_frames=9.0)
    torch.testing.assert_close(got, want, rtol=0, atol=0)
    m_same = torch.cat([m[:, :1], m[:, :1], m[:, 1:], m[:, 1:]], dim=1)[:, ::2]
    torch.testing.assert_close(f(x, d, n, moments=m_same, history_length=h, max_frames=9.0), want)


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16, torch.float64])
def test_moments_dtypes(dtype):
    x, d, n = make_gbuffer(1, 3, 11, 13)
    m, h = _moments(x)
    out = atrous_filter(*(t.to(dtype) for t in (x, d, n)), moments=m.to(dtype), history_length=h.to(dtype))
    assert out.dtype == dtype and torch.isfinite(out).all()
    x32, d32, n32, m32 = (t.to(dtype).float() for t in (x, d, n, m))
    ref = atrous_filter(x32, d32, n32, moments=m32, history_length=h)
    tol = {torch.float16: 2e-2, torch.bfloat16: 8e-2, torch.float64: 1e-5}[dtype]
    torch.testing.assert_close(out.float(), ref, rtol=tol, atol=tol)


def test_moments_gradcheck():
    # Through the spatial estimate (short histories) and the moments' variance (trusted ones).
    x, d, n = (t.double() for t in make_gbuffer(1, 2, 4, 5, seed=3))
    m, h = _moments(x)
    h = torch.tensor([[1.0, 6.0, 6.0, 2.0, 9.0]]).expand(4, 5).reshape(1, 1, 4, 5)
    m = m.nan_to_num(0.0, 0.0, 0.0).clamp(-0.5, 5.0).double()
    m[:, 1] = m[:, 0].square() + 0.1 + m[:, 1].abs()  # a positive variance everywhere: smooth in m

    def fn(x, m):
        return atrous_filter(x, d, n, passes=2, kernel_size=3, moments=m, history_length=h, max_frames=5.0)

    assert torch.autograd.gradcheck(fn, (x.requires_grad_(), m.requires_grad_()), eps=1e-6, atol=1e-5)
