"""Intel Open Image Denoise (``pyoidn``, the ``bench`` extra) as the peer of this project's filters.

Open Image Denoise is what a path-tracing user picks instead (Blender, Houdini and Mitsuba users denoise
with it): a neural denoiser on the CPU. :func:`oidn_denoise` runs its ``RT`` filter on torch tensors:
``(B, 3, H, W)`` in, each image passed to the library as a contiguous float32 ``H x W x 3`` array, HDR
mode, the library's ``"fast"``, ``"balanced"`` or ``"high"`` quality; with ``albedo`` and ``normal`` it
also reads the G-buffer, as noise-free auxiliary images (``clean_aux=True``: a rasterised G-buffer is).
Albedo is clamped to [0, 1] and non-finite values of every input are set to 0 (the library expects
finite values). It is not differentiable and always runs on the CPU (tensors on other devices are copied).

Without ``pyoidn`` the first call raises :class:`PeerUnavailable` (an ``ImportError``) saying how to
install it.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from ._checks import check_choice, check_image, check_same_layout

__all__ = ["OIDN_QUALITIES", "OIDNDenoiser", "PeerUnavailable", "oidn_denoise"]

#: The library's quality settings, fastest first.
OIDN_QUALITIES = ("fast", "balanced", "high")
INSTALL_HELP = "Open Image Denoise needs pyoidn: pip install 'torch-ssgi[bench]' (or pip install pyoidn)"


class PeerUnavailable(ImportError):
    """The peer's package is not installed; the message says how to install it."""


def _pyoidn():
    try:
        import pyoidn
    except ImportError as err:
        raise PeerUnavailable(f"{INSTALL_HELP} ({err})") from None
    return pyoidn


def _hwc(t: Tensor) -> Tensor:
    """``(3, H, W)`` -> contiguous float32 ``(H, W, 3)`` on the CPU, non-finite values set to 0."""
    t = t.detach().to("cpu", torch.float32)
    return torch.nan_to_num(t, nan=0.0, posinf=0.0, neginf=0.0).permute(1, 2, 0).contiguous()


def oidn_denoise(
    radiance: Tensor,
    albedo: Tensor | None = None,
    normal: Tensor | None = None,
    *,
    quality: str = "high",
) -> Tensor:
    """Open Image Denoise's ``RT`` filter on a batch of HDR frames (see the module docstring).

    Args:
        radiance: noisy HDR radiance ``(B, 3, H, W)``, any float dtype, >= 0 where meaningful.
        albedo: optional diffuse albedo ``(B, 3, H, W)``, same layout (any float dtype); with ``normal``.
        normal: optional normals ``(B, 3, H, W)`` in [-1, 1], same layout; with ``albedo``.
        quality: ``"fast"``, ``"balanced"`` or ``"high"``.

    Returns:
        The denoised frames ``(B, 3, H, W)``, dtype and device of ``radiance``.

    Raises:
        PeerUnavailable: pyoidn is not installed.

    Example:
        >>> import torch
        >>> x = torch.rand(1, 3, 16, 24)
        >>> oidn_denoise(x, quality="fast").shape
        torch.Size([1, 3, 16, 24])
    """
    check_image("radiance", radiance, channels=3)
    quality = check_choice("quality", quality, OIDN_QUALITIES)
    if (albedo is None) != (normal is None):
        raise ValueError("albedo, normal: expected both or neither (the library reads them together)")
    for name, t in (("albedo", albedo), ("normal", normal)):
        if t is not None:
            check_image(name, t, channels=3)
            check_same_layout(name, t, "radiance", radiance, channels=3, same_dtype=False)
    pyoidn = _pyoidn()
    out = []
    for b in range(radiance.shape[0]):
        aux = {}
        if albedo is not None:
            aux = {"albedo": _hwc(albedo[b]).clamp_(0.0, 1.0), "normal": _hwc(normal[b]).clamp_(-1.0, 1.0)}
        y = pyoidn.denoise(_hwc(radiance[b]), hdr=True, clean_aux=bool(aux), quality=quality, **aux)
        out.append(y.permute(2, 0, 1))
    return torch.stack(out).to(radiance.device, radiance.dtype)


class OIDNDenoiser(nn.Module):
    """Module form of :func:`oidn_denoise`: holds the quality.

    Args:
        quality: ``"fast"``, ``"balanced"`` or ``"high"`` (default ``"high"``).

    Shape:
        - radiance ``(B, 3, H, W)``; optional albedo and normal ``(B, 3, H, W)``, together
        - output ``(B, 3, H, W)``, dtype and device of radiance

    Example:
        >>> import torch
        >>> x, a = torch.rand(2, 3, 8, 12), torch.rand(2, 3, 8, 12)
        >>> n = torch.zeros(2, 3, 8, 12); n[:, 2] = 1
        >>> OIDNDenoiser("balanced")(x, a, n).shape
        torch.Size([2, 3, 8, 12])
    """

    def __init__(self, quality: str = "high") -> None:
        super().__init__()
        self.quality = check_choice("quality", quality, OIDN_QUALITIES)

    def forward(self, radiance: Tensor, albedo: Tensor | None = None, normal: Tensor | None = None) -> Tensor:
        return oidn_denoise(radiance, albedo, normal, quality=self.quality)

    def extra_repr(self) -> str:
        return f"quality={self.quality!r}"
