"""Tests for torch_ssgi.native.atrous_op: the C++ kernel behind ``atrous_filter(strategy="native")``.

The strategy also runs through the strategy-parametrised hard-case tests of test_atrous.py; these tests cover
what is particular to the kernel: its stage chain for every option (against the torch path and the float64
reference), its vector blocks and rings at the seams, its threading, the custom operator, its limits and
what "auto" does with them.
"""

from __future__ import annotations

import math

import pytest
import torch
from conftest import make_gbuffer, needs_native, tiny_weight_sum_gbuffer
from reference import reference_atrous_pass

from torch_ssgi.atrous import ATrousFilter, atrous_filter
from torch_ssgi.native.atrous_op import atrous_native

pytestmark = needs_native

TOL = {"rtol": 2e-5, "atol": 2e-6}  # float32 rounding, through up to 4 passes and the variance estimate


def _var(x, seed=0):
    g = torch.Generator().manual_seed(seed)
    return 0.05 + 0.2 * torch.rand(x.shape[0], 1, *x.shape[2:], generator=g)


def _both(x, d, n, var=None, **kw):
    """(native, fused) results with the variance."""
    a = atrous_filter(x, d, n, var, strategy="native", return_variance=True, **kw)
    b = atrous_filter(x, d, n, var, strategy="fused", return_variance=True, **kw)
    return a, b


def _close(a, b):
    (out_a, var_a), (out_b, var_b) = a, b
    torch.testing.assert_close(out_a, out_b, **TOL)
    if var_b is None:
        assert var_a is None
    else:
        torch.testing.assert_close(var_a, var_b, **TOL)


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize(
    "options",
    [
        {},
        {"passes": 4, "kernel_size": 3},  # the quality preset
        {"passes": 3, "kernel_size": 5, "variance_kernel_size": 5},
        {"passes": 2, "kernel_size": 1, "variance_kernel_size": 1},
        {"passes": 3, "kernel_size": 3, "sigma_luminance": None},
        {"passes": 2, "kernel_size": 7, "sigma_normal": 0.0, "sigma_luminance": 1.0},
        {"passes": 2, "kernel_size": 3, "sigma_normal": 1.0, "variance_kernel_size": 7},
    ],
)
def test_every_stage_chain_matches_the_torch_path(channels, options):
    x, d, n = make_gbuffer(2, channels, 23, 37, seed=channels)
    _close(*_both(x, d, n, **options))
    _close(*_both(x, d, n, _var(x), **options))  # a given variance: no moments stage


@pytest.mark.parametrize("C", [1, 3])
def test_passes_match_the_float64_reference(C):
    x, d, n = make_gbuffer(1, C, 6, 19, seed=C)
    d[:, :, 0:2, 0:3] = math.inf
    n[:, :, 0:2, 0:3] = 0.0
    x[:, 0, 4, 4] = math.nan
    n[:, :, 5, 1] = 0.0
    var = _var(x)
    ref, ref_var = reference_atrous_pass(x, d, n, var, step=1, kernel_size=3)
    ref, ref_var = reference_atrous_pass(ref, d, n, ref_var, step=2, kernel_size=3)
    kw = {"passes": 2, "kernel_size": 3, "return_variance": True, "strategy": "native"}
    out, out_var = atrous_filter(x, d, n, var, **kw)
    torch.testing.assert_close(out.double(), ref, rtol=2e-6, atol=2e-6)
    torch.testing.assert_close(out_var.double(), ref_var, rtol=2e-5, atol=1e-8)


@pytest.mark.parametrize("size", [(1, 1), (1, 17), (3, 2), (9, 15), (9, 16), (5, 33), (40, 47)])
def test_odd_sizes_rows_narrower_than_a_block_and_steps_past_the_border(size):
    # Blocks are one vector register wide (the last one overlaps its neighbour, narrower rows are padded);
    # steps 4 and 8 reach past the border of small images (clamped coordinates).
    x, d, n = make_gbuffer(1, 3, *size, seed=sum(size))
    _close(*_both(x, d, n, passes=4, kernel_size=3))


@pytest.mark.parametrize("width", [15, 16, 17, 31, 33, 48])
def test_hard_pixels_on_block_seams(width):
    x, d, n = make_gbuffer(2, 3, 13, width, seed=width)
    for col in {0, 7, 8, 15, 16, 31, 32, width - 1} & set(range(width)):
        x[0, 1, 3, col] = math.nan
        d[1, 0, 5, col] = math.inf
        n[0, :, 8, col] = 0.0
        x[1, :, 10, col] = math.inf
    a, b = _both(x, d, n, passes=4, kernel_size=3)
    assert torch.isfinite(a[0]).all() and torch.isfinite(a[1]).all()
    _close(a, b)


@pytest.mark.parametrize("size", [(1, 1), (1, 9), (2, 5), (7, 3), (31, 17), (64, 20)])
def test_result_does_not_depend_on_the_thread_count(size):
    # Every stage row is computed the same way by whichever band (thread) computes it, including the rows a
    # band computes again at its start for the stages it feeds.
    x, d, n = make_gbuffer(2, 3, *size, seed=3)
    threads = torch.get_num_threads()
    try:
        outs = []
        for t in (1, 2, 3, 8):
            torch.set_num_threads(t)
            kw = {"passes": 4, "kernel_size": 3, "return_variance": True, "strategy": "native"}
            outs.append(atrous_filter(x, d, n, **kw))
    finally:
        torch.set_num_threads(threads)
    for out, var in outs[1:]:
        assert torch.equal(out, outs[0][0]) and torch.equal(var, outs[0][1])


def test_batch_equals_one_image_at_a_time():
    x, d, n = make_gbuffer(3, 3, 11, 21, seed=6)
    kw = {"passes": 3, "kernel_size": 3, "strategy": "native"}
    whole = atrous_filter(x, d, n, **kw)
    for b in range(3):
        one = atrous_filter(x[b : b + 1], d[b : b + 1], n[b : b + 1], **kw)
        assert torch.equal(whole[b : b + 1], one)


def test_tiny_weight_sum_and_overflow():
    x, d, n = tiny_weight_sum_gbuffer()
    kw = {"passes": 2, "kernel_size": 3, "sigma_depth": 0.02}
    a, b = _both(x, d, n, **kw)
    assert torch.isfinite(a[0]).all() and torch.isfinite(a[1]).all() and (a[1] >= 0).all()
    _close(a, b)
    # Pass 0's sums overflow next to two values near float32's max; the next passes heal them.
    x = make_gbuffer(1, 3, 12, 14, seed=5)[0]
    d, n = torch.ones(1, 1, 12, 14), torch.zeros(1, 3, 12, 14)
    n[:, 2] = 1
    x[0, :, 6, 6:8] = 3e38
    out = atrous_filter(x, d, n, passes=3, sigma_luminance=None, strategy="native")
    assert torch.isfinite(out).all()


def test_half_precision_is_accumulated_in_float32():
    x, d, n = make_gbuffer(1, 3, 11, 13)
    for dtype in (torch.float16, torch.bfloat16):
        args = [t.to(dtype) for t in (x, d, n)]
        out = atrous_filter(*args, passes=4, kernel_size=3, strategy="native")
        ref = atrous_filter(*args, passes=4, kernel_size=3, strategy="fused")
        assert out.dtype == dtype
        torch.testing.assert_close(out.float(), ref.float(), rtol=1e-2, atol=1e-2)  # one rounding to dtype
    var16 = _var(x).half()  # a variance in another dtype is accumulated in float32 too
    _close(*_both(x, d, n, var16, passes=2, kernel_size=3))


def test_non_contiguous_inputs():
    x, d, n = make_gbuffer(1, 3, 12, 10)
    xt, dt, nt = (t.transpose(2, 3).contiguous().transpose(2, 3) for t in (x, d, n))
    want = atrous_filter(x, d, n, strategy="native")
    assert torch.equal(atrous_filter(xt, dt, nt, strategy="native"), want)


def test_gradients_equal_the_torch_path():
    x, d, n = (t.requires_grad_() for t in make_gbuffer(1, 3, 10, 12, seed=5))
    var = _var(x).requires_grad_()
    g = torch.Generator().manual_seed(1)
    w_out, w_var = torch.rand(x.shape, generator=g), torch.rand(var.shape, generator=g)
    grads = {}
    for strategy in ("native", "fused"):
        out, v = atrous_filter(x, d, n, var, passes=2, kernel_size=3, return_variance=True, strategy=strategy)
        grads[strategy] = torch.autograd.grad((out * w_out).sum() + (v * w_var).sum(), (x, d, n, var))
    for a, b in zip(grads["native"], grads["fused"], strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)  # the same torch graph differentiated
    x2 = x.detach().requires_grad_()  # only the inputs that ask for a gradient get one
    (gx,) = torch.autograd.grad(atrous_filter(x2, d.detach(), n.detach(), strategy="native").sum(), (x2,))
    assert torch.isfinite(gx).all()


@pytest.mark.filterwarnings("ignore:`torch.jit.script_method` is deprecated:DeprecationWarning")  # opcheck's
def test_custom_op_registration_passes_opcheck():
    x, d, n = make_gbuffer(1, 2, 6, 7, seed=9)
    x.requires_grad_()
    m = torch.stack([x.detach().mean(1), x.detach().square().mean(1)], dim=1).requires_grad_()
    h = torch.arange(42.0).view(1, 1, 6, 7) % 7
    ex = torch.zeros(1, 1, 6, 7, dtype=torch.bool)
    ex[..., 2:4, 1:3] = True
    cases = ((None, None, None, 4.0), (_var(x), None, None, 4.0), (None, None, None, None), (None, m, h, 4.0))
    for var, moments, history, lum in cases:
        for exclude in (None, ex):
            args = (x, d, n, var, moments, history, 9.0, 2, 3, 2.0, 0.1, 16.0, lum, 3, True, exclude)
            torch.library.opcheck(atrous_native, args)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"dtype": torch.float64}, r"radiance: strategy='native' computes in float32, got float64"),
        ({"channels": 5}, r"radiance: strategy='native' filters up to 4 channels, got 5"),
        ({"sigma_normal": 3.0}, r"sigma_normal: strategy='native' needs 0 or a power of two up to 1024"),
        ({"passes": 13}, r"passes: strategy='native' runs up to 12 passes, got 13"),
        ({"device": "meta"}, r"radiance: strategy='native' runs on CPU tensors, got device meta"),
    ],
)
def test_unsupported_calls_raise_for_native_and_fall_back_for_auto(change, match):
    x, d, n = make_gbuffer(1, change.get("channels", 3), 5, 6)
    dtype, device = change.get("dtype", torch.float32), change.get("device", "cpu")
    x, d, n = (t.to(dtype=dtype, device=device) for t in (x, d, n))
    kw = {k: v for k, v in change.items() if k in ("sigma_normal", "passes")}
    with pytest.raises(ValueError, match=match + r".*use strategy='fused' or 'auto'"):
        atrous_filter(x, d, n, strategy="native", **kw)
    if x.device.type == "meta" or "passes" in change:
        # 13 passes reach 2 << 12 pixels: the torch path pads its guides by that reach (gigabytes even for
        # this 5x6 image), so the fallback is checked by the other cases.
        return
    f = ATrousFilter(**kw)
    torch.testing.assert_close(f(x, d, n), atrous_filter(x, d, n, strategy="fused", **kw), rtol=0, atol=0)
    assert f.last_path == "fused"


def test_module_auto_takes_native_for_inference_and_shows_it():
    x, d, n = make_gbuffer(2, 3, 11, 19, seed=13)
    f = ATrousFilter(passes=4, kernel_size=3)
    assert f.strategy == "auto" and "strategy='auto'" in repr(f) and f.last_path is None
    out = f(x, d, n)
    assert f.last_path == "native"
    assert torch.equal(out, atrous_filter(x, d, n, passes=4, kernel_size=3, strategy="native"))
    f(x.requires_grad_(), d, n)  # a gradient flows: the torch path
    assert f.last_path == "fused"
    assert "strategy='native'" in repr(ATrousFilter(strategy="native"))
    with pytest.raises(ValueError, match="strategy"):
        ATrousFilter(strategy="compiled")


@pytest.mark.slow
def test_runs_inside_a_full_torch_compile_graph():
    x, d, n = make_gbuffer(1, 3, 12, 20, seed=8)
    f = ATrousFilter(passes=4, kernel_size=3, strategy="native")
    compiled = torch.compile(f, fullgraph=True)  # fullgraph: the custom op must trace, no graph break
    torch.testing.assert_close(compiled(x, d, n), f(x, d, n), rtol=0, atol=0)


# --- temporal moments: the per-pixel choice in the row preparation ---------------------------------------


def _moments_and_history(x, trusted_rows, seed=0):
    """Moments ``(B, 2, H, W)`` and a history ``(B, 1, H, W)``: rows in ``trusted_rows`` hold only long
    histories (the kernel's moments blur skips them), the others a mix of short, long, 0 and NaN."""
    g = torch.Generator().manual_seed(seed)
    B, _, H, W = x.shape
    lum = x.mean(1, keepdim=True).nan_to_num(0.0, 0.0, 0.0)
    m = torch.cat([lum, lum.square() + 0.2 * torch.rand(B, 1, H, W, generator=g)], dim=1)
    h = torch.randint(0, 12, (B, 1, H, W), generator=g).float()
    h[:, :, :, ::5] = math.nan
    h[:, :, trusted_rows] = 4.0
    return m, h


@pytest.mark.parametrize(
    "trusted_rows",
    [
        slice(0, 0),  # no row skipped
        slice(None),  # every row skipped: the given variance only
        slice(1, None, 2),  # every other row
        slice(3, 9),  # one run: the pair rows after it are rebuilt for the next row
        slice(0, -1),  # all but the last row
    ],
)
@pytest.mark.parametrize("size", [(1, 1), (7, 3), (21, 17), (26, 40)])
def test_moments_rows_skipped_or_not_match_the_torch_path(trusted_rows, size):
    x, d, n = make_gbuffer(2, 3, *size, seed=sum(size))
    m, h = _moments_and_history(x, trusted_rows)
    kw = {"passes": 4, "kernel_size": 3, "moments": m, "history_length": h, "max_frames": 9.0}
    _close(*_both(x, d, n, **kw))


@pytest.mark.parametrize("width", [15, 16, 17, 33])
def test_moments_hard_pixels_and_excluded_ones(width):
    x, d, n = make_gbuffer(2, 3, 13, width, seed=width)
    m, h = _moments_and_history(x, slice(4, 7))
    for col in {0, 7, 8, 15, 16, width - 1} & set(range(width)):
        x[0, 1, 3, col] = math.nan
        d[1, 0, 5, col] = math.inf
        n[0, :, 8, col] = 0.0
        x[1, :, 10, col] = math.inf
        m[1, 0, 6, col] = math.nan  # a trusted row's non-finite moments: variance 0
    exclude = torch.zeros(2, 1, 13, width, dtype=torch.bool)
    exclude[:, :, 2:4, 1:5] = True
    for ex in (None, exclude):
        kw = {"moments": m, "history_length": h, "max_frames": 19.0, "exclude": ex}
        a, b = _both(x, d, n, passes=4, kernel_size=3, **kw)
        assert torch.isfinite(a[0]).all() and torch.isfinite(a[1]).all()
        _close(a, b)


def test_moments_result_does_not_depend_on_the_thread_count_and_batch():
    x, d, n = make_gbuffer(3, 3, 31, 17, seed=8)
    m, h = _moments_and_history(x, slice(2, 20))
    kw = {"passes": 4, "kernel_size": 3, "return_variance": True, "strategy": "native"}
    threads = torch.get_num_threads()
    try:
        outs = []
        for t in (1, 2, 3, 8):
            torch.set_num_threads(t)
            outs.append(atrous_filter(x, d, n, moments=m, history_length=h, **kw))
    finally:
        torch.set_num_threads(threads)
    for out, var in outs[1:]:
        assert torch.equal(out, outs[0][0]) and torch.equal(var, outs[0][1])
    for b in range(3):
        x1, d1, n1, m1, h1 = (t[b : b + 1] for t in (x, d, n, m, h))
        one = atrous_filter(x1, d1, n1, moments=m1, history_length=h1, **kw)
        assert torch.equal(one[0], outs[0][0][b : b + 1]) and torch.equal(one[1], outs[0][1][b : b + 1])


def test_moments_gradients_equal_the_torch_path():
    x, d, n = make_gbuffer(1, 3, 9, 11, seed=4)
    m, h = _moments_and_history(x, slice(2, 5))
    grads = []
    for strategy in ("native", "fused"):
        xs, ms = x.clone().requires_grad_(), m.clone().requires_grad_()
        kw = {"strategy": strategy, "passes": 2, "kernel_size": 3}
        out = atrous_filter(xs, d, n, moments=ms, history_length=h, **kw)
        grads.append(torch.autograd.grad(out.square().sum(), (xs, ms)))
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


# --- the exclusion plane and strided moments: read in place, the same bits as the copies they replace -------


@pytest.mark.parametrize("variance", ["own", "given", "moments", "none"])
@pytest.mark.parametrize("width", [5, 16, 33])
def test_exclude_is_bitwise_a_non_finite_depth(variance, width):
    x, d, n = make_gbuffer(2, 3, 15, width, seed=width)
    ex = torch.zeros(2, 1, 15, width, dtype=torch.bool)
    ex[0, :, 3:6, 1:4] = True
    ex[1, :, 9:, width // 2 :] = True
    ex[1, :, 0, 0] = True
    kw = {"passes": 4, "kernel_size": 3, "return_variance": True, "strategy": "native"}
    if variance == "given":
        kw["variance"] = _var(x)
    elif variance == "moments":
        m, h = _moments_and_history(x, slice(4, 9))
        kw.update(moments=m, history_length=h, max_frames=9.0)
    elif variance == "none":
        kw["sigma_luminance"] = None
    out, var = atrous_filter(x, d, n, exclude=ex, **kw)
    want, want_var = atrous_filter(x, d.masked_fill(ex, math.nan), n, **kw)
    assert torch.equal(out, want)
    assert (var is None and want_var is None) or torch.equal(var, want_var)
    assert torch.equal(out[ex.expand_as(out)], x[ex.expand_as(x)])  # excluded pixels keep their value
    # A non-contiguous mask (a channel of a larger one) reads the same.
    wide = torch.cat([ex, ~ex], dim=1)
    assert torch.equal(atrous_filter(x, d, n, exclude=wide[:, :1], **kw)[0], out)


def test_moments_and_history_views_of_a_larger_batch_need_no_copy():
    x, d, n = make_gbuffer(3, 3, 17, 21, seed=3)
    m, h = _moments_and_history(x, slice(5, 11))
    # As the temporal history holds them: channels of one (B, C + 2 + 1, H, W) buffer.
    slot = torch.cat([x, m, h], dim=1)
    mv, hv = slot[:, 3:5], slot[:, 5:6]
    assert not mv.is_contiguous() and not hv.is_contiguous() and mv[0].is_contiguous()
    kw = {"passes": 4, "kernel_size": 3, "max_frames": 9.0, "return_variance": True, "strategy": "native"}
    want = atrous_filter(x, d, n, moments=m, history_length=h, **kw)
    got = atrous_filter(x, d, n, moments=mv, history_length=hv, **kw)
    assert torch.equal(got[0], want[0]) and torch.equal(got[1], want[1])
    # A batch stride of 0 (one image's moments for all) and images that are themselves strided (a copy).
    m0, h0 = m[:1].expand(3, -1, -1, -1), h[:1].expand(3, -1, -1, -1)
    want0 = atrous_filter(x, d, n, moments=m0.contiguous(), history_length=h0.contiguous(), **kw)
    got0 = atrous_filter(x, d, n, moments=m0, history_length=h0, **kw)
    assert torch.equal(got0[0], want0[0]) and torch.equal(got0[1], want0[1])
    mt, ht = m.transpose(2, 3).contiguous().transpose(2, 3), h.transpose(2, 3).contiguous().transpose(2, 3)
    got_t = atrous_filter(x, d, n, moments=mt, history_length=ht, **kw)
    assert torch.equal(got_t[0], want[0]) and torch.equal(got_t[1], want[1])


@pytest.mark.parametrize("kernel", [(3, 3), (5, 5), (3, 7)])
def test_moments_blur_on_part_of_a_row_matches_the_torch_path(kernel):
    # Few short histories per row, at and around block seams and the borders: the kernel's moments blur
    # runs only on the blocks around them, and reads back pair rows written on other columns.
    x, d, n = make_gbuffer(2, 3, 19, 70, seed=kernel[1])
    m, h = _moments_and_history(x, slice(None))
    spots = [(1, 0), (2, 17), (3, 15), (3, 16), (4, 40), (6, 69), (7, 31), (7, 33), (8, 2), (11, 50)]
    spots.append((12, 20))
    for y, col in spots:
        h[0, 0, y, col] = 1.0
        h[1, 0, 18 - y, 69 - col] = math.nan
    kw = {"passes": 3, "kernel_size": kernel[0], "variance_kernel_size": kernel[1]}
    kw.update(moments=m, history_length=h, max_frames=9.0)
    a, b = _both(x, d, n, **kw)
    _close(a, b)
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(3)
        c = atrous_filter(x, d, n, strategy="native", return_variance=True, **kw)
    finally:
        torch.set_num_threads(threads)
    assert torch.equal(c[0], a[0]) and torch.equal(c[1], a[1])


# --- the formula options: depth_step_power (a multiply per pass) and prefilter_luminance (pass 0's guide) ---

#: Each option alone and both.
OPTIONS = [
    {"depth_step_power": 2.0},
    {"prefilter_luminance": True},
    {"depth_step_power": 2.0, "prefilter_luminance": True},
]
OPTION_IDS = ["depth_step_power", "prefilter_luminance", "both"]


def _options_close(x, d, n, options, var=None, **kw):
    """Native == fused with ``options``, and, where they act (depth_step_power from pass 1 on, the guide;
    both with taps to weigh), the options change the result (so the comparison tells)."""
    a, b = _both(x, d, n, var, **options, **kw)
    _close(a, b)
    acts = options.get("depth_step_power", 0.0) > 0 and kw.get("passes", 2) > 1
    acts = (acts or options.get("prefilter_luminance", False)) and kw.get("kernel_size", 5) > 1
    off = atrous_filter(x, d, n, var, strategy="native", **kw)
    assert acts != torch.allclose(a[0], off, rtol=1e-4, atol=1e-4)
    return a


@pytest.mark.parametrize("options", OPTIONS, ids=OPTION_IDS)
@pytest.mark.parametrize(
    "chain",
    [
        {"passes": 4, "kernel_size": 3},  # the quality preset
        {"passes": 1, "kernel_size": 3},
        {"passes": 2, "kernel_size": 5, "variance_kernel_size": 5},
        {"passes": 3, "kernel_size": 1, "variance_kernel_size": 3},
        {"passes": 5, "kernel_size": 3, "variance_kernel_size": 7},
        {"passes": 3, "kernel_size": 3, "sigma_normal": 1.0},  # the normal term's run-time exponent
    ],
)
@pytest.mark.parametrize("variance", ["own", "given", "moments"])
def test_options_every_stage_chain_match_the_torch_path(options, chain, variance):
    x, d, n = make_gbuffer(2, 3, 23, 37, seed=chain["passes"])
    kw = {"sigma_depth": 0.03, "sigma_luminance": 6.0, **chain}
    if variance == "moments":
        m, h = _moments_and_history(x, slice(3, 12))
        kw.update(moments=m, history_length=h, max_frames=9.0)
    _options_close(x, d, n, options, _var(x) if variance == "given" else None, **kw)


@pytest.mark.parametrize("channels", [1, 2, 4])
def test_options_every_channel_count(channels):
    x, d, n = make_gbuffer(2, channels, 17, 21, seed=channels)
    kw = {"passes": 4, "kernel_size": 3, "sigma_depth": 0.03}
    _options_close(x, d, n, OPTIONS[2], **kw)


def test_depth_step_power_without_the_luminance_term_and_tiny_scales():
    x, d, n = make_gbuffer(2, 3, 19, 29, seed=2)
    kw = {"passes": 4, "kernel_size": 3, "sigma_depth": 0.03}
    _options_close(x, d, n, {"depth_step_power": 1.5}, sigma_luminance=None, **kw)
    # Scales that underflow to 0 in float32 after pass 0 (2^-300): no depth term there.
    _options_close(x, d, n, {"depth_step_power": 300.0}, **kw)


@pytest.mark.parametrize("options", OPTIONS, ids=OPTION_IDS)
@pytest.mark.parametrize("width", [15, 16, 17, 33])
def test_options_hard_pixels_excluded_ones_and_block_seams(options, width):
    x, d, n = make_gbuffer(2, 3, 13, width, seed=width)
    m, h = _moments_and_history(x, slice(4, 7))
    for col in {0, 7, 8, 15, 16, 31, 32, width - 1} & set(range(width)):
        x[0, 1, 3, col] = math.nan
        d[1, 0, 5, col] = math.inf
        n[0, :, 8, col] = 0.0
        n[1, 0, 2, col] = math.nan
        x[1, :, 10, col] = math.inf
    x[0, :, 9:12, 0:3] = math.nan  # (10, 1): no gated sample in its whole 3x3 window
    exclude = torch.zeros(2, 1, 13, width, dtype=torch.bool)
    exclude[:, :, 2:4, 1:5] = True
    exclude[1, :, 11:, width - 3 :] = True
    kw = {"passes": 4, "kernel_size": 3, "sigma_depth": 0.03}
    for ex in (None, exclude):
        for extra in ({}, {"moments": m, "history_length": h, "max_frames": 19.0}):
            a, b = _both(x, d, n, exclude=ex, **options, **extra, **kw)
            assert torch.isfinite(a[0]).all() and torch.isfinite(a[1]).all()
            _close(a, b)


def test_options_without_geometry_and_with_huge_values():
    x, d, n = make_gbuffer(1, 3, 9, 20, seed=1)
    kw = {"passes": 3, "kernel_size": 3, **OPTIONS[2]}
    nothing = atrous_filter(x, torch.full_like(d, math.inf), n, strategy="native", **kw)
    assert torch.equal(nothing, x)  # no pixel has geometry: each keeps its value
    big = x.clone()
    big[0, :, 4, 6:8] = 1e37  # the passes' and the guide's sums near float32's max
    big[0, 1, 2, 12] = -1e37
    _close(*_both(big, d, n, **kw))
    # Near float32's max the sums of the guide's unweighted products would overflow (|l| > FLT_MAX / 16);
    # the kernel weighs first, so its guide (a mean) stays finite and no NaN spreads.
    big[0, :, 4, 6:8] = 3e38
    big[0, 1, 2, 12] = -3e38
    out, var = atrous_filter(big, d, n, strategy="native", return_variance=True, **kw)
    assert torch.isfinite(out).all() and torch.isfinite(var).all()
    x, d, n = tiny_weight_sum_gbuffer()
    a, b = _both(x, d, n, passes=2, kernel_size=3, sigma_depth=0.02, **OPTIONS[2])
    assert torch.isfinite(a[0]).all() and torch.isfinite(a[1]).all() and (a[1] >= 0).all()
    _close(a, b)


@pytest.mark.parametrize("size", [(1, 1), (1, 17), (2, 1), (3, 2), (9, 15), (9, 16), (5, 33), (40, 47)])
def test_options_odd_sizes_and_rows_narrower_than_a_block(size):
    x, d, n = make_gbuffer(2, 3, *size, seed=sum(size))
    m, h = _moments_and_history(x, slice(0, size[0], 2))
    kw = {"passes": 4, "kernel_size": 3, "sigma_depth": 0.03, **OPTIONS[2]}
    _close(*_both(x, d, n, **kw))
    _close(*_both(x, d, n, moments=m, history_length=h, max_frames=9.0, **kw))


@pytest.mark.parametrize("variance", ["own", "given", "moments", "none"])
@pytest.mark.parametrize("options", OPTIONS, ids=OPTION_IDS)
def test_options_result_does_not_depend_on_the_thread_count(options, variance):
    # Bands start mid-image: each band prepares its first input rows (one more for pass 0's guide) again.
    x, d, n = make_gbuffer(2, 3, 37, 19, seed=5)
    kw = {"passes": 4, "kernel_size": 3, "sigma_depth": 0.03, "return_variance": True, "strategy": "native"}
    if variance == "given":
        kw["variance"] = _var(x)
    elif variance == "moments":
        m, h = _moments_and_history(x, slice(5, 30))
        kw.update(moments=m, history_length=h, max_frames=9.0)
    elif variance == "none":  # no luminance term: prefilter_luminance is an error, depth_step_power alone
        options = {"depth_step_power": options.get("depth_step_power", 1.0)}
        kw["sigma_luminance"] = None
    threads = torch.get_num_threads()
    try:
        outs = []
        for t in (1, 2, 3, 8):
            torch.set_num_threads(t)
            outs.append(atrous_filter(x, d, n, **options, **kw))
    finally:
        torch.set_num_threads(threads)
    for out, var in outs[1:]:
        assert torch.equal(out, outs[0][0])
        assert (var is None and outs[0][1] is None) or torch.equal(var, outs[0][1])


def test_options_batch_with_moments_views_equals_one_image_at_a_time():
    x, d, n = make_gbuffer(3, 3, 17, 21, seed=3)
    m, h = _moments_and_history(x, slice(5, 11))
    slot = torch.cat([x, m, h], dim=1)  # as the temporal history holds them: channel views, no copy
    mv, hv = slot[:, 3:5], slot[:, 5:6]
    assert not mv.is_contiguous() and not hv.is_contiguous()
    kw = {"passes": 4, "kernel_size": 3, "sigma_depth": 0.03, "max_frames": 9.0, "return_variance": True}
    kw.update(OPTIONS[2])
    got = atrous_filter(x, d, n, moments=mv, history_length=hv, strategy="native", **kw)
    want = atrous_filter(x, d, n, moments=m, history_length=h, strategy="fused", **kw)
    _close(got, want)
    for b in range(3):
        x1, d1, n1, m1, h1 = (t[b : b + 1] for t in (x, d, n, m, h))
        one = atrous_filter(x1, d1, n1, moments=m1, history_length=h1, strategy="native", **kw)
        assert torch.equal(one[0], got[0][b : b + 1]) and torch.equal(one[1], got[1][b : b + 1])


def test_options_off_are_the_kernel_without_them():
    # depth_step_power 0 multiplies nothing (no scales reach the kernel) and a pass-0-only factor of 1 is
    # skipped too: the same bits as the default call; one pass with depth_step_power > 0 is pass 0 alone.
    x, d, n = make_gbuffer(2, 3, 15, 26, seed=7)
    kw = {"passes": 3, "kernel_size": 3, "return_variance": True, "strategy": "native"}
    off = atrous_filter(x, d, n, **kw)
    zero = atrous_filter(x, d, n, depth_step_power=0.0, prefilter_luminance=False, **kw)
    assert torch.equal(off[0], zero[0]) and torch.equal(off[1], zero[1])
    kw["passes"] = 1
    one = atrous_filter(x, d, n, depth_step_power=3.0, **kw)
    assert torch.equal(one[0], atrous_filter(x, d, n, **kw)[0])


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"depth_step_power": -1.0}, r"depth_step_power: expected a finite float >= 0, got -1.0"),
        ({"depth_step_power": math.nan}, r"depth_step_power: expected a finite float >= 0, got nan"),
        ({"depth_step_power": math.inf}, r"depth_step_power: expected a finite float >= 0, got inf"),
        ({"prefilter_luminance": True, "sigma_luminance": None}, r"prefilter_luminance: needs the luminance"),
    ],
)
def test_bad_options_reaching_the_op_raise(change, match):
    # atrous_filter validates first; the op checks again, since the kernel must never see them.
    x, d, n = make_gbuffer(1, 3, 5, 6)
    args = {"depth_step_power": 0.0, "prefilter_luminance": False, "sigma_luminance": 4.0, **change}
    with pytest.raises(ValueError, match=match):
        atrous_native(
            x,
            d,
            n,
            None,
            None,
            None,
            9.0,
            2,
            3,
            2.0,
            0.1,
            16.0,
            args["sigma_luminance"],
            3,
            True,
            None,
            args["depth_step_power"],
            args["prefilter_luminance"],
        )


def test_auto_takes_native_with_the_options():
    x, d, n = make_gbuffer(2, 3, 11, 19, seed=13)
    kw = {"passes": 4, "kernel_size": 3, "sigma_depth": 0.03, **OPTIONS[2]}
    f = ATrousFilter(**kw)
    out = f(x, d, n)
    assert f.last_path == "native"
    assert torch.equal(out, atrous_filter(x, d, n, strategy="native", **kw))


def test_options_gradients_equal_the_torch_path():
    x, d, n = (t.requires_grad_() for t in make_gbuffer(1, 3, 10, 12, seed=5))
    var = _var(x).requires_grad_()
    g = torch.Generator().manual_seed(2)
    w_out, w_var = torch.rand(x.shape, generator=g), torch.rand(var.shape, generator=g)
    grads = {}
    for strategy in ("native", "fused"):
        out, v = atrous_filter(
            x, d, n, var, passes=2, kernel_size=3, return_variance=True, strategy=strategy, **OPTIONS[2]
        )
        grads[strategy] = torch.autograd.grad((out * w_out).sum() + (v * w_var).sum(), (x, d, n, var))
    for a, b in zip(grads["native"], grads["fused"], strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)  # the same torch graph differentiated


@pytest.mark.filterwarnings("ignore:`torch.jit.script_method` is deprecated:DeprecationWarning")  # opcheck's
def test_custom_op_with_the_options_passes_opcheck():
    x, d, n = make_gbuffer(1, 2, 6, 7, seed=9)
    x.requires_grad_()
    m = torch.stack([x.detach().mean(1), x.detach().square().mean(1)], dim=1)
    h = torch.arange(42.0).view(1, 1, 6, 7) % 7
    for moments, history in ((None, None), (m, h)):
        args = (x, d, n, None, moments, history, 9.0, 3, 3, 2.0, 0.03, 16.0, 4.0, 3, True, None, 2.0, True)
        torch.library.opcheck(atrous_native, args)


@pytest.mark.parametrize("history", [False, True])
def test_kept_out_hdr_pixels_have_the_torch_paths_zero_variance(history):
    # A pixel kept out keeps its own moments (l, l^2): its variance is exactly 0 on the torch path. A fused
    # multiply-add in the kernel left the rounding residual of l^2 there (l = 200: ~1e-3), which the
    # luminance term's 3x3 prefilter spread to the light's neighbours (0.7% apart from the torch path).
    x, d, n = make_gbuffer(1, 3, 12, 20)
    x[:, :, 2:4, 3:6] = 200.0
    exclude = torch.zeros(1, 1, 12, 20, dtype=torch.bool)
    exclude[:, :, 2:4, 3:6] = True
    kw = dict(passes=4, kernel_size=3, sigma_luminance=6.0, exclude=exclude, return_variance=True)
    if history:  # the temporal form, every pixel too short a history: the spatial estimate everywhere
        lum = x.mean(1, keepdim=True)
        kw.update(moments=torch.cat([lum, lum.square()], 1), history_length=torch.ones(1, 1, 12, 20))
    want, want_var = atrous_filter(x, d, n, strategy="fused", **kw)
    got, got_var = atrous_filter(x, d, n, strategy="native", **kw)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)
    assert torch.equal(got_var[exclude], want_var[exclude])
