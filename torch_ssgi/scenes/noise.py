"""The ``noise`` effect: a Monte-Carlo-like estimate of the reflected light at ``spp`` samples per pixel.

See :class:`~torch_ssgi.scenes.description.NoiseEffect` for the sample model. The pixel value is
``clean * M`` with ``M`` the mean of ``spp`` per-sample multipliers, ``E[M] = 1``, ``Var[M] =
NoiseEffect.variance_factor`` (``1 / spp`` without fireflies). Pixels are independent; each frame draws from
its own ``torch.Generator`` seeded from ``(seed, frame)``, so any frame is reproducible on its own.
"""

from __future__ import annotations

import torch
from torch import Tensor

from .description import NoiseEffect

__all__ = ["frame_generator", "noisy_estimate", "sample_multiplier"]

#: Samples drawn per chunk (per pixel) when summing the exponential variates: bounds temporary memory.
SAMPLES_PER_CHUNK = 16


def frame_generator(seed: int, frame: int, device: torch.device | str = "cpu") -> torch.Generator:
    """A generator for ``frame`` of a scene seeded with ``seed`` (independent streams per frame).

    Example:
        >>> a = torch.rand(3, generator=frame_generator(0, 5))
        >>> torch.equal(a, torch.rand(3, generator=frame_generator(0, 5)))
        True
    """
    return torch.Generator(device=device).manual_seed((seed * 1_000_003 + frame * 7919 + 1) % (2**63 - 1))


def sample_multiplier(
    shape: tuple[int, ...],
    config: NoiseEffect,
    generator: torch.Generator,
    *,
    dtype: torch.dtype = torch.float32,
    device=None,
) -> Tensor:
    """Per-pixel mean of ``config.spp`` sample multipliers, ``shape`` (e.g. ``(B, 1, H, W)``), mean 1.

    Example:
        >>> m = sample_multiplier((1, 1, 64, 64), NoiseEffect(spp=16), torch.Generator().manual_seed(0))
        >>> abs(m.mean().item() - 1.0) < 0.05, abs(m.var().item() - 1 / 16) < 0.01
        (True, True)
    """
    total = torch.zeros(
        shape, dtype=torch.float64 if dtype == torch.float64 else torch.float32, device=device
    )
    left = config.spp
    while left > 0:
        n = min(left, SAMPLES_PER_CHUNK)
        u = torch.rand((n, *shape), generator=generator, dtype=total.dtype, device=device)
        total += -torch.log1p(-u).sum(0)  # Exp(1) variates: -log(1 - U), U in [0, 1)
        left -= n
    if config.has_fireflies:
        p, e = config.firefly_probability, config.firefly_energy
        count = torch.full(shape, float(config.spp), dtype=total.dtype, device=device)
        spikes = torch.binomial(count, torch.full_like(count, p), generator=generator)
        total = (1.0 - e) * total + (e / p) * spikes
    return (total / config.spp).to(dtype)


def noisy_estimate(reflected: Tensor, config: NoiseEffect, generator: torch.Generator) -> Tensor:
    """The noisy estimate ``reflected * M`` ``(B, C, H, W)``; the channels of a pixel share ``M``.

    Args:
        reflected: clean reflected radiance ``(B, C, H, W)``.
        config: the noise effect.
        generator: the frame's generator (:func:`frame_generator`), on ``reflected``'s device.

    Example:
        >>> clean = torch.ones(1, 3, 8, 8)
        >>> noisy = noisy_estimate(clean, NoiseEffect(spp=4), frame_generator(0, 0))
        >>> noisy.shape, bool((noisy[:, 0] == noisy[:, 1]).all())
        (torch.Size([1, 3, 8, 8]), True)
    """
    B, _, H, W = reflected.shape
    m = sample_multiplier((B, 1, H, W), config, generator, dtype=reflected.dtype, device=reflected.device)
    return reflected * m
