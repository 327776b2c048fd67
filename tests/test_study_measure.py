"""torch_ssgi.study.measure: errors against a reference, floor columns and finished rows."""

from __future__ import annotations

import math

import pytest
import torch

from torch_ssgi.study.measure import errors, finish_row, floor_cols


def test_errors_max_abs_and_relative_l2():
    ref = torch.tensor([3.0, 4.0], dtype=torch.float64)
    max_abs, rel = errors(ref + torch.tensor([0.0, 0.5], dtype=torch.float64), ref)
    assert max_abs == pytest.approx(0.5) and rel == pytest.approx(0.1)
    assert errors(ref, None) == (None, None)
    nan_max, nan_rel = errors(torch.tensor([math.nan, 4.0], dtype=torch.float64), ref)
    assert nan_max == math.inf and nan_rel == math.inf  # a NaN is the worst error, never hidden


class _Case:
    name = "case"

    def bytes_per_pixel(self):
        return 40

    def ops_per_pixel(self):
        return 100


def test_floor_columns_are_multiples_of_the_floors():
    row = {"median_ms": 8.0}
    floor_cols(row, {"bandwidth_gbs": 40.0, "gflops": 100.0}, 1_000_000, 40, 100)
    assert row["mem_floor_ms"] == pytest.approx(1.0) and row["x_mem_floor"] == pytest.approx(8.0)
    assert row["compute_floor_ms"] == pytest.approx(1.0) and row["x_compute_floor"] == pytest.approx(8.0)


def test_finish_row_with_and_without_floors():
    floors = {"bandwidth_gbs": 40.0, "gflops": 100.0}
    row = finish_row({"median_ms": 2.0}, "blur", _Case(), 1000, 1000, floors, kernel=5)
    assert (row["config"], row["size"], row["pixels"], row["kernel"]) == ("case", "1000x1000", 10**6, 5)
    assert row["x_mem_floor"] == pytest.approx(2.0)
    plain = finish_row({"median_ms": 2.0}, "denoiser", _Case(), 10, 20, None)
    assert "x_mem_floor" not in plain and plain["size"] == "20x10"
