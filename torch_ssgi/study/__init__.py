"""The accuracy-vs-time study: what each setting costs in time and memory, and what it buys.

Run it with ``torch-ssgi bench [--quick] [--out DIR]`` or ``python benchmarks/accuracy_vs_time.py``. It sweeps
the knobs of the blur (kernel size, strategy, dtype, backend, repeated passes) and of temporal accumulation
(mode, blend factor), and for each setting measures, on the same inputs and in the same run:

* time: median of >= 5 runs after a warm-up, at 512x512 and 1920x1080 (``torch.compile`` time separately);
* peak extra memory: torch CPU allocations during one call (benchmarks' ``peak_extra_bytes``);
* error against a float64 run of the exact formula on the same inputs (max abs, relative L2);
* quality against the ground truth of the built-in scenes: PSNR, SSIM (``kornia.metrics``, on the display
  transform of :mod:`torch_ssgi.scenes.metrics`) and temporal flicker;
* floors: bytes moved per pixel over this machine's measured copy bandwidth, and operations per pixel over
  its measured matmul throughput; each timing is also printed as a multiple of both floors.

Peers run beside them: ``kornia.filters.joint_bilateral_blur`` (guided by depth and normal) and OpenCV's
``cv2.ximgproc.jointBilateralFilter`` (guided by depth; skipped with a note if ``cv2.ximgproc`` is missing).
Scaling: time against pixel count (256x256 to 3840x2160, fitted ``t = a + b * pixels``) and kernel size.

The modules, one job each: :mod:`.options` (what a run measures), :mod:`.inputs` (synthetic inputs),
:mod:`.measure` (timing, errors, floors), :mod:`.blur` and :mod:`.temporal` (the settings and their timed
runs), :mod:`.denoisers` (whole ``SSGIDenoiser`` presets and Open Image Denoise, timed beside kornia),
:mod:`.quality` (the scenes, simulated and rendered, and PSNR / SSIM / flicker on them), :mod:`.scaling`
(size and kernel fits), :mod:`.pareto` (fronts, time per frame), :mod:`.findings` (statements computed
from the rows), :mod:`.report` (markdown), :mod:`.plots` (PNGs) and :mod:`.run` (:func:`run_study`,
:func:`render`). The timing and machine helpers are :mod:`torch_ssgi.benchtools`, shared
with ``benchmarks/``. Outputs: ``accuracy_vs_time.md`` (tables), ``accuracy_vs_time.json`` (every row) and
three PNG plots (matplotlib, Agg) in the output folder; ``--quick`` writes ``*_quick.*`` names so that it
never overwrites the committed full-run figures.
"""

from __future__ import annotations

from .blur import BUILT_STRATEGIES, BlurCase, blur_cases, blur_ops_per_pixel, run_blur
from .denoisers import DenoiserCase, denoiser_cases, run_denoisers
from .findings import findings
from .inputs import gbuffer
from .measure import measure_floors
from .options import (
    DTYPES,
    PEER_FAR_DEPTH,
    SIGMA_DEPTH,
    SIGMA_NORMAL,
    SIGMA_SPATIAL,
    TEMPORAL_MODES,
    StudyOptions,
    default_out_dir,
    full_options,
    quick_options,
    smoke_options,
)
from .pareto import frame_times, pareto, psnr_front, quality_rows
from .plots import write_plots
from .quality import load_scenes, run_quality
from .report import write_markdown
from .run import RECOMPILE_LIMIT, render, run_study
from .scaling import run_scaling, scaling_fits
from .temporal import TemporalCase, run_temporal, temporal_cases

__all__ = [
    "BUILT_STRATEGIES",
    "DTYPES",
    "PEER_FAR_DEPTH",
    "RECOMPILE_LIMIT",
    "SIGMA_DEPTH",
    "SIGMA_NORMAL",
    "SIGMA_SPATIAL",
    "TEMPORAL_MODES",
    "BlurCase",
    "DenoiserCase",
    "StudyOptions",
    "TemporalCase",
    "blur_cases",
    "blur_ops_per_pixel",
    "default_out_dir",
    "denoiser_cases",
    "findings",
    "frame_times",
    "full_options",
    "gbuffer",
    "load_scenes",
    "measure_floors",
    "pareto",
    "psnr_front",
    "quality_rows",
    "quick_options",
    "render",
    "run_blur",
    "run_denoisers",
    "run_quality",
    "run_scaling",
    "run_study",
    "run_temporal",
    "scaling_fits",
    "smoke_options",
    "temporal_cases",
    "write_markdown",
    "write_plots",
]
