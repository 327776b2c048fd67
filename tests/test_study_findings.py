"""torch_ssgi.study.findings: every statement follows the rows it reads (change a row, the line changes)."""

from __future__ import annotations

import copy

from torch_ssgi.study import findings
from torch_ssgi.study.findings import OIDN_BEST, QUALITY_SPATIAL, SEED_SPATIAL


def _blur(config, strategy, ms):
    return {
        "config": config,
        "backend": "torch",
        "strategy": strategy,
        "passes": 1,
        "pixels": 100,
        "size": "10x10",
        "median_ms": ms,
        "dtype": "float32",
        "kernel": 5,
        "rel_l2_err": 1e-7,
        "x_mem_floor": 3.0,
        "x_compute_floor": 2.0,
    }


def results(quality_db=33.0, oidn_db=35.0):
    scene = "emitter (render)"
    q = [(SEED_SPATIAL, 28.0), (QUALITY_SPATIAL, quality_db), (OIDN_BEST, oidn_db), ("noisy input", 20.0)]
    return {
        "blur": [_blur("fused k5", "fused", 10.0), _blur("auto k5", "auto", 2.0)],
        "temporal": [],
        "denoisers": [
            {"config": c, "pixels": 100, "size": "10x10", "median_ms": ms, "x_peer": ms / 5}
            for c, ms in ((SEED_SPATIAL, 2.0), (QUALITY_SPATIAL, 8.0), (OIDN_BEST, 400.0))
        ],
        "quality": [{"config": c, "scene": scene, "psnr": p, "ssim": 0.5, "flicker": None} for c, p in q],
    }


def test_statements_come_from_the_rows():
    lines = findings(results())
    text = "\n".join(lines)
    assert "fused k5 at 10x10: 10 ms, 5.00x the time of auto k5" in text
    assert (
        f"{QUALITY_SPATIAL} 33.00 dB vs {SEED_SPATIAL} 28.00 dB (+5.00 dB, 4.00x the time at 10x10)" in text
    )
    assert f"{OIDN_BEST} 35.00 dB vs {QUALITY_SPATIAL} 33.00 dB (+2.00 dB, 50.00x the time" in text
    assert "best mean PSNR 35.00 dB with " + OIDN_BEST in text
    assert f"rendered scenes (1): {QUALITY_SPATIAL} minus {OIDN_BEST}, mean -2.00 dB" in text
    # the fastest setting within 0.5 dB of the best: OIDN here; the quality preset once it is that close
    assert f"within 0.5 dB of the best at 10x10: {OIDN_BEST}" in text
    moved = "\n".join(findings(results(quality_db=34.8)))
    assert f"within 0.5 dB of the best at 10x10: {QUALITY_SPATIAL} (8 ms, 34.80 dB)" in moved
    assert "mean -0.20 dB" in moved


def test_missing_rows_leave_their_lines_out():
    r = copy.deepcopy(results())
    r["quality"] = [q for q in r["quality"] if q["config"] != OIDN_BEST]
    r["denoisers"] = [d for d in r["denoisers"] if d["config"] != OIDN_BEST]
    text = "\n".join(findings(r))
    assert OIDN_BEST not in text
    assert f"{QUALITY_SPATIAL} minus {SEED_SPATIAL}, mean +5.00 dB" in text
