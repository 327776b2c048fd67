"""Image-quality metrics of a denoised sequence against its ground truth, in display space (and linear HDR).

HDR radiance is compared after the same display transform the preview PNGs use: an exposure fixed for the
whole sequence (``0.5 / median luminance`` of the first clean frame's geometry), Reinhard ``x / (1 + x)``,
then gamma 1/2.2, giving values in [0, 1]. PSNR and SSIM are ``kornia.metrics`` on those images.

Temporal flicker is the mean absolute frame-to-frame change that the ground truth does not have:
``mean_t mean_p |(y_t - y_{t-1}) - (g_t - g_{t-1})|`` in display space (0 for a perfectly stable result;
with a static camera ``g_t = g_{t-1}``, so it is the plain frame-to-frame change).

:func:`linear_psnr` compares the radiance itself (what the denoiser outputs, before any tone mapping):
``10 log10(peak^2 / MSE)`` with ``peak`` the largest finite value of the ground truth. The display transform
compresses bright values (an emitter and a ceiling lit at a tenth of its radiance both map near 1), so an
error around a bright light weighs far more in linear PSNR than in display PSNR.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import kornia.metrics
import torch
from torch import Tensor

__all__ = ["SequenceMetrics", "display", "exposure_for", "linear_psnr"]

SSIM_WINDOW = 11
GAMMA = 2.2


def exposure_for(clean: Tensor, geometry: Tensor | None = None) -> float:
    """Exposure that maps the median luminance of ``clean`` ``(B, 3, H, W)`` (on ``geometry``) to 0.5.

    Example:
        >>> exposure_for(torch.full((1, 3, 4, 4), 2.0))
        0.25
    """
    lum = clean.float().mean(dim=1, keepdim=True)
    finite = torch.isfinite(lum)
    mask = finite if geometry is None else finite & geometry
    values = lum[mask]
    if values.numel() == 0:
        values = lum[finite]
    median = float(values.median()) if values.numel() else 0.0
    return 0.5 / median if median > 0 and math.isfinite(median) else 1.0


def display(radiance: Tensor, exposure: float) -> Tensor:
    """Display image in [0, 1], ``(B, C, H, W)`` float32: exposure, Reinhard, gamma; non-finite -> 0.

    Example:
        >>> round(display(torch.tensor([[[[1.0]]]]), 1.0).item(), 4)  # 0.5 ** (1 / 2.2)
        0.7297
    """
    x = torch.nan_to_num(radiance.float(), nan=0.0, posinf=math.inf, neginf=0.0).clamp_min(0.0) * exposure
    mapped = torch.where(torch.isinf(x), torch.ones_like(x), x / (1.0 + x))
    return mapped.clamp(0.0, 1.0).pow(1.0 / GAMMA)


def linear_psnr(radiance: Tensor, clean: Tensor) -> float:
    """PSNR (dB) of ``radiance`` against ``clean`` in linear HDR, peak = the largest finite ``clean`` value.

    Non-finite pixels of ``clean`` are left out; non-finite values of ``radiance`` count as 0 (as in
    :func:`display`). Identical images give ``inf``.

    Example:
        >>> clean = torch.tensor([[[[10.0, 0.0]]]])
        >>> round(linear_psnr(clean + torch.tensor([[[[0.0, 1.0]]]]), clean), 2)  # 10 log10(100 / 0.5)
        23.01
    """
    truth = clean.double()
    finite = torch.isfinite(truth)
    x = torch.nan_to_num(radiance.double(), nan=0.0, posinf=0.0, neginf=0.0)
    if not bool(finite.any()):
        raise ValueError("clean: no finite value")
    peak = float(truth[finite].abs().max())
    mse = float(((x - truth)[finite] ** 2).mean())
    if mse == 0.0:
        return math.inf
    return 10.0 * math.log10(max(peak, 1e-30) ** 2 / mse)


def _psnr(a: Tensor, b: Tensor) -> float:
    return float(kornia.metrics.psnr(a, b, 1.0))


def _ssim(a: Tensor, b: Tensor) -> float:
    return float(kornia.metrics.ssim(a, b, SSIM_WINDOW, max_val=1.0).mean())


@dataclass
class _Track:
    psnr: list[float] = field(default_factory=list)
    ssim: list[float] = field(default_factory=list)
    flicker: list[float] = field(default_factory=list)
    previous: Tensor | None = None


class SequenceMetrics:
    """Accumulates PSNR, SSIM and flicker frame by frame for several named signals against the ground truth.

    Args:
        names: the signals compared, e.g. ``("noisy", "denoised")``.

    Example:
        >>> m = SequenceMetrics(("noisy",))
        >>> gt = torch.full((1, 3, 16, 16), 0.5)
        >>> for t in range(3):
        ...     m.add(gt, {"noisy": gt + 0.01 * t})
        >>> summary = m.summary()
        >>> round(summary["noisy"]["flicker"], 4) > 0, summary["frames"]
        (True, 3)
    """

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.exposure: float | None = None
        self._tracks = {n: _Track() for n in names}
        self._previous_truth: Tensor | None = None
        self.frames = 0

    def add(self, clean: Tensor, signals: dict[str, Tensor], geometry: Tensor | None = None) -> None:
        """Adds one frame: ``clean`` and each signal ``(B, 3, H, W)`` (the exposure is fixed by frame 0)."""
        if self.exposure is None:
            self.exposure = exposure_for(clean, geometry)
        truth = display(clean, self.exposure)
        for name in self.names:
            track = self._tracks[name]
            shown = display(signals[name], self.exposure)
            track.psnr.append(_psnr(shown, truth))
            track.ssim.append(_ssim(shown, truth))
            if track.previous is not None and self._previous_truth is not None:
                change = (shown - track.previous) - (truth - self._previous_truth)
                track.flicker.append(float(change.abs().mean()))
            track.previous = shown
        self._previous_truth = truth
        self.frames += 1

    def summary(self) -> dict:
        """``{"frames": n, "exposure": e, name: {"psnr", "ssim", "flicker", "psnr_last", "ssim_last"}}``.

        ``psnr`` / ``ssim`` are means over frames; ``flicker`` is None for a single frame.
        """
        out: dict = {"frames": self.frames, "exposure": self.exposure}
        for name, track in self._tracks.items():
            out[name] = {
                "psnr": sum(track.psnr) / len(track.psnr) if track.psnr else None,
                "ssim": sum(track.ssim) / len(track.ssim) if track.ssim else None,
                "flicker": sum(track.flicker) / len(track.flicker) if track.flicker else None,
                "psnr_last": track.psnr[-1] if track.psnr else None,
                "ssim_last": track.ssim[-1] if track.ssim else None,
            }
        return out
