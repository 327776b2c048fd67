"""The finiteness helpers every pass's hard-case policy reads (torch_ssgi._finite)."""

from __future__ import annotations

import math

import pytest
import torch

from torch_ssgi._finite import finite_pixels, finite_weight, known_finite
from torch_ssgi.bilateral import _sum_of_squares


def _hard(C):
    t = torch.randn(2, C, 5, 7, generator=torch.Generator().manual_seed(C))
    t[0, 0, 1, 1] = math.nan
    t[0, C - 1, 2, 3] = math.inf
    t[1, C // 2, 4, 6] = -math.inf
    t[1, :, 0, 0] = 3e38  # finite, however large
    t[1, 0, 3, 3] = -0.0
    return t


@pytest.mark.parametrize("C", [1, 2, 3, 4])
def test_finite_pixels_is_every_channel_finite(C):
    t = _hard(C)
    want = torch.isfinite(t).all(dim=1, keepdim=True)
    assert torch.equal(finite_pixels(t), want)
    assert torch.equal(finite_weight(t), want.float())
    assert torch.equal(finite_pixels(t[:, :, :, ::2]), want[:, :, :, ::2])  # non-contiguous


@pytest.mark.parametrize("C", [1, 3])
def test_sum_of_squares_has_the_bits_of_the_reduction(C):
    t = _hard(C)
    want = (t * t).sum(dim=1, keepdim=True)
    got = _sum_of_squares(t)
    assert torch.equal(got.nan_to_num(-1.0), want.nan_to_num(-1.0))
    big = torch.randn(1, 3, 64, 96, generator=torch.Generator().manual_seed(7)) * 1e3
    assert torch.equal(_sum_of_squares(big), (big * big).sum(dim=1, keepdim=True))


def test_known_finite():
    x = torch.rand(1, 3, 4, 5)
    assert known_finite(x)
    for bad in (math.nan, math.inf, -math.inf):
        y = x.clone()
        y[0, 1, 2, 3] = bad
        assert not known_finite(y)
    assert not known_finite(torch.full((1, 1, 2, 2), 3e38))  # the sum overflows: unknown, not finite
    assert known_finite(torch.full((1, 3, 64, 64), 60000.0, dtype=torch.float16))  # summed in float32
    assert not known_finite(x.clone().requires_grad_())  # a recorded graph takes no data-dependent branch
    with torch.no_grad():
        assert known_finite(x.clone().requires_grad_())
    compiled = torch.compile(lambda t: t * 2 if known_finite(t) else t, fullgraph=True)
    assert torch.equal(compiled(x), x)  # under torch.compile: unknown (no graph break)
