"""The study's entry points: :func:`run_study` (measure, then write md/json/plots) and :func:`render`."""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

import torch

from ..benchtools import machine_header
from ..io.atomic import write_atomic
from .blur import blur_cases, run_blur
from .denoisers import denoiser_cases, have_oidn, run_denoisers
from .inputs import ximgproc
from .measure import measure_floors, say
from .options import StudyOptions, default_out_dir, full_options
from .plots import write_plots
from .quality import load_scenes, run_quality
from .report import write_markdown
from .scaling import run_scaling, scaling_fits
from .temporal import run_temporal, temporal_cases

#: Recompiles allowed per compiled function in this study (torch's default is 8).
RECOMPILE_LIMIT = 64


def _raise_recompile_limit(notes: list[str]) -> None:
    """The study compiles the blur for every (size, kernel, dtype): more than dynamo's default of 8
    variants per function, after which torch silently falls back to eager (seconds per 1080p call)."""
    try:
        import torch._dynamo.config as dynamo_config
    except ImportError:  # pragma: no cover
        return
    for name in ("recompile_limit", "cache_size_limit"):
        if getattr(dynamo_config, name, RECOMPILE_LIMIT) < RECOMPILE_LIMIT:
            setattr(dynamo_config, name, RECOMPILE_LIMIT)
    notes.append(
        f"torch._dynamo recompile limit raised to {RECOMPILE_LIMIT} for this study: with the default 8, the "
        "`compiled` strategy falls back to eager (seconds per call) after 8 (size, kernel, dtype) variants"
    )


def _wgpu_runner(opts: StudyOptions, notes: list[str]):
    if not opts.wgpu:
        return None, None, None
    try:
        import torch_ssgi.wgpu as tw

        if not tw.has_adapter():
            notes.append("wgpu: no adapter on this machine; the wgpu backend was skipped")
            return None, None, None
        device = tw.get_device()
        info = device.adapter_info
        return tw.TensorBilateralBlur(device), device, f"{info.get('device')} ({info.get('backend_type')})"
    except ImportError:
        notes.append("wgpu: the wgpu package is not installed; the wgpu backend was skipped")
        return None, None, None


def render(json_path: Path, out_dir: Path | None = None) -> list[Path]:
    """Rewrites the markdown and the plots of a finished run from its ``.json`` (no measuring)."""
    json_path = Path(json_path)
    results = json.loads(json_path.read_text(encoding="utf-8"))
    out = Path(out_dir) if out_dir is not None else json_path.parent
    out.mkdir(parents=True, exist_ok=True)
    label = results["options"]["label"]
    suffix = "" if label == "full" else f"_{label}"
    results["plots"] = []
    if results["options"].get("plots", True):
        try:
            results["plots"] = write_plots(results, out, suffix)
        except ImportError:
            say("note: plots skipped: matplotlib is not installed (pip install 'torch-ssgi[bench]')")
    md = out / f"accuracy_vs_time{suffix}.md"
    write_markdown(results, md, results.get("command") or "torch-ssgi bench")
    return [md] + [out / p for p in results["plots"]]


def run_study(
    opts: StudyOptions | None = None, out_dir: Path | None = None, command: str | None = None
) -> dict:
    """Runs the study; writes ``accuracy_vs_time{suffix}.md/.json`` and the PNGs into ``out_dir``.

    Returns the results dict (``floors``, ``blur``, ``temporal``, ``denoisers``, ``quality``, ``scaling``,
    ``fits``, ``files``).
    """
    opts = opts or full_options()
    out = Path(out_dir) if out_dir is not None else default_out_dir()
    out.mkdir(parents=True, exist_ok=True)
    suffix = "" if opts.label == "full" else f"_{opts.label}"
    start = time.perf_counter()
    notes: list[str] = []
    cv2 = ximgproc()
    if cv2 is None:
        notes.append(
            "OpenCV peer skipped: cv2.ximgproc is missing (pip install opencv-contrib-python-headless)"
        )
        say("note: " + notes[-1])
    else:
        cv2.setNumThreads(torch.get_num_threads())
    runner, wgpu_device, adapter = _wgpu_runner(opts, notes)
    notes.append(
        "peers: non-finite depth (sky) is given as far depth 1e4 and non-finite normals as 0, since "
        "they have no 'no geometry' policy; radiance is passed as is"
    )
    _raise_recompile_limit(notes)
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    extra = {}
    if cv2 is not None:
        extra["opencv"] = cv2.__version__
    if adapter:
        import wgpu

        extra["wgpu"] = f"wgpu-py {wgpu.__version__}, adapter {adapter}"
    say(f"accuracy-vs-time study ({opts.label}): floors")
    floors = measure_floors(opts.floors_mib, m=opts.matmul_n)
    say(f"  bandwidth {floors['bandwidth_gbs']:.1f} GB/s, matmul {floors['gflops']:.0f} GFLOP/s")
    bcases = blur_cases(opts, runner is not None, cv2 is not None, True)
    tcases = temporal_cases(opts, wgpu_device is not None)
    oidn = have_oidn()
    if not oidn:
        notes.append("Open Image Denoise skipped: pyoidn is not installed (pip install 'torch-ssgi[bench]')")
        say("note: " + notes[-1])
    dcases = denoiser_cases(opts, oidn)
    say("blur")
    blur = run_blur(opts, bcases, floors, runner)
    say("temporal")
    temporal = run_temporal(opts, tcases, floors, wgpu_device)
    say("denoisers")
    denoisers = run_denoisers(opts, dcases)
    say("quality")
    scenes = load_scenes(opts, notes)
    quality = run_quality(opts, scenes, bcases, tcases, runner, wgpu_device, dcases)
    say("scaling")
    scaling = run_scaling(opts)
    results = {
        "options": dataclasses.asdict(opts),
        "floors": floors,
        "blur": blur,
        "temporal": temporal,
        "denoisers": denoisers,
        "quality": quality,
        "scaling": scaling,
        "fits": scaling_fits(scaling, blur),
        "notes": notes,
        "extra_header": extra,
    }
    results["plots"] = []
    if opts.plots:
        try:
            results["plots"] = write_plots(results, out, suffix)
        except ImportError:
            notes.append("plots skipped: matplotlib is not installed (pip install 'torch-ssgi[bench]')")
            say("note: " + notes[-1])
    results["wall_s"] = time.perf_counter() - start
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    extra["load average (1 min)"] = (
        f"{load0:.2f} at the start, {load1:.2f} at the end (on {os.cpu_count()} CPUs; above the CPU "
        "count other processes shared the machine and times are inflated)"
    )
    results["header"] = machine_header(extra)
    md = out / f"accuracy_vs_time{suffix}.md"
    js = out / f"accuracy_vs_time{suffix}.json"
    flag = "" if opts.label == "full" else f" --{opts.label}"
    results["command"] = command or f"torch-ssgi bench{flag}"
    write_markdown(results, md, results["command"])
    text = json.dumps(results, indent=1, default=str) + "\n"
    write_atomic(js, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    results["files"] = [md, js] + [out / p for p in results["plots"]]
    say(f"wrote {', '.join(str(p) for p in results['files'])} ({results['wall_s'] / 60:.1f} min)")
    return results
