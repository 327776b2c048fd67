"""Whole denoisers as study points: ``SSGIDenoiser`` with its defaults (``preset="seed"``, ``"quality"``;
``strategy="auto"``), spatial only and with motion, and Open Image Denoise (:mod:`torch_ssgi.peers`) in its
three qualities, colour only and with albedo + normal.

They are timed round-robin with ``kornia.filters.joint_bilateral_blur`` 5x5 in the same rounds (this shared
machine's speed drifts between runs: the ratio to the peer is what compares across runs), and run on every
scene of the quality section. Open Image Denoise is slow on a CPU (seconds per 1920x1080 frame), so it is
timed in every setting only at ``opts.oidn_sizes`` (elsewhere in ``opts.oidn_large_qualities``).
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass

import torch
from torch import Tensor

from ..benchtools import interleaved_rounds
from ..pipeline import SSGIDenoiser
from .blur import BlurCase
from .inputs import gbuffer, temporal_inputs
from .measure import finish_row
from .options import StudyOptions

#: The peer every denoiser is timed against, in the same rounds.
PEER = "kornia joint_bilateral k5"


@dataclass
class DenoiserCase:
    """One whole denoiser: ``kind`` ``"ssgi"`` (an ``SSGIDenoiser`` with ``preset``, fed ``motion`` or not)
    or ``"oidn"`` (Open Image Denoise in ``quality``, with the G-buffer's albedo + normal or not)."""

    name: str
    kind: str  # ssgi | oidn
    preset: str = "seed"
    motion: bool = False
    quality: str = "high"
    aux: bool = False

    @property
    def group(self) -> str:
        return "oidn" if self.kind == "oidn" else "denoiser"

    @property
    def per_frame(self) -> bool:
        """No state between frames: a frame's output depends on that frame alone."""
        return self.kind == "oidn" or not self.motion

    def make(self):
        """A callable ``(noisy, depth, normal, motion, albedo) -> denoised`` holding this case's state."""
        if self.kind == "oidn":
            from ..peers import oidn_denoise

            def oidn(x, d, n, motion, albedo):
                return oidn_denoise(
                    x, albedo if self.aux else None, n if self.aux else None, quality=self.quality
                )

            return oidn
        module = SSGIDenoiser(preset=self.preset, enable_temporal=self.motion)
        uses_albedo = self.preset != "seed"  # the seed preset is the seed's formula: no demodulation

        def ssgi(x, d, n, motion, albedo):
            kw = {"albedo": albedo} if uses_albedo else {}
            return module(x, d, n, motion if self.motion else None, **kw)

        return ssgi


def denoiser_cases(opts: StudyOptions, have_oidn: bool) -> list[DenoiserCase]:
    cases = []
    for preset in opts.denoiser_presets:
        label = "SSGIDenoiser()" if preset == "seed" else f'SSGIDenoiser(preset="{preset}")'
        cases.append(DenoiserCase(f"{label} spatial", "ssgi", preset=preset))
        cases.append(DenoiserCase(f"{label} + motion", "ssgi", preset=preset, motion=True))
    if have_oidn:
        for q in opts.oidn_qualities:
            cases.append(DenoiserCase(f"OIDN {q}", "oidn", quality=q))
            cases.append(DenoiserCase(f"OIDN {q} + albedo, normal", "oidn", quality=q, aux=True))
    return cases


def have_oidn() -> bool:
    try:
        import pyoidn  # noqa: F401 - only whether it imports
    except ImportError:
        return False
    return True


def frame_inputs(H: int, W: int) -> tuple[Tensor, ...]:
    """Synthetic (noisy, depth, normal, motion, albedo) of one ``H x W`` frame, for timing."""
    x, d, n = gbuffer(H, W)
    _, _, _, motion = temporal_inputs(H, W, 1)
    albedo = 0.2 + 0.6 * torch.rand(1, 3, H, W, generator=torch.Generator().manual_seed(2))
    return x, d, n, motion, albedo


def timed_here(opts: StudyOptions, case: DenoiserCase, H: int, W: int) -> bool:
    """Whether ``case`` is timed at ``H x W``: every case at ``opts.oidn_sizes``; elsewhere OIDN only in
    ``opts.oidn_large_qualities`` with albedo + normal (seconds per call at 1920x1080)."""
    if case.kind != "oidn" or (H, W) in opts.oidn_sizes:
        return True
    return case.aux and case.quality in opts.oidn_large_qualities


def _rounds(opts: StudyOptions, cases: list[DenoiserCase], H: int, W: int) -> tuple[dict, int]:
    inputs = frame_inputs(H, W)
    peer = BlurCase(PEER, "peer", kernel=5, backend="kornia")
    prepared = peer.prepare(*inputs[:3])
    fns = {PEER: lambda: peer.call(prepared)}
    with torch.inference_mode():
        for case in cases:
            fn = case.make()
            fn(*inputs)  # the first call: builds native kernels, seeds the history
            fns[case.name] = lambda fn=fn: fn(*inputs)
        slow = any(c.kind == "oidn" for c in cases) and H * W > 1 << 20
        reps = opts.oidn_repeats if slow else max(opts.repeats, 1)
        return interleaved_rounds(fns, reps, warmup=0), reps


def run_denoisers(opts: StudyOptions, cases: list[DenoiserCase]) -> list[dict]:
    """Per size: the cases timed there (:func:`timed_here`) and the kornia peer, round-robin; ``x_peer``
    is the median over rounds of the case's time over the peer's in the same round."""
    rows = []
    for H, W in opts.sizes:
        here = [c for c in cases if timed_here(opts, c, H, W)]
        if not here:
            continue
        rounds, reps = _rounds(opts, here, H, W)
        for case in here:
            times = [t for r in rounds[case.name] for t in r]
            ratio = statistics.median(
                statistics.median(a) / statistics.median(b)
                for a, b in zip(rounds[case.name], rounds[PEER], strict=True)
            )
            row = {
                "median_ms": statistics.median(times),
                "min_ms": min(times),
                "max_ms": max(times),
                "x_peer": ratio,
                "rounds": reps,
            }
            rows.append(finish_row(row, "denoiser", case, H, W, None, group=case.group, kind=case.kind))
    return rows
