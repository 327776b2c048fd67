"""The quality preset on small real renders: 2-spp path-traced noise (per channel, heavy-tailed, sub-pixel
light coverage), not the simulator's model of it."""

from __future__ import annotations

import kornia
import pytest
import torch
from render_support import quiet_render, tiny

from torch_ssgi import SSGIDenoiser
from torch_ssgi.scenes.metrics import display, exposure_for


def _psnr(out, f):
    e = exposure_for(f.clean, f.geometry)
    return float(kornia.metrics.psnr(display(out, e), display(f.clean, e), 1.0))


def _frame(name):
    return quiet_render(tiny(name, 128, 96), spp=2, reference_spp=512)[0]


@pytest.mark.parametrize("name", ["emitter", "textured"])
def test_quality_preset_beats_the_seed_blur_on_a_real_render(mitsuba, name):
    f = _frame(name)
    with torch.no_grad():
        seed = SSGIDenoiser(enable_temporal=False)(f.noisy, f.depth, f.normal)
        quality = SSGIDenoiser(preset="quality", enable_temporal=False)
        out = quality(f.noisy, f.depth, f.normal, albedo=f.albedo)
    assert torch.isfinite(out).all()
    assert _psnr(out, f) > _psnr(seed, f) + 2.0


def test_albedo_demodulation_pays_on_a_textured_render(mitsuba):
    f = _frame("textured")
    quality = SSGIDenoiser(preset="quality", enable_temporal=False)
    with torch.no_grad():
        with_albedo = _psnr(quality(f.noisy, f.depth, f.normal, albedo=f.albedo), f)
        without = _psnr(quality(f.noisy, f.depth, f.normal), f)
    assert with_albedo > without + 0.5
