"""Tests for torch_ssgi.native.bilateral_op: the C++ kernel behind ``bilateral_blur(strategy="native")``.

The strategy also runs through every strategy-parametrised test of test_bilateral.py (reference, hard cases,
dtypes, layouts, gradcheck); these tests cover what is particular to the kernel: each of its specialised
loops, its threading, the custom operator's registration and its CPU-only device rule.
"""

from __future__ import annotations

import math

import pytest
import torch
from conftest import make_gbuffer, needs_native
from reference import reference_bilateral_blur

from torch_ssgi import BilateralBlur, bilateral_blur
from torch_ssgi.native.bilateral_op import bilateral_blur_native, bilateral_blur_op

pytestmark = needs_native


# float with C = 1, 3, 4, sigma_normal 0 or a power of two <= 1024 and k = 3, 5, 7, 9 takes the pair path (one
# unrolled loop per radius); the rest (k = 1, k >= 11 too) the general one.
@pytest.mark.parametrize("channels", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("sigma_normal", [0.0, 1.0, 2.0, 16.0, 1024.0, 3.0, 0.5, 2048.0])
def test_every_loop_matches_the_reference(channels, sigma_normal):
    x, d, n = make_gbuffer(2, channels, 9, 13, seed=channels)
    for k in (1, 3, 5, 7, 9, 11):
        out = bilateral_blur(x, d, n, kernel_size=k, sigma_normal=sigma_normal, strategy="native")
        ref = reference_bilateral_blur(x, d, n, k, 2.0, 0.1, sigma_normal)
        tol = max(2e-6, sigma_normal * 1e-7)  # float32 rounding of cos, amplified sigma_normal times
        torch.testing.assert_close(out.double(), ref, rtol=tol, atol=tol)


@pytest.mark.parametrize("width", [15, 16, 17, 33, 47])
@pytest.mark.parametrize("kernel_size", [1, 3, 5, 7, 9])
def test_pair_path_across_block_seams(width, kernel_size):
    # The pair path sums blocks of one vector register (16 pixels with AVX-512, 8 with AVX, 4 otherwise;
    # rows are rounded up to whole blocks, images narrower than a block prepared through a padded copy) and
    # reads each pair weight back at a column shift: widths around multiples of 16, with hard pixels on the
    # seams, against the float64 reference.
    x, d, n = make_gbuffer(2, 3, 11, width, seed=width)
    for col in {0, 14, 15, 16, 31, 32, width - 1} & set(range(width)):
        x[0, 1, 3, col] = math.nan
        d[1, 0, 5, col] = math.inf
        n[0, :, 7, col] = 0.0
    out = bilateral_blur(x, d, n, kernel_size=kernel_size, strategy="native")
    assert torch.isfinite(out).all()
    ref = reference_bilateral_blur(x, d, n, kernel_size)
    torch.testing.assert_close(out.double(), ref, rtol=2e-6, atol=2e-6)


# The pair path's strips: at most 4096 columns at k = 3, 2048 at k = 5, 1024 above; the general path's 1024.
@pytest.mark.parametrize("kernel_size,width,columns", [(3, 4200, 4096), (5, 2100, 2048), (9, 2100, 1024)])
def test_column_strips_join_seamlessly(kernel_size, width, columns):
    # Images wider than a strip run in nearly equal strips, each with its neighbours' columns as halo (clamped
    # only at the image border): the strips' seams must be invisible. The fused strategy is the reference
    # here (it is tested against the float64 loop; that loop is too slow at this width).
    x, d, n = make_gbuffer(1, 3, 6, width, seed=21)
    for cols in (columns, 1024):  # the pair path's strips, the general path's
        strips = -(-width // cols)
        for seam in (width * i // strips for i in range(1, strips)):  # hard pixels on every seam
            x[0, 0, 2, seam - 1 : seam + 2] = math.nan
            d[0, 0, 3, seam] = math.inf
    for channels in (3, 2):  # the pair path and the general one
        out = bilateral_blur(x[:, :channels], d, n, kernel_size=kernel_size, strategy="native")
        fused = bilateral_blur(x[:, :channels], d, n, kernel_size=kernel_size, strategy="fused")
        torch.testing.assert_close(out, fused, rtol=2e-6, atol=2e-6)


@pytest.mark.parametrize("size", [(1, 1), (1, 9), (2, 5), (7, 3), (31, 17)])
def test_result_does_not_depend_on_the_thread_count(size):
    x, d, n = make_gbuffer(2, 3, *size, seed=3)
    threads = torch.get_num_threads()
    try:
        outs = []
        for t in (1, 2, 3, 8):  # more threads than rows for the small sizes
            torch.set_num_threads(t)
            outs.append(bilateral_blur(x, d, n, strategy="native"))
    finally:
        torch.set_num_threads(threads)
    for out in outs[1:]:
        assert torch.equal(out, outs[0])  # each row is computed the same way by whichever thread owns it


def test_gradients_equal_the_fused_strategy():
    x, d, n = (t.double().requires_grad_() for t in make_gbuffer(1, 3, 10, 12, seed=5))
    grads = {}
    for strategy in ("native", "fused"):
        out = bilateral_blur(x, d, n, strategy=strategy)
        grads[strategy] = torch.autograd.grad((out * out).sum(), (x, d, n))
    for a, b in zip(grads["native"], grads["fused"], strict=True):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-12)
    # Only the inputs that ask for a gradient get one.
    x2 = x.detach().requires_grad_()
    (gx,) = torch.autograd.grad(bilateral_blur(x2, d.detach(), n.detach(), strategy="native").sum(), (x2,))
    assert torch.isfinite(gx).all()


@pytest.mark.filterwarnings("ignore:`torch.jit.script_method` is deprecated:DeprecationWarning")  # opcheck's
def test_custom_op_registration_passes_opcheck():
    x, d, n = make_gbuffer(1, 2, 6, 7, dtype=torch.float64, seed=9)
    x.requires_grad_()
    torch.library.opcheck(bilateral_blur_op, (x, d, n, 3, 2.0, 0.1, 16.0))


def test_direct_call_equals_the_operator_and_grad_takes_the_operator(monkeypatch):
    # Eager calls on plain tensors without gradients skip the operator's dispatch: the same bits as the
    # operator; with a gradient wanted the call goes through the operator (its autograd formula).
    x, d, n = make_gbuffer(1, 3, 10, 21, seed=4)
    args = (5, 2.0, 0.1, 16.0)
    with torch.no_grad():
        direct = bilateral_blur_native(x, d, n, *args)
    assert torch.equal(direct, bilateral_blur_op(x, d, n, *args))
    import torch_ssgi.native.bilateral_op as op_module

    calls = []
    monkeypatch.setattr(op_module, "bilateral_blur_op", lambda *a: calls.append(a) or direct)
    bilateral_blur_native(x, d, n, *args)  # no input requires grad: direct
    assert not calls
    bilateral_blur_native(x.requires_grad_(), d, n, *args)
    assert len(calls) == 1


def test_non_cpu_tensors_are_rejected_with_the_device():
    x, d, n = (t.to("meta") for t in make_gbuffer(1, 3, 4, 4))
    with pytest.raises(ValueError, match=r"radiance: strategy='native' runs on CPU tensors, got device meta"):
        bilateral_blur(x, d, n, strategy="native")


def test_module_with_native_strategy_equals_function():
    x, d, n = make_gbuffer(2, 4, 11, 19, seed=13)
    blur = BilateralBlur(kernel_size=3, sigma_normal=8.0, strategy="native")
    assert "strategy='native'" in repr(blur)
    torch.testing.assert_close(blur(x, d, n), bilateral_blur(x, d, n, kernel_size=3, sigma_normal=8.0))


@pytest.mark.slow
def test_runs_inside_a_full_torch_compile_graph():
    x, d, n = make_gbuffer(1, 3, 12, 20, seed=8)
    blur = BilateralBlur(strategy="native")
    compiled = torch.compile(blur, fullgraph=True)  # fullgraph: the custom op must trace, no graph break
    torch.testing.assert_close(compiled(x, d, n), blur(x, d, n), rtol=0, atol=0)
