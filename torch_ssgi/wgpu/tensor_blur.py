"""Tensor-level bilateral blur on wgpu: tensors in, tensors out; the textures never show."""

from __future__ import annotations

import wgpu
from torch import Tensor

from ..bilateral import check_blur_inputs
from ._device import get_device
from ._frames import RGBAFrames, check_texture_size, radiance_format
from ._transfer import StagedUpload, create_texture
from .bilateral import BilateralBlur

__all__ = ["TensorBilateralBlur", "bilateral_blur"]

_GUIDE_USAGE = wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST


class _GuideTextures:
    """Per-batch-item depth (r32float) and normal (rgba32float, w = 0) textures of one size."""

    def __init__(self, device: wgpu.GPUDevice, batch: int, height: int, width: int) -> None:
        self.key = (batch, height, width)
        self.depth = [
            create_texture(device, width, height, "r32float", _GUIDE_USAGE, "depth") for _ in range(batch)
        ]
        self.normal = [
            create_texture(device, width, height, "rgba32float", _GUIDE_USAGE, "normal") for _ in range(batch)
        ]
        self._device = device
        self._depth_staged = StagedUpload(device, width, height, batch, "r32float")
        self._normal_staged = StagedUpload(device, width, height, batch, "rgba32float")

    def upload(self, queue: wgpu.GPUQueue, depth: Tensor, normal: Tensor) -> None:
        """Writes ``depth`` ``(B, 1, H, W)`` and ``normal`` ``(B, 3, H, W)`` (any float dtype, CPU or not)."""
        device = self._device

        def fill_depth(texels: Tensor) -> None:
            texels[..., 0].copy_(depth.detach()[:, 0])

        def fill_normal(texels: Tensor) -> None:  # w stays 0
            texels[..., :3].copy_(normal.detach().permute(0, 2, 3, 1))

        self._depth_staged.upload(device, [t for t, _ in self.depth], fill_depth)
        self._normal_staged.upload(device, [t for t, _ in self.normal], fill_normal)


class TensorBilateralBlur:
    """Runs :class:`torch_ssgi.wgpu.BilateralBlur` on tensors, reusing textures and buffers per size.

    Same inputs, keyword arguments and hard-case policy as :func:`torch_ssgi.bilateral_blur`; any batch
    size and any number of channels (packed into RGBA groups, see :mod:`torch_ssgi.wgpu._transfer`), any
    width. Accumulation is float32 on the GPU and the output passes through an ``rgba16float`` texture:
    results equal the torch op's rounded to float16 (within 2 float16 ulp), with values beyond the float16
    range clamped to +-65504, returned in the dtype and on the device of ``radiance``.

    Args:
        device: a ``wgpu.GPUDevice``; default :func:`torch_ssgi.wgpu.get_device`.

    Example:
        >>> import torch
        >>> from torch_ssgi.wgpu import TensorBilateralBlur
        >>> runner = TensorBilateralBlur()
        >>> x, d = torch.rand(2, 3, 17, 33), torch.rand(2, 1, 17, 33)
        >>> n = torch.nn.functional.normalize(torch.randn(2, 3, 17, 33), dim=1)
        >>> runner(x, d, n, kernel_size=5).shape
        torch.Size([2, 3, 17, 33])
    """

    def __init__(self, device: wgpu.GPUDevice | None = None) -> None:
        self.device = device if device is not None else get_device()
        self.blur = BilateralBlur(self.device)
        self._frames: RGBAFrames | None = None
        self._guides: _GuideTextures | None = None

    def _resources(self, radiance: Tensor) -> tuple[RGBAFrames, _GuideTextures]:
        B, _, H, W = radiance.shape
        fmt = radiance_format(radiance.dtype)
        if self._frames is None or not self._frames.matches(radiance.shape, fmt):
            self._frames = RGBAFrames(self.device, radiance.shape, fmt, "bilateral_blur")
        if self._guides is None or self._guides.key != (B, H, W):
            self._guides = _GuideTextures(self.device, B, H, W)
        return self._frames, self._guides

    def __call__(
        self,
        radiance: Tensor,
        depth: Tensor,
        normal: Tensor,
        *,
        kernel_size: int = 5,
        sigma_spatial: float = 2.0,
        sigma_depth: float = 0.1,
        sigma_normal: float = 16.0,
    ) -> Tensor:
        """Blurs ``radiance`` ``(B, C, H, W)``, guided by ``depth`` ``(B, 1, H, W)`` and ``normal``.

        Args:
            radiance: ``(B, C, H, W)``, any ``C >= 1``, any float dtype.
            depth: ``(B, 1, H, W)``; normal: ``(B, 3, H, W)``; same dtype and device as ``radiance``.
            kernel_size, sigma_spatial, sigma_depth, sigma_normal: as :func:`torch_ssgi.bilateral_blur`.

        Returns:
            ``(B, C, H, W)`` in the dtype and on the device of ``radiance``.
        """
        check_blur_inputs(radiance, depth, normal)
        check_texture_size(self.device, "radiance", radiance)
        blur = self.blur
        blur.kernel_size, blur.sigma_spatial = kernel_size, sigma_spatial
        blur.sigma_depth, blur.sigma_normal = sigma_depth, sigma_normal
        blur._params_bytes(1, 1)  # validates before any upload
        B, C, H, W = radiance.shape
        frames, guides = self._resources(radiance)
        frames.upload(radiance)
        guides.upload(self.device.queue, depth, normal)
        encoder = self.device.create_command_encoder(label="bilateral_blur")
        for i, ((_, in_view), (_, out_view)) in enumerate(zip(frames.inputs, frames.outputs, strict=True)):
            b = i // frames.groups
            blur.dispatch(encoder, in_view, guides.depth[b][1], guides.normal[b][1], out_view, W, H)
        frames.read_outputs(encoder)
        self.device.queue.submit([encoder.finish()])
        return frames.result(C, radiance.dtype).to(radiance.device)


_runners: dict[int, tuple[wgpu.GPUDevice, TensorBilateralBlur]] = {}


def bilateral_blur(
    radiance: Tensor, depth: Tensor, normal: Tensor, *, device: wgpu.GPUDevice | None = None, **params
) -> Tensor:
    """:func:`torch_ssgi.bilateral_blur` on wgpu, through a shared :class:`TensorBilateralBlur` per device.

    Args:
        radiance: ``(B, C, H, W)``, any ``C >= 1``, any float dtype.
        depth: ``(B, 1, H, W)``, same dtype and device.
        normal: ``(B, 3, H, W)``, same dtype and device.
        device: a ``wgpu.GPUDevice``; default :func:`torch_ssgi.wgpu.get_device`.
        **params: ``kernel_size``, ``sigma_spatial``, ``sigma_depth``, ``sigma_normal``, as
            :func:`torch_ssgi.bilateral_blur` (same defaults: those of :meth:`TensorBilateralBlur.__call__`).

    Returns:
        ``(B, C, H, W)``: the torch op's result rounded to float16 (see :class:`TensorBilateralBlur`), in
        the dtype of ``radiance``.

    Example:
        >>> import torch
        >>> from torch_ssgi.wgpu import bilateral_blur
        >>> x, d = torch.rand(1, 3, 8, 12), torch.ones(1, 1, 8, 12)
        >>> n = torch.zeros(1, 3, 8, 12); n[:, 2] = 1
        >>> bilateral_blur(x, d, n).shape
        torch.Size([1, 3, 8, 12])
    """
    device = device if device is not None else get_device()
    hit = _runners.get(id(device))
    if hit is None or hit[0] is not device:
        hit = (device, TensorBilateralBlur(device))
        _runners[id(device)] = hit
    return hit[1](radiance, depth, normal, **params)
