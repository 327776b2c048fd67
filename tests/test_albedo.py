"""The albedo demodulation (torch_ssgi/albedo.py): the torch ops and the C++ kernels give the same bits."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import needs_native, num_threads

from torch_ssgi import SSGIDenoiser
from torch_ssgi.albedo import ALBEDO_EPS, albedo_factor, demodulate, demodulate_torch, remodulate

#: Every albedo the factor treats differently: below, at and above eps, signed zeros, NaN, infinities.
SPECIAL = [0.5, 0.0, -0.0, math.nan, 2.0, ALBEDO_EPS, -1.0, math.inf, -math.inf, 1.5e-3, 9e-4, 1e-30]


def _frames(B=2, C=3, H=7, W=13, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(B, C, H, W, generator=g) * 4
    albedo = torch.rand(B, C, H, W, generator=g)
    k = min(len(SPECIAL), albedo.numel())
    albedo.view(-1)[:k] = torch.tensor(SPECIAL[:k])
    hard = torch.tensor([math.nan, math.inf, -math.inf, 3e38])
    x.view(-1)[-min(4, x.numel()) :] = hard[: min(4, x.numel())]
    return x, albedo


def _same(a, b):
    # NaN where NaN, every other value bit for bit.
    assert a.shape == b.shape and a.dtype == b.dtype
    assert torch.equal(a.isnan(), b.isnan())
    assert torch.equal(a.nan_to_num(nan=7.0), b.nan_to_num(nan=7.0))


@needs_native
@pytest.mark.parametrize("shape", [(2, 3, 7, 13), (1, 1, 1, 1), (1, 4, 33, 5), (3, 3, 16, 16)])
def test_native_divide_and_restore_give_the_torch_bits(shape):
    x, albedo = _frames(*shape)
    with torch.no_grad():
        got = demodulate(x, albedo, "native")
        _same(got, demodulate(x, albedo, "torch"))
        _same(got, x / albedo_factor(albedo))
        out = x.clone()
        res = remodulate(out, albedo, "native", inplace=True)
        assert res is out  # written in place
        _same(out, x * albedo_factor(albedo))


@needs_native
def test_non_contiguous_inputs_and_threads():
    x, albedo = _frames(2, 3, 9, 11, seed=1)
    xt, at = x.transpose(2, 3), albedo.transpose(2, 3)  # (2, 3, 11, 9) views
    with torch.no_grad():
        _same(demodulate(xt, at), xt / albedo_factor(at))
        with num_threads(1):
            one = demodulate(x, albedo)
        with num_threads(2):
            two = demodulate(x, albedo)
        _same(one, two)
        # A non-contiguous output cannot be written in place by the kernel: the torch op writes it.
        out = x.clone().transpose(2, 3)
        res = remodulate(out, at, inplace=True)
        assert res is out
        _same(out, xt * albedo_factor(at))


@needs_native
def test_auto_takes_the_kernel_only_without_a_gradient(monkeypatch):
    import torch_ssgi.albedo as mod

    calls = []
    real = mod.native_op

    def spy(name):
        calls.append(name)
        return real(name)

    monkeypatch.setattr(mod, "native_op", spy)
    x, albedo = _frames()
    with torch.no_grad():
        demodulate(x, albedo)
        demodulate(x, albedo, "torch")  # a torch strategy never reaches the kernel
        demodulate(x.half(), albedo.half())  # float16: the torch ops
    assert calls == ["albedo_divide_native"]
    xg = x.nan_to_num().requires_grad_()
    out = demodulate(xg, albedo)
    assert calls == ["albedo_divide_native"]  # a gradient flows: the torch ops
    out.sum().backward()
    torch.testing.assert_close(xg.grad, 1 / albedo_factor(albedo), rtol=0, atol=0)
    # In place is never taken while a graph records the output.
    y = xg * 1
    assert remodulate(y, albedo, inplace=True) is not y


@needs_native
def test_native_op_differentiates_through_the_torch_ops():
    from torch_ssgi.native.albedo_op import albedo_divide_native

    x, albedo = _frames(1, 3, 5, 6, seed=2)
    x = x.nan_to_num(nan=0.0, posinf=1.0, neginf=-1.0).requires_grad_()
    albedo = albedo.nan_to_num(nan=0.5, posinf=2.0, neginf=0.0).requires_grad_()
    out = albedo_divide_native(x, albedo, ALBEDO_EPS)
    grad = torch.randn_like(out)
    gx, ga = torch.autograd.grad(out, (x, albedo), grad)
    wx, wa = torch.autograd.grad(demodulate_torch(x, albedo), (x, albedo), grad)
    torch.testing.assert_close(gx, wx, rtol=0, atol=0)
    torch.testing.assert_close(ga, wa, rtol=0, atol=0)


@needs_native
@pytest.mark.filterwarnings("ignore:`torch.jit.script_method` is deprecated:DeprecationWarning")  # opcheck's
def test_custom_ops_pass_opcheck():
    from torch_ssgi.native.albedo_op import albedo_divide_native, albedo_restore_native_

    x, albedo = _frames(1, 3, 4, 5, seed=3)
    x = x.nan_to_num()
    torch.library.opcheck(albedo_divide_native, (x, albedo.nan_to_num(), ALBEDO_EPS))
    torch.library.opcheck(albedo_restore_native_, (x.clone(), albedo.nan_to_num(), ALBEDO_EPS))


@needs_native
def test_restore_op_refuses_a_non_contiguous_output():
    from torch_ssgi.native.albedo_op import albedo_restore_native_

    out = torch.ones(1, 3, 4, 6).transpose(2, 3)
    with pytest.raises(ValueError, match="out: expected a contiguous tensor"):
        albedo_restore_native_(out, torch.ones(1, 3, 6, 4), ALBEDO_EPS)


@needs_native
def test_quality_denoiser_with_albedo_is_the_same_on_both_demodulation_paths(monkeypatch):
    # The denoiser's default ("auto") demodulates in C++; with the kernels' dispatch switched off it takes
    # the torch ops: the same output bit for bit, frame after frame.
    import torch_ssgi.albedo as mod

    g = torch.Generator().manual_seed(5)
    x = torch.rand(1, 3, 24, 31, generator=g)
    albedo = torch.rand(1, 3, 24, 31, generator=g)
    albedo[:, :, :3, :4] = 0.0  # below eps: not divided out
    d = 1 + torch.rand(1, 1, 24, 31, generator=g)
    n = torch.zeros(1, 3, 24, 31)
    n[:, 2] = 1
    motion = torch.zeros(1, 2, 24, 31)
    native, plain = SSGIDenoiser(preset="quality"), SSGIDenoiser(preset="quality")
    with torch.no_grad():
        a = [native(x.roll(k, 3), d, n, motion, albedo=albedo) for k in range(3)]
        monkeypatch.setattr(mod, "_native", lambda *args: False)
        b = [plain(x.roll(k, 3), d, n, motion, albedo=albedo) for k in range(3)]
    for u, v in zip(a, b, strict=True):
        assert torch.equal(u, v)


@needs_native
def test_the_torch_path_makes_the_factor_once_and_the_kernel_none():
    from torch_ssgi.albedo import demodulate_with_factor

    x, albedo = _frames(seed=4)
    with torch.no_grad():
        sig_n, f_n = demodulate_with_factor(x, albedo, "native")
        sig_t, f_t = demodulate_with_factor(x, albedo, "torch")
        assert f_n is None and torch.equal(f_t, albedo_factor(albedo))
        _same(sig_n, sig_t)
        out = sig_t.clone()
        remodulate(out, albedo, "torch", inplace=True, factor=f_t)
        _same(out, sig_t * albedo_factor(albedo))
