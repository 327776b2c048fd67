"""Shared fixtures: devices, dtypes and random G-buffers with depth and normal edges."""

from __future__ import annotations

import contextlib

import pytest
import torch

DEVICES = [
    "cpu",
    pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA")),
]


@pytest.fixture(params=DEVICES)
def device(request) -> torch.device:
    return torch.device(request.param)


def make_gbuffer(
    B: int = 2, C: int = 3, H: int = 17, W: int = 33, *, dtype=torch.float32, device="cpu", seed: int = 0
):
    """Random radiance with a depth step and a normal crease, so every weight term matters.

    Depth: a plane with a step of 0.5 at x = W // 2 plus jitter of ~0.02 (so sigma_depth = 0.1 matters).
    Normals: two halves facing different ways (cos ~ 0.8) with per-pixel jitter, not normalised.
    """
    g = torch.Generator().manual_seed(seed)
    radiance = torch.rand(B, C, H, W, generator=g) * 2.0
    xs = torch.arange(W).view(1, 1, 1, W).expand(B, 1, H, W)
    depth = 1.0 + 0.5 * (xs >= W // 2).float() + 0.02 * torch.rand(B, 1, H, W, generator=g)
    ys = torch.arange(H).view(1, 1, H, 1).expand(B, 1, H, W)
    normal = torch.zeros(B, 3, H, W)
    normal[:, 2] = 1.0
    normal[:, 0] = torch.where(ys >= H // 2, 0.75, 0.0)[:, 0]
    normal = normal + 0.1 * torch.randn(B, 3, H, W, generator=g)
    normal = normal * (0.5 + torch.rand(B, 1, H, W, generator=g))  # un-normalised lengths
    return tuple(t.to(dtype=dtype, device=device) for t in (radiance, depth, normal))


def tiny_weight_sum_gbuffer():
    """A 5x5 frame whose centre pixel is NaN on a steep depth ramp (depth = 0, 1, ..., 24, row-major).

    With ``sigma_depth=0.02`` and 3x3 taps the centre's weight sum comes only from neighbours whose depth
    term is ~1e-22: above float32's smallest normal (so the filtered value is kept), while its square
    underflows to 0 (the case of the a-trous variance propagation ``vacc / den / den``).
    """
    g = torch.Generator().manual_seed(4)
    x = torch.rand(1, 3, 5, 5, generator=g)
    x[0, :, 2, 2] = float("nan")
    d = torch.arange(25.0).view(1, 1, 5, 5)
    n = torch.zeros(1, 3, 5, 5)
    n[:, 2] = 1
    return x, d, n


@pytest.fixture
def gbuffer():
    return make_gbuffer()


@contextlib.contextmanager
def num_threads(n: int):
    """torch.set_num_threads(n) inside the block, the previous count restored after it."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


# ---- the native kernel (strategy="native") needs a C++ compiler ----

NATIVE_SKIP_HELP = "strategy='native' needs a C++ compiler: install one (`apt-get install g++`) or set CXX"


def _skip_native() -> bool:
    """No compiler on this machine, and not under CI=true (where the native tests must run, so they fail)."""
    import os

    from torch_ssgi.native.build import find_compiler

    return find_compiler() is None and os.environ.get("CI") != "true"


#: Marks a test (or a parameter) that runs the native kernel.
needs_native = pytest.mark.skipif(_skip_native(), reason=NATIVE_SKIP_HELP)
NATIVE = pytest.param("native", marks=needs_native)


# ---- wgpu fixtures (namespaced wgpu_*; wgpu is imported only when one is used) ----

WGPU_SKIP_HELP = (
    "no wgpu adapter: install a software Vulkan adapter with `apt-get install mesa-vulkan-drivers`"
)


@pytest.fixture(scope="session")
def wgpu_device():
    """The shared wgpu device. Skips when no adapter exists, except under CI=true, where it fails."""
    import os

    pytest.importorskip("wgpu", reason="needs the wgpu extra: pip install 'torch-ssgi[wgpu]'")
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    from torch_ssgi.wgpu import get_device, has_adapter

    if not has_adapter():
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but {WGPU_SKIP_HELP}")
        pytest.skip(WGPU_SKIP_HELP)
    return get_device()


def _fp16_ulp(x):
    """Spacing of float16 at |x| (2^-24 in the subnormal range), as float64."""
    a = x.abs().double().clamp_min(2.0**-14)
    return torch.exp2(torch.floor(torch.log2(a)) - 10)


@pytest.fixture(scope="session")
def wgpu_assert_fp16_close():
    """``check(out, ref, ulps=1)``: ``out`` (wgpu) equals ``ref`` (torch) rounded to float16 within ``ulps``.

    The wgpu passes accumulate in float32 like the torch ops and store float16 with round-to-nearest-even
    (done in the shader, whatever the driver's conversion does). Two float32 results that differ by far
    less than half a float16 ulp (float32 rounding and exp/pow/inverseSqrt accuracy: ~1e-6 relative,
    against float16's 4.9e-4) round to the same float16 value or to neighbours: at most 1 ulp apart.
    ``ref`` is first clamped to +-65504, as the shaders clamp before every float16 store.
    """

    def check(out, ref, ulps=1):
        assert out.shape == ref.shape, (out.shape, ref.shape)
        assert torch.isfinite(out).all(), "wgpu output has non-finite values"
        r16 = ref.double().clamp(-65504, 65504).half().double()
        err = (out.double() - r16).abs() / _fp16_ulp(r16)
        worst = err.max().item()
        assert worst <= ulps, f"max error {worst:.2f} float16 ulp > {ulps} (flat index {int(err.argmax())})"
        return worst

    return check


# ---- Mitsuba 3 (the 'render' extra): tests/test_render_*.py ----


@pytest.fixture
def mitsuba():
    """Mitsuba with a usable variant. Skips without it, except under CI=true, where it fails."""
    from render_support import require_mitsuba

    require_mitsuba()
