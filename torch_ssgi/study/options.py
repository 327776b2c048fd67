"""What one run of the study measures: the options, the seed sigmas, the temporal modes, the dtypes."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from ..scenes import BUILTIN_SCENES

_CHECKOUT = Path(__file__).resolve().parents[2]
DTYPES = {"float32": torch.float32, "float16": torch.float16, "bfloat16": torch.bfloat16}
SIGMA_SPATIAL, SIGMA_DEPTH, SIGMA_NORMAL = 2.0, 0.1, 16.0
#: Temporal modes: None is the seed blend (no motion passed); dicts are the moving mode's options.
TEMPORAL_MODES: dict[str, dict | None] = {
    "seed": None,
    "reprojection": {"history_length": False, "clamp": False},
    "+ history length": {"history_length": True, "clamp": False},
    "+ clamping": {"history_length": True, "clamp": True},
}
#: Depth given to the peers where the G-buffer has none (sky: +inf / NaN): far, finite, so they get no weight.
PEER_FAR_DEPTH = 1e4


@dataclass
class StudyOptions:
    """What one run of the study measures. ``full_options()`` / ``quick_options()`` / ``smoke_options()``."""

    label: str = "full"
    sizes: tuple[tuple[int, int], ...] = ((512, 512), (1080, 1920))  # (H, W)
    kernels: tuple[int, ...] = (3, 5, 7, 9)
    strategies: tuple[str, ...] = ("auto", "fused", "unfold", "compiled", "native")  # "auto": the default
    compiled_kernels: tuple[int, ...] = (3, 5, 7, 9)
    dtypes: tuple[str, ...] = ("float16", "bfloat16")  # besides float32, at kernel 5
    dtype_strategies: tuple[str, ...] = ("fused", "unfold", "compiled", "native")
    passes: tuple[tuple[int, int], ...] = ((3, 2), (3, 3), (5, 2), (5, 3))  # (kernel, passes)
    # a-trous (torch_ssgi.atrous): (kernel, passes = steps 1, 2, 4 .., sigma_luminance or None = seed weights)
    atrous: tuple[tuple[int, int, float | None], ...] = (
        (3, 3, None),
        (5, 3, None),
        (5, 2, 4.0),
        (5, 3, 4.0),
        (3, 4, 6.0),  # the quality preset's passes, kernel, sigma_luminance (the whole preset: denoiser rows)
    )
    peer_kernels: tuple[int, ...] = (3, 5, 7, 9)
    wgpu: bool = True
    wgpu_kernels: tuple[int, ...] = (3, 5, 7, 9)
    temporal_modes: tuple[str, ...] = tuple(TEMPORAL_MODES)
    blends: tuple[float, ...] = (0.05, 0.1, 0.2)
    temporal_dtypes: tuple[str, ...] = ("float16", "bfloat16")  # full moving mode, blend 0.1
    temporal_frames: int = 3  # frames of the float64-vs-dtype error sequence
    scenes: tuple[str, ...] = tuple(BUILTIN_SCENES)
    scene_frames: int | None = None  # None: the scene's own
    scene_size: tuple[int, int] | None = None  # (W, H) override; None: the scene's own
    # settings without history (blur rows, spatial-only denoisers, OIDN) run on the first frames of each
    # scene only (None: all); the quality metrics are most of the quality section's time
    spatial_frames: int | None = 4
    # Mitsuba renders (torch_ssgi.render, cached) of these scenes' frame 0, beside the simulated ones; ()
    # or no renderer installed: the simulator's scenes only (with a note)
    real_scenes: tuple[str, ...] = ("emitter", "cornell", "hard-cases")
    real_spp: int = 2
    real_reference_spp: int = 4096
    # whole denoisers (torch_ssgi.study.denoisers): SSGIDenoiser presets, Open Image Denoise qualities
    denoiser_presets: tuple[str, ...] = ("seed", "quality")
    oidn_qualities: tuple[str, ...] = ("fast", "balanced", "high")
    oidn_sizes: tuple[tuple[int, int], ...] = ((512, 512),)  # (H, W): every OIDN setting timed here
    oidn_large_qualities: tuple[str, ...] = ("fast", "high")  # with albedo + normal, at the other sizes
    oidn_repeats: int = 2  # round-robin rounds at sizes above 1 Mpixel when OIDN runs there (seconds each)
    scaling_sizes: tuple[tuple[int, int], ...] = (
        (256, 256),
        (512, 512),
        (720, 1280),
        (1080, 1920),
        (1440, 2560),
        (2160, 3840),
    )
    scaling_cases: tuple[str, ...] = ("fused", "compiled", "native", "kornia", "temporal")
    repeats: int = 5  # timed runs per number at <= 1 Mpixel (>= 5 at larger sizes)
    large_repeats: int = 5
    warmup: int = 1
    memory: bool = True
    plots: bool = True
    floors_mib: int = 256  # size of the bandwidth measurement's buffer
    matmul_n: int = 2048  # size of the throughput measurement's square matmul


def full_options() -> StudyOptions:
    return StudyOptions()


def quick_options() -> StudyOptions:
    """A few-minute subset: 512x512 only, fewer kernels, float32 peers at kernel 5, 4 scene frames, the
    simulator's scenes only (no renders)."""
    return StudyOptions(
        label="quick",
        sizes=((512, 512),),
        kernels=(3, 5, 9),
        compiled_kernels=(5,),
        dtype_strategies=("fused",),
        passes=((5, 2),),
        atrous=((3, 3, None), (5, 2, 4.0), (3, 4, 6.0)),
        peer_kernels=(5,),
        wgpu_kernels=(5,),
        blends=(0.1,),
        temporal_dtypes=("float16",),
        scene_frames=4,
        real_scenes=(),
        scaling_sizes=((256, 256), (512, 512), (720, 1280), (1080, 1920)),
        scaling_cases=("fused", "temporal"),
        repeats=5,
        large_repeats=5,
        floors_mib=128,
    )


def smoke_options() -> StudyOptions:
    """The smallest configuration (tests): tiny images, one timed run, no torch.compile, no renders, OIDN
    "fast" only."""
    return StudyOptions(
        label="smoke",
        sizes=((40, 48),),
        kernels=(3, 5),
        strategies=("auto", "fused", "unfold", "native"),
        compiled_kernels=(),
        dtype_strategies=("fused",),
        passes=((3, 2),),
        atrous=((3, 3, None), (3, 2, 4.0)),
        peer_kernels=(5,),
        wgpu_kernels=(5,),
        blends=(0.1,),
        temporal_dtypes=("float16",),
        temporal_frames=2,
        scenes=("moving-camera", "hard-cases"),
        scene_frames=2,
        scene_size=(64, 48),
        real_scenes=(),
        oidn_qualities=("fast",),
        oidn_sizes=((40, 48),),
        scaling_sizes=((24, 32), (48, 64)),
        scaling_cases=("fused", "temporal"),
        repeats=1,
        large_repeats=1,
        warmup=0,
        floors_mib=8,
        matmul_n=256,
    )


def default_out_dir() -> Path:
    """``benchmarks/results`` of the source checkout when there is one, else ``./bench_out``."""
    results = _CHECKOUT / "benchmarks" / "results"
    return results if results.parent.is_dir() else Path("bench_out")
