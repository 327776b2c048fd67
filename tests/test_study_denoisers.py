"""torch_ssgi.study.denoisers: the whole-denoiser points (SSGIDenoiser presets, Open Image Denoise)."""

from __future__ import annotations

import dataclasses
import os

import pytest
import torch

from torch_ssgi import SSGIDenoiser
from torch_ssgi.study import denoiser_cases, full_options, run_denoisers, smoke_options
from torch_ssgi.study.denoisers import PEER, frame_inputs, have_oidn, timed_here


def needs_oidn():
    if not have_oidn():
        if os.environ.get("CI") == "true":
            pytest.fail("CI=true but pyoidn is missing (the test extra installs it)")
        pytest.skip("needs pyoidn (the bench extra)")


def test_cases_cover_the_defaults_and_every_oidn_setting():
    names = [c.name for c in denoiser_cases(full_options(), True)]
    assert names[:4] == [
        "SSGIDenoiser() spatial",
        "SSGIDenoiser() + motion",
        'SSGIDenoiser(preset="quality") spatial',
        'SSGIDenoiser(preset="quality") + motion',
    ]
    oidn = [n for n in names if n.startswith("OIDN")]
    assert len(oidn) == 6 and "OIDN balanced + albedo, normal" in oidn
    assert not any(n.startswith("OIDN") for n in (c.name for c in denoiser_cases(full_options(), False)))


def test_oidn_is_timed_everywhere_only_at_its_sizes():
    opts = full_options()
    cases = {c.name: c for c in denoiser_cases(opts, True)}
    assert all(timed_here(opts, c, 512, 512) for c in cases.values())
    at_1080 = {n for n, c in cases.items() if timed_here(opts, c, 1080, 1920)}
    assert at_1080 == {n for n in cases if not n.startswith("OIDN")} | {
        "OIDN fast + albedo, normal",
        "OIDN high + albedo, normal",
    }


@pytest.mark.parametrize("preset", ["seed", "quality"])
def test_ssgi_case_is_the_denoiser_with_its_defaults(preset):
    x, d, n, motion, albedo = frame_inputs(12, 17)
    case = next(c for c in denoiser_cases(smoke_options(), False) if c.preset == preset and c.motion)
    run = case.make()
    ref = SSGIDenoiser(preset=preset)
    kw = {"albedo": albedo} if preset == "quality" else {}
    with torch.no_grad():
        for _ in range(2):  # the second frame reads the history
            out, want = run(x, d, n, motion, albedo), ref(x, d, n, motion, **kw)
    torch.testing.assert_close(out, want)
    assert ref.blur.strategy == "auto"


def test_oidn_case_reads_the_aux_only_when_asked():
    needs_oidn()
    from torch_ssgi.peers import oidn_denoise

    x, d, n, motion, albedo = frame_inputs(16, 20)
    n = torch.nn.functional.normalize(n, dim=1)
    cases = {c.name: c for c in denoiser_cases(smoke_options(), True)}
    plain = cases["OIDN fast"].make()(x, d, n, motion, albedo)
    aux = cases["OIDN fast + albedo, normal"].make()(x, d, n, motion, albedo)
    torch.testing.assert_close(plain, oidn_denoise(x, quality="fast"))
    torch.testing.assert_close(aux, oidn_denoise(x, albedo, n, quality="fast"))


def test_run_times_every_case_beside_the_peer():
    opts = dataclasses.replace(smoke_options(), sizes=((10, 14),), oidn_sizes=((10, 14),))
    cases = denoiser_cases(opts, have_oidn())
    rows = run_denoisers(opts, cases)
    assert [r["config"] for r in rows] == [c.name for c in cases]
    for r in rows:
        assert r["size"] == "14x10" and r["min_ms"] <= r["median_ms"] <= r["max_ms"]
        assert r["x_peer"] > 0 and r["rounds"] == 1
    assert PEER.startswith("kornia")
