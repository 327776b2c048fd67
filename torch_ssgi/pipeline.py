"""The seed's pass order as one module: SSGI -> bilateral blur -> temporal accumulation -> (lighting)."""

from __future__ import annotations

from torch import Tensor, nn

from .bilateral import BilateralBlur, Strategy
from .temporal import TemporalAccumulation

__all__ = ["SSGIDenoiser"]


class SSGIDenoiser(nn.Module):
    """Bilateral blur followed by temporal accumulation; its output replaces the SSGI texture for lighting.

    Args:
        kernel_size, sigma_spatial, sigma_depth, sigma_normal, strategy: see :class:`BilateralBlur`.
        blend_factor: see :class:`TemporalAccumulation`.

    Attributes:
        blur: the :class:`BilateralBlur` stage.
        temporal: the :class:`TemporalAccumulation` stage (holds the history).

    Shape:
        - radiance: ``(B, C, H, W)``; depth: ``(B, 1, H, W)``; normal: ``(B, 3, H, W)``
        - output: ``(B, C, H, W)``, dtype of radiance

    Example:
        >>> import torch
        >>> denoiser = SSGIDenoiser()
        >>> x, d = torch.rand(1, 3, 24, 40), torch.ones(1, 1, 24, 40)
        >>> n = torch.zeros(1, 3, 24, 40); n[:, 2] = 1
        >>> for _ in range(3):
        ...     out = denoiser(x, d, n)
        >>> out.shape, denoiser.temporal.frames_accumulated
        (torch.Size([1, 3, 24, 40]), 3)
    """

    def __init__(
        self,
        kernel_size: int = 5,
        sigma_spatial: float = 2.0,
        sigma_depth: float = 0.1,
        sigma_normal: float = 16.0,
        blend_factor: float = 0.1,
        *,
        strategy: Strategy = "fused",
    ) -> None:
        super().__init__()
        self.blur = BilateralBlur(kernel_size, sigma_spatial, sigma_depth, sigma_normal, strategy=strategy)
        self.temporal = TemporalAccumulation(blend_factor)

    def forward(self, radiance: Tensor, depth: Tensor, normal: Tensor) -> Tensor:
        return self.temporal(self.blur(radiance, depth, normal))

    def reset(self) -> None:
        """Forgets the temporal history (the next frame is a first frame)."""
        self.temporal.reset()
