"""A/B of one ``SSGIDenoiser(preset="quality")`` frame with motion: the package at a git revision vs the
working tree, in one process.

The revision's ``torch_ssgi`` is exported (``git archive``) into a temporary folder as the package
``torch_ssgi_base``, its custom operators renamed to the ``torch_ssgi_base::`` namespace (the package's own
imports are relative, and its native kernels build into the same cache under their own source hashes), so
both run side by side. Each round runs one frame of each denoiser (the order flipped every round), both fed
the same frame and camera motion (``bench_pipeline.gbuffer``: a pan with jitter) and timed with
``time.process_time`` on one thread (CPU time of this process: what stays honest on a loaded machine). After
the frames, the quality filter alone: the working tree's ``atrous_filter`` on the last frame's accumulated
signal with the temporal moments (``moments=``, ``history_length=``), with a given variance, with its own
estimate only, and the revision's variance glue (``spatial_variance_where`` and the rest of its
``_accumulate_first``, where it has them) with its filter; once with the pipeline's history lengths and once
with 1-19 frames per pixel (a sixth of the pixels too short, in every row), and the revision's filter on
the same call (moments, history and emitter mask). ``--lamp`` puts a light (a bright block) in the frame, so
the emitters' segment is kept out of the filter (``exclude=``); ``--batch`` runs B copies of the frame (the
temporal moments are then channel views of a B-image history). Prints the medians, the
per-round ratios' median and the largest output difference; writes no results file (a developer's
comparison, not a target).

Run: ``.venv/bin/python benchmarks/compare_quality_frame.py --base main`` (``--height/--width`` for the
frame, ``--rounds`` for more rounds, ``--lamp``, ``--batch 2``).
"""

from __future__ import annotations

import importlib
import inspect
import io
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import torch
import typer
from bench_pipeline import gbuffer

import torch_ssgi
from torch_ssgi import SSGIDenoiser, atrous_filter
from torch_ssgi.variance import moments_variance

app = typer.Typer(add_completion=False)
ROOT = Path(torch_ssgi.__file__).resolve().parent.parent


def import_revision(rev: str, folder: Path):
    """``torch_ssgi`` at ``rev`` imported as ``torch_ssgi_base`` from ``folder`` (op namespace renamed)."""
    tar = subprocess.check_output(["git", "-C", str(ROOT), "archive", rev, "torch_ssgi"])
    with tarfile.open(fileobj=io.BytesIO(tar)) as t:
        t.extractall(folder, filter="data")
    package = folder / "torch_ssgi_base"
    (folder / "torch_ssgi").rename(package)
    for path in package.rglob("*.py"):
        text = path.read_text()
        path.write_text(text.replace("torch_ssgi::", "torch_ssgi_base::"))
    sys.path.insert(0, str(folder))
    return importlib.import_module("torch_ssgi_base")


def _median_ms(values: list[float]) -> float:
    return 1000 * statistics.median(values)


@app.command()
def main(
    base: str = "main",
    height: int = 1080,
    width: int = 1920,
    rounds: int = 9,
    warmup: int = 5,
    lamp: bool = False,
    batch: int = 1,
):
    torch.set_num_threads(1)
    x, d, n, motion = gbuffer(height, width)
    if lamp:  # a light fitting: a block far brighter than the surfaces around it
        x[..., height // 10 : height // 10 + height // 16, width // 3 : width // 3 + width // 8] = 500.0
    x, d, n, motion = (t.expand(batch, -1, -1, -1).contiguous() for t in (x, d, n, motion))
    with tempfile.TemporaryDirectory() as tmp:
        old = import_revision(base, Path(tmp))
        denoisers = {
            base: old.SSGIDenoiser(preset="quality"),
            "working tree": SSGIDenoiser(preset="quality"),
        }
        times: dict[str, list[float]] = {k: [] for k in denoisers}
        outs = {}
        seen = {}  # the working tree's filter inputs of the last frame (the accumulated signal, the mask)

        def capture(module, args, kwargs):
            seen.update(signal=args[0], exclude=kwargs.get("exclude"))

        denoisers["working tree"].atrous.register_forward_pre_hook(capture, with_kwargs=True)
        with torch.no_grad():
            for r in range(warmup + rounds):
                order = list(denoisers.items()) if r % 2 else list(denoisers.items())[::-1]
                for name, q in order:
                    t0 = time.process_time()
                    outs[name] = q(x, d, n, motion)
                    if r >= warmup:  # the first frames fill the history (and build the kernels)
                        times[name].append(time.process_time() - t0)
        ratio = statistics.median(a / b for a, b in zip(times["working tree"], times[base], strict=True))
        found = "an emitter segment" if seen.get("exclude") is not None else "no emitter segment"
        print(
            f"SSGIDenoiser(preset='quality') + motion, {batch}x{width}x{height} ({found}), 1 thread, CPU ms, "
            f"{rounds} rounds"
        )
        for name, t in times.items():
            print(f"  {name}: median {_median_ms(t):.1f} ms")
        print(f"  working tree / {base}, median of per-round ratios: {ratio:.3f}")
        print(f"  max |working tree - {base}|: {float((outs['working tree'] - outs[base]).abs().max()):.1e}")
        # The filter alone, on the working tree's last accumulated frame: with its history, and with one of
        # 1-19 frames per pixel (a sixth too short, in every row: a jittered camera's disocclusions).
        length = denoisers["working tree"].temporal.history_length
        jittered = torch.randint(1, 20, length.shape, generator=torch.Generator().manual_seed(0)).float()
        for label, history in (("the pipeline's history", length), ("histories of 1-19 frames", jittered)):
            _filter_alone(old, base, denoisers["working tree"], seen, d, n, history, rounds, label)


def _filter_alone(old, base, q, seen, d, n, history, rounds, label):
    """``atrous_filter`` with the temporal moments against a given variance, its own estimate only, and
    ``base``'s variance glue (``spatial_variance_where``, where ``base`` has it) with its filter."""
    m = q.temporal.moments
    frames = (2.0 - q.temporal.blend_factor) / q.temporal.blend_factor
    signal, exclude = seen["signal"], seen["exclude"]
    f = q.atrous
    kw = {
        "passes": f.passes,
        "kernel_size": f.kernel_size,
        "sigma_spatial": f.sigma_spatial,
        "sigma_depth": f.sigma_depth,
        "sigma_normal": f.sigma_normal,
        "sigma_luminance": f.sigma_luminance,
        "variance_kernel_size": f.variance_kernel_size,
        "exclude": exclude,
    }
    # The filter's formula options where this build has them (the base's filter: where it takes them too).
    options = {k: getattr(f, k) for k in ("depth_step_power", "prefilter_luminance") if hasattr(f, k)}
    old_kw = dict(kw)
    if "depth_step_power" in inspect.signature(old.atrous_filter).parameters:
        old_kw.update(options)
    kw.update(options)
    given = moments_variance(m) / history.clamp(1.0, frames)
    cases = {
        "moments + history_length": lambda: atrous_filter(
            signal, d, n, moments=m, history_length=history, max_frames=frames, **kw
        ),
        f"{base}: moments + history_length": lambda: old.atrous_filter(
            signal, d, n, moments=m, history_length=history, max_frames=frames, **old_kw
        ),
        "variance given": lambda: atrous_filter(signal, d, n, given, **kw),
        "own estimate only": lambda: atrous_filter(signal, d, n, **kw),
    }
    where = getattr(old.variance, "spatial_variance_where", None)
    if where is not None:
        blur = {k: kw[k] for k in ("sigma_spatial", "sigma_depth", "sigma_normal")}

        def glue():  # base's _accumulate_first: the variance composed with torch ops, then the filter
            trusted = history >= 4
            frames_held = history.clamp(1.0, frames)
            temporal = old.variance.moments_variance(m) / frames_held
            var = where(temporal, ~trusted, signal, d, n, kernel_size=f.variance_kernel_size, **blur)
            return old.atrous_filter(signal, d, n, var, **old_kw)

        cases[f"{base}: variance glue + filter"] = glue
    times: dict[str, list[float]] = {k: [] for k in cases}
    with torch.no_grad():
        for r in range(rounds + 1):
            order = list(cases.items()) if r % 2 else list(cases.items())[::-1]
            for name, fn in order:
                t0 = time.process_time()
                fn()
                if r:
                    times[name].append(time.process_time() - t0)
    short = float((history < 4).float().mean())
    print(f"atrous_filter alone (native), {label} ({short:.2%} too short), 1 thread, CPU ms:")
    for name, t in times.items():
        print(f"  {name}: median {_median_ms(t):.1f} ms")
    mine, theirs = times["moments + history_length"], times[f"{base}: moments + history_length"]
    ratio = statistics.median(a / b for a, b in zip(mine, theirs, strict=True))
    print(f"  moments + history_length, working tree / {base}, median of per-round ratios: {ratio:.3f}")


if __name__ == "__main__":
    app()
