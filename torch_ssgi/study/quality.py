"""Quality against the ground truth: mean PSNR / SSIM / flicker of every setting on the study's scenes."""

from __future__ import annotations

import dataclasses

import torch

from ..scenes import builtin_scene, simulate
from ..scenes.metrics import SequenceMetrics
from .blur import BlurCase
from .measure import say
from .options import DTYPES, StudyOptions
from .temporal import TemporalCase


def load_scenes(opts: StudyOptions) -> dict:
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
    return scenes


def summary(metrics: SequenceMetrics, name: str = "out") -> dict:
    s = metrics.summary()[name]
    return {"psnr": s["psnr"], "ssim": s["ssim"], "flicker": s["flicker"]}


def run_quality(
    opts, scenes, blur: list[BlurCase], temporal: list[TemporalCase], runner, wgpu_device
) -> list[dict]:
    """Mean PSNR / SSIM / flicker per scene. Strategies compute the same formula (the error columns show
    how closely), so only fused / unfold-free settings run here: one row per distinct formula or backend."""
    rows = []
    for scene_name, (_scene, frames) in scenes.items():
        noisy = SequenceMetrics(("out",))
        for f in frames:
            noisy.add(f.clean, {"out": f.noisy}, f.geometry)
        rows.append({"section": "quality", "config": "noisy input", "scene": scene_name, **summary(noisy)})
        for case in blur:
            if case.backend == "torch" and case.strategy != "fused":
                continue  # same formula and dtype as a fused row: see the error columns
            m = SequenceMetrics(("out",))
            with torch.inference_mode():
                for f in frames:
                    out = case.to_tensor(case.call(case.prepare(f.noisy, f.depth, f.normal), runner)).float()
                    m.add(f.clean, {"out": out}, f.geometry)
            rows.append(
                {
                    "section": "quality",
                    "config": case.name,
                    "kind": "blur",
                    "scene": scene_name,
                    **summary(m),
                }
            )
        base = BlurCase("fused k5", "kernel")
        blurred = []
        with torch.inference_mode():
            for f in frames:
                blurred.append(base.call(base.prepare(f.noisy, f.depth, f.normal)))
        for case in temporal:
            m = SequenceMetrics(("out",))
            module = case.module(wgpu_device)
            dt = DTYPES[case.dtype]
            with torch.inference_mode():
                for f, b in zip(frames, blurred, strict=True):
                    motion = (
                        f.motion if f.motion is not None else torch.zeros_like(f.depth).expand(-1, 2, -1, -1)
                    )
                    out = case.step(module, b.to(dt), f.depth.to(dt), f.normal.to(dt), motion.to(dt)).float()
                    m.add(f.clean, {"out": out}, f.geometry)
            rows.append(
                {
                    "section": "quality",
                    "config": "fused k5 -> " + case.name,
                    "kind": "temporal",
                    "scene": scene_name,
                    **summary(m),
                }
            )
        say(f"  quality {scene_name}: {len(frames)} frames, {len(blur) + len(temporal)} settings")
    return rows
