"""The C++ firefly clamp (strategy="native") against the torch path: the hard cases, batches, window sizes,
channel counts, dtypes, threads, autograd and the custom op's registration."""

from __future__ import annotations

import math

import pytest
import torch
from conftest import needs_native, num_threads

from torch_ssgi import SSGIDenoiser
from torch_ssgi.firefly import FireflyClamp, firefly_clamp

pytestmark = needs_native


def _hard(B=2, C=3, H=37, W=53, seed=0):
    """A heavy-tailed frame (some pixels stand out) with every hard case: NaN and inf radiance, inf depth,
    NaN normals (no geometry), a bright sky pixel, 3e38 (its square overflows)."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(B, C, H, W, generator=g) ** 4 * 10
    x[0, :, 5, 5] = 500.0
    x[-1, 0, 3, 4] = math.nan
    x[0, C - 1, 10, 10] = math.inf
    x[-1, :, 20, 30] = 3e38
    d = 1 + torch.rand(B, 1, H, W, generator=g)
    d[0, 0, 20, 20] = math.inf
    n = torch.nn.functional.normalize(torch.rand(B, 3, H, W, generator=g) + 0.2, dim=1)
    n[-1, :, 0, :3] = math.nan
    x[-1, :, 0, 1] = 1e4  # sky (its normal is NaN): never clamped
    return x, d, n


def _agree(a, b, x):
    """Native a against torch b: NaN and inf where they are, pixels left alone by both bitwise the input's,
    the clamped ones within float32 rounding (torch's CPU sqrt is within an ulp, not correctly rounded)."""
    assert a.shape == b.shape and a.dtype == b.dtype
    assert torch.equal(a.isnan(), b.isnan()) and torch.equal(a.isinf(), b.isinf())
    kept = (b == x) | (b.isnan() & x.isnan())
    assert torch.equal(torch.where(kept, a, 0).nan_to_num(7.0), torch.where(kept, x, 0).nan_to_num(7.0))
    fin = a.isfinite()
    torch.testing.assert_close(a[fin], b[fin], rtol=2e-6, atol=1e-6)


@pytest.mark.parametrize("C", [1, 2, 3, 4])
@pytest.mark.parametrize("kernel_size", [3, 5, 7])
def test_native_equals_torch_on_the_hard_cases(C, kernel_size):
    x, d, n = _hard(C=C, seed=C * 10 + kernel_size)
    a = firefly_clamp(x, d, n, kernel_size=kernel_size, strategy="native")
    b = firefly_clamp(x, d, n, kernel_size=kernel_size, strategy="torch")
    assert not torch.equal(b.nan_to_num(7.0), x.nan_to_num(7.0))  # something was clamped
    _agree(a, b, x)


@pytest.mark.parametrize("shape", [(1, 3, 1, 1), (1, 3, 2, 9), (3, 3, 17, 4), (1, 3, 64, 96)])
def test_odd_sizes_and_batches(shape):
    g = torch.Generator().manual_seed(1)
    x = torch.rand(*shape, generator=g) ** 6 * 50
    d = torch.ones(shape[0], 1, *shape[2:])
    n = torch.zeros(shape[0], 3, *shape[2:])
    n[:, 2] = 1
    _agree(firefly_clamp(x, d, n, strategy="native"), firefly_clamp(x, d, n, strategy="torch"), x)
    if shape[0] > 1:  # a batch gives each image's own result
        one = torch.cat([firefly_clamp(x[i : i + 1], d[i : i + 1], n[i : i + 1]) for i in range(shape[0])])
        assert torch.equal(firefly_clamp(x, d, n, strategy="native"), one)


def test_one_and_two_threads_give_the_same_bits():
    x, d, n = _hard(B=3, H=41, W=33)
    with num_threads(1):
        one = firefly_clamp(x, d, n, strategy="native")
    with num_threads(2):
        two = firefly_clamp(x, d, n, strategy="native")
    assert torch.equal(one.nan_to_num(7.0), two.nan_to_num(7.0))


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_half_precision_is_computed_in_float32(dtype):
    x, d, n = (t.to(dtype) for t in _hard(seed=3))
    a = firefly_clamp(x, d, n, strategy="native")
    b = firefly_clamp(x, d, n, strategy="torch")
    assert a.dtype == dtype
    fin = a.isfinite() & b.isfinite()
    torch.testing.assert_close(a[fin].float(), b[fin].float(), rtol=1e-2, atol=1e-3)  # one rounding to dtype


def test_unsupported_calls_name_the_argument():
    x, d, n = _hard(B=1)
    with pytest.raises(ValueError, match="radiance: strategy='native' computes in float32, got float64"):
        firefly_clamp(x.double(), d.double(), n.double(), strategy="native")
    with pytest.raises(ValueError, match="kernel_size: strategy='native' takes windows up to 15, got 17"):
        firefly_clamp(x, d, n, kernel_size=17, strategy="native")
    with pytest.raises(ValueError, match="strategy: expected one of"):
        firefly_clamp(x, d, n, strategy="fused")
    m = FireflyClamp(kernel_size=17)  # "auto" takes the torch path where the kernel does not apply
    m(x, d, n)
    assert m.last_path == "torch"
    m = FireflyClamp()
    m(x.double(), d.double(), n.double())
    assert m.last_path == "torch"
    m(x, d, n)
    assert m.last_path == "native"


def test_gradients_flow_through_the_torch_path():
    x, d, n = _hard(B=1, H=24, W=33, seed=4)
    x = x.nan_to_num(nan=1.0, posinf=1.0).clamp_max(100.0)
    m = FireflyClamp()
    xg = x.clone().requires_grad_()
    m(xg, d, n).square().sum().backward()
    assert m.last_path == "torch"  # "auto" with a gradient
    xn = x.clone().requires_grad_()
    firefly_clamp(xn, d, n, strategy="native").square().sum().backward()  # the op's backward
    torch.testing.assert_close(xn.grad, xg.grad, rtol=1e-5, atol=1e-6)


@pytest.mark.filterwarnings("ignore:`torch.jit.script_method` is deprecated:DeprecationWarning")  # opcheck's
def test_custom_op_passes_opcheck():
    from torch_ssgi.native.firefly_op import firefly_native

    x, d, n = _hard(B=1, H=24, W=33, seed=5)
    x = x.nan_to_num(nan=1.0, posinf=1.0).clamp_max(100.0)
    torch.library.opcheck(firefly_native, (x, d, n, 3.0, 5))


def test_denoiser_with_the_firefly_clamp_runs_it_natively():
    x, d, n = _hard(B=1, H=24, W=33, seed=6)
    model = SSGIDenoiser(preset="quality", firefly=True)
    with torch.no_grad():
        out = model(x, d, n)
    assert model.firefly.last_path == "native" and out.shape == x.shape
    assert SSGIDenoiser(preset="quality", firefly=True, strategy="fused").firefly.strategy == "torch"
