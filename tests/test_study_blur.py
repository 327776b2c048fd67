"""torch_ssgi.study.blur: the settings a run builds, their operation counts and their float64 references."""

from __future__ import annotations

import torch

from torch_ssgi import bilateral_blur
from torch_ssgi.study import BlurCase, blur_cases, blur_ops_per_pixel, full_options, gbuffer, smoke_options


def test_cases_include_the_default_strategy_and_the_peers():
    names = [c.name for c in blur_cases(full_options(), have_wgpu=False, have_cv2=False)]
    assert {"auto k3", "auto k5", "auto k9", "native k5", "fused k5", "kornia joint_bilateral k5"} <= set(
        names
    )
    assert not any(n.startswith(("wgpu", "opencv")) for n in names)
    assert any(n.startswith("atrous k3 steps 1,2,4,8 svgf") for n in names)


def test_operation_count_grows_with_the_kernel():
    counts = [blur_ops_per_pixel(k) for k in (3, 5, 7, 9)]
    assert counts == sorted(counts) and counts[0] > 9
    case = BlurCase("fused k5 x2 passes", "passes", kernel=5, passes=2)
    assert case.ops_per_pixel() == 2 * blur_ops_per_pixel(5) and case.bytes_per_pixel() == 2 * 40


def test_auto_case_runs_the_default_and_matches_its_float64_reference():
    x, d, n = gbuffer(13, 19)
    case = next(c for c in blur_cases(smoke_options(), False, False) if c.name == "auto k5")
    assert case.builds  # its first call builds or loads the native kernel
    with torch.no_grad():
        out = case.call(case.prepare(x, d, n))
        torch.testing.assert_close(out, bilateral_blur(x, d, n))
        ref = case.reference(x, d, n)
    assert ref.dtype == torch.float64
    torch.testing.assert_close(out.double(), ref, rtol=1e-5, atol=1e-5)
