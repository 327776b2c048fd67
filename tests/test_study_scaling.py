"""torch_ssgi.study.scaling: the fits recover known lines and exponents; the kernel fit reads the rows."""

from __future__ import annotations

import pytest

from torch_ssgi.study import scaling_fits
from torch_ssgi.study.scaling import linear_fit


def test_linear_fit_recovers_a_line_and_its_exponent():
    xs = [1e4, 1e5, 1e6, 4e6]
    fit = linear_fit(xs, [2.0 + 3e-5 * x for x in xs])
    assert fit["intercept"] == pytest.approx(2.0) and fit["slope"] == pytest.approx(3e-5)
    assert fit["r2"] == pytest.approx(1.0)
    assert linear_fit(xs, [5e-6 * x**1.5 for x in xs])["loglog_exponent"] == pytest.approx(1.5)


def test_scaling_fits_per_case_and_per_kernel():
    scaling = [{"config": "native", "pixels": p, "median_ms": 1e-5 * p} for p in (1e4, 1e5, 1e6)]
    blur = [
        {
            "backend": "torch",
            "strategy": "auto",
            "kernel": k,
            "median_ms": 1.0 + 0.5 * k * k,
            "pixels": 100,
            "passes": 1,
            "dtype": "float32",
        }
        for k in (3, 5, 7)
    ]
    fits = scaling_fits(scaling, blur)
    assert fits["pixels"]["native"]["loglog_exponent"] == pytest.approx(1.0)
    assert fits["kernel"]["auto"]["slope"] == pytest.approx(0.5)
    assert fits["kernel"]["auto"]["points"] == [(3, 5.5), (5, 13.5), (7, 25.5)]
