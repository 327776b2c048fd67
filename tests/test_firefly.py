"""Tests for torch_ssgi.firefly: clamping luminance to neighbours' mean + k std."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
from conftest import NATIVE, make_gbuffer

from torch_ssgi.firefly import FireflyClamp, firefly_clamp
from torch_ssgi.scenes import builtin_scene, simulate
from torch_ssgi.variance import luminance

#: The paths every behaviour test runs (the C++ kernel where a compiler exists).
STRATEGIES = ["torch", NATIVE]


def _flat(H=9, W=9, value=1.0):
    x = torch.full((1, 3, H, W), value)
    d, n = torch.ones(1, 1, H, W), torch.zeros(1, 3, H, W)
    n[:, 2] = 1
    return x, d, n


def _reference(x, d, n, k_sigma=3.0, kernel_size=5):
    """Float64 loop over pixels of the docstring's rule."""
    x, d, n = (t.double() for t in (x, d, n))
    B, C, H, W = x.shape
    r = kernel_size // 2
    out = x.clone()
    lum = luminance(torch.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0))
    valid = torch.isfinite(x).all(1) & torch.isfinite(d).all(1) & torch.isfinite(n).all(1)
    for b in range(B):
        for y in range(H):
            for xx in range(W):
                if not valid[b, y, xx]:
                    continue
                vals = []
                for dy in range(-r, r + 1):
                    for dx in range(-r, r + 1):
                        if dy == dx == 0:
                            continue
                        qy, qx = min(max(y + dy, 0), H - 1), min(max(xx + dx, 0), W - 1)
                        if valid[b, qy, qx]:
                            vals.append(lum[b, 0, qy, qx].item())
                if len(vals) < 3:
                    continue
                mu = sum(vals) / len(vals)
                sd = math.sqrt(max(sum(v * v for v in vals) / len(vals) - mu * mu, 0.0))
                t, lp = mu + k_sigma * sd, lum[b, 0, y, xx].item()
                if lp > t and lp > 0:
                    out[b, :, y, xx] *= max(t, 0.0) / lp
    return out


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_single_firefly_is_removed_and_nothing_else_changes(strategy):
    x, d, n = _flat()
    x[:, :, 4, 4] = 100.0
    out = firefly_clamp(x, d, n, strategy=strategy)
    assert torch.equal(out, torch.ones_like(x))


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_colour_is_kept(strategy):
    x, d, n = _flat()
    x[:, :, 4, 4] = torch.tensor([50.0, 20.0, 10.0]).view(1, 3)
    out = firefly_clamp(x, d, n, strategy=strategy)[0, :, 4, 4]
    assert out[0] / out[2] == pytest.approx(5.0)


@pytest.mark.parametrize("k_sigma", [1.0, 3.0])
def test_matches_float64_reference(k_sigma):
    x, d, n = make_gbuffer(1, 3, 8, 9, seed=4)
    x = x**4 * 3  # heavy tail: some pixels stand out
    d[:, :, 0, 0:3] = math.inf
    x[:, 1, 5, 5] = math.nan
    out = firefly_clamp(x.double(), d.double(), n.double(), k_sigma=k_sigma)
    ref = _reference(x, d, n, k_sigma)
    assert not torch.equal(ref, x.double())  # something was clamped
    torch.testing.assert_close(out, ref, rtol=1e-10, atol=1e-12, equal_nan=True)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_noise_free_scenes_are_barely_touched(strategy):
    # The bound: on every built-in scene's noise-free frame, < 0.5% of pixels change, and the display-space
    # PSNR of the clamped frame against the clean one stays above 45 dB.
    import kornia

    from torch_ssgi.scenes.metrics import display, exposure_for

    for name in ("cornell", "hard-cases", "moving-camera"):
        scene = builtin_scene(name)
        scene = dataclasses.replace(scene, frames=1, width=128, height=96)
        f = simulate(scene)[0]
        out = firefly_clamp(f.clean, f.depth, f.normal, strategy=strategy)
        changed = (out != f.clean).any(1).float().mean().item()
        e = exposure_for(f.clean, f.geometry)
        psnr = float(kornia.metrics.psnr(display(out, e), display(f.clean, e), 1.0))
        assert changed < 0.005 and psnr > 45.0, (name, changed, psnr)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_hard_cases_pass_through(strategy):
    x, d, n = _flat(8, 8)
    x[:, 0, 2, 2] = math.nan
    x[:, :, 5, 5] = math.inf
    d[:, :, 0, :] = math.inf
    x[:, :, 0, 3] = 1e4  # a bright sky pixel: no geometry, never clamped
    for dtype in (torch.float32, torch.float16, torch.bfloat16):
        out = firefly_clamp(x.to(dtype), d.to(dtype), n.to(dtype), strategy=strategy)
        assert out.dtype == dtype
        assert torch.isnan(out[:, 0, 2, 2]).all() and torch.isinf(out[:, :, 5, 5]).all()
        assert out[0, 0, 0, 3].item() == 1e4 or dtype != torch.float32


def test_bad_input():
    x, d, n = _flat()
    with pytest.raises(ValueError, match="k_sigma: expected a number > 0, got 0.0"):
        firefly_clamp(x, d, n, k_sigma=0.0)
    with pytest.raises(ValueError, match="kernel_size: expected an odd int >= 3"):
        FireflyClamp(kernel_size=1)
    with pytest.raises(ValueError, match="kernel_size: expected an odd int >= 1, got 4"):
        firefly_clamp(x, d, n, kernel_size=4)
    with pytest.raises(ValueError, match="depth: expected shape"):
        firefly_clamp(x, n, n)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_module_non_contiguous_gradcheck(strategy):
    x, d, n = make_gbuffer(2, 3, 9, 11)
    x = x**4 * 3
    xt = x.transpose(2, 3).contiguous().transpose(2, 3)
    f = firefly_clamp(x, d, n, strategy=strategy)
    torch.testing.assert_close(firefly_clamp(xt, d, n, strategy=strategy), f, rtol=0, atol=0)
    module = FireflyClamp(2.0, 3, strategy=strategy)
    torch.testing.assert_close(
        module(x, d, n), firefly_clamp(x, d, n, k_sigma=2.0, kernel_size=3, strategy=strategy), rtol=0, atol=0
    )
    assert module.last_path == strategy and f"strategy={strategy!r}" in repr(module)
    xs, ds, ns = (t.double() for t in make_gbuffer(1, 3, 5, 6, seed=1))
    xs = (xs**4 * 3).requires_grad_()
    assert torch.autograd.gradcheck(
        lambda a: firefly_clamp(a, ds, ns, k_sigma=1.0), (xs,), eps=1e-6, atol=1e-5
    )


@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("valid", [2, 3])
def test_too_few_neighbours_leave_the_pixel_alone(strategy, valid):
    # A firefly whose 3x3 window keeps `valid` of its 8 neighbours (the others have no geometry): clamped
    # from MIN_NEIGHBOURS = 3 on.
    x, d, n = _flat()
    x[:, :, 4, 4] = 100.0
    x[:, :, 3, 3] = 2.0  # the neighbours differ, so sd > 0
    ring = [(3, 3), (3, 4), (3, 5), (4, 3), (4, 5), (5, 3), (5, 4), (5, 5)]
    for yy, xx in ring[valid:]:
        d[:, :, yy, xx] = math.inf
    out = firefly_clamp(x, d, n, kernel_size=3, strategy=strategy)
    assert (out[0, 0, 4, 4].item() < 100.0) == (valid >= 3)
