"""torch_ssgi.study.pareto: fronts and the time per frame of each quality row, on hand-made rows."""

from __future__ import annotations

import pytest

from torch_ssgi.study import frame_times, pareto, psnr_front, quality_rows


def _blur(config, strategy, ms, pixels=100, size="10x10"):
    return {
        "config": config,
        "backend": "torch",
        "strategy": strategy,
        "passes": 1,
        "pixels": pixels,
        "size": size,
        "median_ms": ms,
        "dtype": "float32",
        "kernel": 5,
    }


def _q(config, scene, psnr):
    return {"config": config, "scene": scene, "psnr": psnr, "ssim": 0.5, "flicker": 0.01}


def results():
    return {
        "blur": [
            _blur("fused k5", "fused", 10.0),
            _blur("auto k5", "auto", 2.0),
            _blur("fused k5", "fused", 40.0, 400, "20x20"),
        ],
        "temporal": [{"config": "seed b0.1", "pixels": 100, "median_ms": 1.0}],
        "denoisers": [{"config": "OIDN fast", "pixels": 100, "size": "10x10", "median_ms": 50.0}],
        "quality": [
            _q("fused k5", "a", 30.0),
            _q("auto k5 -> seed b0.1", "a", 31.0),
            _q("OIDN fast", "a", 35.0),
            _q("noisy input", "a", 20.0),
        ],
    }


def test_pareto_keeps_only_the_undominated():
    pts = [(1.0, 0.5, "a"), (2.0, 0.6, "b"), (3.0, 0.1, "c"), (0.5, 0.9, "d")]
    assert [n for _, _, n in pareto(pts)] == ["d", "a", "c"]


def test_frame_times_add_blur_and_temporal_and_take_denoisers():
    r = results()
    times = frame_times(r, 100)
    assert times["auto k5 -> seed b0.1"] == pytest.approx(3.0)
    assert times["OIDN fast"] == 50.0 and times["fused k5"] == 10.0
    assert frame_times(r) == {"fused k5": 40.0}  # the largest size: nothing else timed there


def test_built_strategies_inherit_the_fused_quality():
    rows = {(r["config"], r["scene"]): r for r in quality_rows(results())}
    assert rows["auto k5", "a"]["psnr"] == 30.0 and rows["auto k5", "a"]["same_as"] == "fused k5"


def test_psnr_front_at_a_size():
    front = psnr_front(results(), "a", 100)
    assert [n for _, _, n in front] == ["auto k5", "auto k5 -> seed b0.1", "OIDN fast"]
    assert all(t1 < t2 and p1 < p2 for (t1, p1, _), (t2, p2, _) in zip(front, front[1:], strict=False))
