"""Quality against the ground truth: mean PSNR / SSIM / flicker of every setting on the study's scenes."""

from __future__ import annotations

import dataclasses
import warnings

import torch
from torch import Tensor

from ..scenes import builtin_scene, simulate
from ..scenes.metrics import SequenceMetrics
from .blur import BlurCase
from .denoisers import DenoiserCase
from .measure import say
from .options import DTYPES, StudyOptions
from .temporal import TemporalCase

#: Suffix of a scene's name in the study when its frames are Mitsuba renders, not the simulator's.
RENDER_SUFFIX = " (render)"


def load_scenes(opts: StudyOptions, notes: list[str] | None = None) -> dict:
    """``{name: (scene, frames)}``: the simulator's frames of ``opts.scenes`` and, for ``opts.real_scenes``,
    frame 0 rendered by Mitsuba (``torch_ssgi.render``, cached on disk; a missing render is rendered, which
    takes minutes) under ``"<name> (render)"``. Without the renderer the renders are left out and ``notes``
    says so."""
    notes = notes if notes is not None else []
    scenes = {}
    for name in opts.scenes:
        scene = builtin_scene(name)
        changes = {}
        if opts.scene_frames is not None:
            changes["frames"] = min(opts.scene_frames, scene.frames)
        if opts.scene_size is not None:
            changes["width"], changes["height"] = opts.scene_size
        if changes:
            scene = dataclasses.replace(scene, **changes)
        scenes[name] = (scene, simulate(scene))
    if not opts.real_scenes:
        notes.append(
            f"scenes: the simulator's only ({opts.label} options); the full run adds Mitsuba renders of "
            "emitter, cornell, hard-cases"
        )
        return scenes
    from ..render import LowReferenceWarning, RendererUnavailable, render_scene

    for name in opts.real_scenes:
        scene = builtin_scene(name)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", LowReferenceWarning)
                frames = render_scene(
                    scene, spp=opts.real_spp, reference_spp=opts.real_reference_spp, frames=1
                )
        except RendererUnavailable as err:
            notes.append(f"scenes: the simulator's only: the renderer is not installed ({err})")
            return scenes
        scenes[name + RENDER_SUFFIX] = (dataclasses.replace(scene, frames=1), frames)
    notes.append(
        f"scenes `<name>{RENDER_SUFFIX}`: frame 0 path-traced by Mitsuba 3 (`torch_ssgi.render`) at "
        f"{opts.real_spp} spp, reference {opts.real_reference_spp} spp; the others are the simulator's"
    )
    return scenes


def summary(metrics: SequenceMetrics, name: str = "out") -> dict:
    s = metrics.summary()[name]
    return {"psnr": s["psnr"], "ssim": s["ssim"], "flicker": s["flicker"]}


def _row(config: str, kind: str, scene: str, metrics: SequenceMetrics, frames: int) -> dict:
    row = {"section": "quality", "config": config, "kind": kind, "scene": scene, "frames": frames}
    return row | summary(metrics)


def _zero_motion(f) -> Tensor:
    return f.motion if f.motion is not None else torch.zeros_like(f.depth).expand(-1, 2, -1, -1)


def temporal_base(blur: list[BlurCase]) -> BlurCase:
    """The blur the temporal rows run after: the default strategy's k5 where the run has it, else fused."""
    return next((c for c in blur if c.name == "auto k5"), BlurCase("fused k5", "kernel"))


def run_quality(
    opts,
    scenes,
    blur: list[BlurCase],
    temporal: list[TemporalCase],
    runner,
    wgpu_device,
    denoisers: list[DenoiserCase] = (),
) -> list[dict]:
    """Mean PSNR / SSIM / flicker per scene. Strategies compute the same formula (the error columns show
    how closely), so one row per distinct formula or backend runs here, named by its fused row and computed
    by the default strategy (``"auto"``).
    Temporal rows run after :func:`temporal_base`; whole denoisers after nothing. Settings without
    history (the noisy input, blur rows, spatial-only denoisers, OIDN) run on the first
    ``opts.spatial_frames`` frames: their frames are independent, and the metrics (SSIM above all) are
    most of this section's time."""
    rows = []
    base = temporal_base(blur)
    for scene_name, (_scene, frames) in scenes.items():
        first = frames[: opts.spatial_frames] if opts.spatial_frames else frames
        noisy = SequenceMetrics(("out",))
        for f in first:
            noisy.add(f.clean, {"out": f.noisy}, f.geometry)
        rows.append(_row("noisy input", "input", scene_name, noisy, len(first)))
        with torch.inference_mode():
            for case in blur:
                if case.backend == "torch" and case.strategy != "fused":
                    continue  # same formula and dtype as a fused row: see the error columns
                # the fused row's formula, computed by the default strategy (native where it can): the
                # same output to float32 rounding, in a fraction of the time
                run = dataclasses.replace(case, strategy="auto") if case.backend == "torch" else case
                m = SequenceMetrics(("out",))
                for f in first:
                    out = case.to_tensor(run.call(run.prepare(f.noisy, f.depth, f.normal), runner)).float()
                    m.add(f.clean, {"out": out}, f.geometry)
                rows.append(_row(case.name, "blur", scene_name, m, len(first)))
            blurred = [base.call(base.prepare(f.noisy, f.depth, f.normal)) for f in frames]
            for case in temporal:
                m = SequenceMetrics(("out",))
                module = case.module(wgpu_device)
                dt = DTYPES[case.dtype]
                for f, b in zip(frames, blurred, strict=True):
                    args = (t.to(dt) for t in (b, f.depth, f.normal, _zero_motion(f)))
                    m.add(f.clean, {"out": case.step(module, *args).float()}, f.geometry)
                rows.append(_row(f"{base.name} -> {case.name}", "temporal", scene_name, m, len(frames)))
            for case in denoisers:
                m = SequenceMetrics(("out",))
                run = case.make()
                used = first if case.per_frame else frames
                for f in used:
                    out = run(f.noisy, f.depth, f.normal, _zero_motion(f), f.albedo).float()
                    m.add(f.clean, {"out": out}, f.geometry)
                rows.append(_row(case.name, case.group, scene_name, m, len(used)))
        count = len(blur) + len(temporal) + len(denoisers)
        say(f"  quality {scene_name}: {len(frames)} frames, {count} settings")
    return rows
