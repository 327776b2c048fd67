"""wgpu a-trous filter with its two formula options (``depth_step_power``, ``prefilter_luminance``) and the
luminance guide shader, against the torch ops (``atrous_filter(..., strategy="fused")``, ``luminance_guide``).

Tolerance as in test_wgpu_atrous.py: the torch result rounded to float16 within 1 float16 ulp, and within
1e-4 relative (1e-5 absolute). The guide alone is one float32 division of sums taken in the torch op's
order: within a few float32 ulp.
"""

from __future__ import annotations

import math

import pytest
import torch
from conftest import make_gbuffer
from test_wgpu_atrous import _close, _hard

from torch_ssgi.atrous import atrous_filter, luminance_guide

pytestmark = pytest.mark.wgpu

#: The quality preset's a-trous settings (torch_ssgi.pipeline.PRESETS["quality"]).
QUALITY = dict(
    passes=4,
    kernel_size=3,
    sigma_luminance=6.0,
    sigma_depth=0.03,
    depth_step_power=2.0,
    prefilter_luminance=True,
)
#: Each option alone and both together.
OPTIONS = [
    pytest.param(dict(depth_step_power=2.0), id="p2"),
    pytest.param(dict(depth_step_power=0.5), id="p0.5"),
    pytest.param(dict(prefilter_luminance=True), id="prefilter"),
    pytest.param(dict(depth_step_power=1.5, prefilter_luminance=True), id="both"),
]


@pytest.fixture(scope="module")
def atrous(wgpu_device):
    from torch_ssgi.wgpu.atrous import TensorATrousFilter

    return TensorATrousFilter(wgpu_device)


@pytest.fixture(scope="module")
def guide(wgpu_device):
    from torch_ssgi.wgpu.atrous import TensorLuminanceGuide

    return TensorLuminanceGuide(wgpu_device)


def _ref(x, d, n, var=None, **kw):
    return atrous_filter(x, d, n, var, strategy="fused", **kw)


def _guide_close(out, ref):
    assert out.dtype == ref.dtype and out.shape == ref.shape
    torch.testing.assert_close(out, ref, rtol=1e-6, atol=1e-6)


def _hard_guide(C=3, H=13, W=15):
    """``_hard`` plus a 3x3 block of NaN radiance on geometry (its centre's guide window has no gated
    sample: the fallback to its own sanitised luminance, 0) and an isolated finite pixel inside the
    no-geometry corner (a window without gated samples around a finite value)."""
    x, d, n = _hard(C, H, W)
    x[:, :, 10:13, 5:8] = math.nan
    x[:, :, 1, 1] = 5.0
    return x, d, n


# --- the filter -------------------------------------------------------------------------------------


@pytest.mark.parametrize("options", OPTIONS)
@pytest.mark.parametrize("size", [(1, 1), (2, 9), (17, 33), (37, 22)])
def test_options_on_random_gbuffers(atrous, wgpu_assert_fp16_close, options, size):
    x, d, n = make_gbuffer(2, 3, *size, seed=size[0])
    kw = dict(passes=3, kernel_size=5, **options)
    _close(wgpu_assert_fp16_close, atrous(x, d, n, **kw), _ref(x, d, n, **kw))


@pytest.mark.parametrize("options", OPTIONS)
@pytest.mark.parametrize("channels", [1, 2, 4])
def test_options_channels(atrous, wgpu_assert_fp16_close, options, channels):
    x, d, n = make_gbuffer(1, channels, 19, 23, seed=channels)
    kw = dict(passes=4, kernel_size=3, sigma_luminance=2.0, **options)
    _close(wgpu_assert_fp16_close, atrous(x, d, n, **kw), _ref(x, d, n, **kw))


@pytest.mark.parametrize("options", OPTIONS)
def test_options_change_the_result(atrous, options):
    # The comparisons above would pass for a runner that ignored an option only if the torch path did too.
    x, d, n = make_gbuffer(1, 3, 24, 26, seed=3)
    kw = dict(passes=3, kernel_size=3, sigma_depth=0.03)
    assert (atrous(x, d, n, **kw, **options) - atrous(x, d, n, **kw)).abs().max() > 1e-3


def test_depth_step_power_leaves_pass_zero_and_p_zero_unchanged(atrous):
    # 2^(-0 p) is exactly 1: pass 0 does not depend on p, bit for bit; p = 0 is the default filter.
    x, d, n = make_gbuffer(2, 3, 15, 21, seed=6)
    one = atrous(x, d, n, passes=1, sigma_depth=0.03)
    for p in (0.5, 3.0, 40.0):
        assert torch.equal(atrous(x, d, n, passes=1, sigma_depth=0.03, depth_step_power=p), one)
    kw = dict(passes=3, kernel_size=3)
    assert torch.equal(atrous(x, d, n, depth_step_power=0.0, **kw), atrous(x, d, n, **kw))


def test_huge_depth_step_power_switches_later_depth_terms_off(atrous, wgpu_assert_fp16_close):
    # 2^(-i * 200) underflows to 0 in float32 from pass 1 on: those passes ignore depth altogether.
    x, d, n = make_gbuffer(1, 3, 14, 18, seed=8)
    kw = dict(passes=3, kernel_size=3, depth_step_power=200.0)
    _close(wgpu_assert_fp16_close, atrous(x, d, n, **kw), _ref(x, d, n, **kw))


@pytest.mark.parametrize("options", OPTIONS)
@pytest.mark.parametrize("sigma_normal", [16.0, 0.0, 2.5])
def test_options_hard_cases(atrous, wgpu_assert_fp16_close, options, sigma_normal):
    x, d, n = _hard_guide()
    var = torch.rand(1, 1, 13, 15, generator=torch.Generator().manual_seed(2)) * 0.1
    for v in (var, None):
        kw = dict(passes=3, kernel_size=5, sigma_normal=sigma_normal, **options)
        out = atrous(x, d, n, v, **kw)
        _close(wgpu_assert_fp16_close, out, _ref(x, d, n, v, **kw))


def test_quality_settings_with_exclude_and_moments(atrous, wgpu_assert_fp16_close):
    # The pipeline's call: the quality settings, B = 2, an odd non-square frame, hard pixels, an excluded
    # light and temporal moments whose history is too short in places.
    x, d, n = _hard_guide(H=29, W=23)
    x, d, n = (t.repeat(2, 1, 1, 1) for t in (x, d, n))
    x[1] = x[1].flip(-1)
    g = torch.Generator().manual_seed(5)
    x[:, :, 14:17, 3:7] = 40.0
    exclude = torch.zeros(2, 1, 29, 23, dtype=torch.bool)
    exclude[:, :, 14:17, 3:7] = True
    lum = x.mean(1, keepdim=True).nan_to_num(0.0, 0.0, 0.0)
    m = torch.cat([lum, lum.square() + 0.2 * torch.rand(2, 1, 29, 23, generator=g)], dim=1)
    h = torch.randint(0, 12, (2, 1, 29, 23), generator=g).float()
    h[:, :, 0, 3] = math.nan
    temporal = dict(exclude=exclude, moments=m, history_length=h, max_frames=9.0)
    for extra in ({}, dict(exclude=exclude), temporal):
        out = atrous(x, d, n, **QUALITY, **extra)
        _close(wgpu_assert_fp16_close, out, _ref(x, d, n, **QUALITY, **extra))
    assert torch.equal(out[:, :, 14:17, 3:7], x[:, :, 14:17, 3:7])


def test_options_dtypes_and_layouts(atrous, wgpu_assert_fp16_close):
    x, d, n = make_gbuffer(2, 3, 16, 21, seed=11)
    ref = _ref(x, d, n, **QUALITY)
    out64 = atrous(x.double(), d.double(), n.double(), **QUALITY)
    assert out64.dtype == torch.float64
    _close(wgpu_assert_fp16_close, out64, ref)
    cl = [t.contiguous(memory_format=torch.channels_last) for t in (x, d, n)]
    _close(wgpu_assert_fp16_close, atrous(*cl, **QUALITY), ref)
    wide = [torch.cat([t, t], dim=-1)[..., ::2] for t in (x, d, n)]  # strided views
    _close(wgpu_assert_fp16_close, atrous(*wide, **QUALITY), _ref(*wide, **QUALITY))
    half = [t.half() for t in (x, d, n)]
    out16 = atrous(*half, **QUALITY)
    assert out16.dtype == torch.float16
    wgpu_assert_fp16_close(out16.float(), _ref(*half, **QUALITY).float(), ulps=1)


def test_runner_reuse_across_options(wgpu_device):
    # One runner, one frame set: a call without the guide after one with it (the guide texture then
    # holds the last guide, unread) and a change of size give what a fresh runner gives.
    from torch_ssgi.wgpu.atrous import TensorATrousFilter

    x, d, n = make_gbuffer(2, 3, 12, 17, seed=12)
    runner = TensorATrousFilter(wgpu_device)
    kw = dict(passes=3, kernel_size=3)
    plain = TensorATrousFilter(wgpu_device)(x, d, n, **kw)
    guided = TensorATrousFilter(wgpu_device)(x, d, n, prefilter_luminance=True, **kw)
    assert torch.equal(runner(x, d, n, prefilter_luminance=True, **kw), guided)
    assert torch.equal(runner(x, d, n, **kw), plain)
    runner(x[:1, :, :5, :7], d[:1, :, :5, :7], n[:1, :, :5, :7], prefilter_luminance=True, **kw)
    assert torch.equal(runner(x, d, n, prefilter_luminance=True, **kw), guided)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        (dict(depth_step_power=-1.0), ValueError, "depth_step_power: expected a number >= 0"),
        (dict(depth_step_power=math.nan), ValueError, "depth_step_power: expected a finite number"),
        (dict(depth_step_power=math.inf), ValueError, "depth_step_power: expected a finite number"),
        (dict(depth_step_power="2"), TypeError, "depth_step_power: expected a real number"),
        (dict(prefilter_luminance=1), ValueError, "prefilter_luminance: expected a bool"),
        (dict(prefilter_luminance=True, sigma_luminance=None), ValueError, "prefilter_luminance"),
    ],
)
def test_bad_options(atrous, kwargs, error, match):
    x, d, n = make_gbuffer(1, 3, 6, 7)
    with pytest.raises(error, match=match):
        atrous(x, d, n, **kwargs)


# --- the guide --------------------------------------------------------------------------------------


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize("size", [(1, 1), (1, 6), (5, 1), (19, 23)])
def test_guide_matches_torch(guide, channels, size):
    x, d, n = make_gbuffer(2, channels, *size, seed=channels)
    _guide_close(guide(x, d, n), luminance_guide(x, d, n))


@pytest.mark.parametrize("channels", [1, 3, 4])
def test_guide_hard_cases_and_exclude(guide, channels):
    x, d, n = _hard_guide(C=channels)
    ref = luminance_guide(x, d, n)
    _guide_close(guide(x, d, n), ref)
    assert ref[0, 0, 11, 6] == 0.0  # the NaN block's centre: no gated sample, its own sanitised luminance
    assert ref[0, 0, 1, 1] == 5.0  # the finite pixel in the no-geometry corner: its own luminance
    m = torch.zeros(1, 1, 13, 15, dtype=torch.bool)
    m[:, :, 4:9, 6:12] = True
    _guide_close(guide(x, d, n, m), luminance_guide(x, d, n, m))


def test_guide_of_values_near_the_float_maximum_stays_finite(guide):
    x, d, n = make_gbuffer(1, 3, 9, 12, seed=2)
    x[:, :, 2:7, 3:9] = 3e38  # each below float32's maximum, their weighted sum of 9 is not
    out = guide(x, d, n)
    assert torch.isfinite(out).all()
    _guide_close(out, luminance_guide(x, d, n))


def test_guide_without_any_gated_sample_is_the_luminance(guide):
    x, d, n = make_gbuffer(1, 3, 7, 9, seed=4)
    d[:] = math.inf  # no geometry anywhere
    x[:, :, 3, 4] = math.inf
    out = guide(x, d, n)
    want = torch.where(torch.isfinite(x).all(1, keepdim=True), x, 0.0)
    want = (0.2126 * want[:, 0:1] + 0.7152 * want[:, 1:2] + 0.0722 * want[:, 2:3]).float()
    torch.testing.assert_close(out, want, rtol=1e-6, atol=1e-7)
    _guide_close(out, luminance_guide(x, d, n))


def test_guide_dtypes_and_bad_input(guide):
    x, d, n = make_gbuffer(2, 3, 9, 11, seed=7)
    ref = luminance_guide(x, d, n)
    out64 = guide(x.double(), d.double(), n.double())
    assert out64.dtype == torch.float64
    torch.testing.assert_close(out64.float(), ref, rtol=1e-6, atol=1e-6)
    half = [t.half() for t in (x, d, n)]
    _guide_close(guide(*half), luminance_guide(*half))
    cl = [t.contiguous(memory_format=torch.channels_last) for t in (x, d, n)]
    _guide_close(guide(*cl), ref)
    with pytest.raises(ValueError, match="radiance: expected C <= 4 channels on wgpu"):
        guide(torch.rand(1, 5, 4, 4), d[:1, :, :4, :4], n[:1, :, :4, :4])
    with pytest.raises(TypeError, match="exclude: expected a bool tensor"):
        guide(x, d, n, torch.zeros(2, 1, 9, 11))
