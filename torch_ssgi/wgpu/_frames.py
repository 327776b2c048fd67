"""GPU-side frame sets that the tensor-level runners keep between calls of the same size."""

from __future__ import annotations

import math

import torch
import wgpu
from torch import Tensor

from ._transfer import Readback, StagedUpload, create_texture, mark_invalid_pixels, pack_rgba, to_host_float32

__all__ = ["RGBAFrames", "check_texture_size", "radiance_format"]

_SAMPLED = wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST
_OUTPUT = wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC | wgpu.TextureUsage.TEXTURE_BINDING


def radiance_format(dtype: torch.dtype) -> str:
    """float16 uploads as rgba16float (exact, half the bytes); every other dtype as rgba32float."""
    return "rgba16float" if dtype == torch.float16 else "rgba32float"


def check_texture_size(device: wgpu.GPUDevice, name: str, x: Tensor) -> None:
    limit = device.limits["max-texture-dimension-2d"]
    H, W = x.shape[-2:]
    if H > limit or W > limit:
        raise ValueError(f"{name}: expected H, W <= {limit} (the device's texture limit), got {H}x{W}")


class RGBAFrames:
    """``B * G`` input textures and ``B * G`` rgba16float output textures of one size, plus a readback.

    Args:
        device: the wgpu device.
        shape: ``(B, C, H, W)`` of the tensors this set serves.
        input_format: texture format of the inputs (``"rgba16float"`` or ``"rgba32float"``).
        label: a name for the textures.
    """

    def __init__(self, device: wgpu.GPUDevice, shape: tuple[int, ...], input_format: str, label: str) -> None:
        B, C, H, W = shape
        self.device, self.shape, self.input_format = device, tuple(shape), input_format
        self.groups = math.ceil(C / 4)
        n = B * self.groups
        self.inputs = [create_texture(device, W, H, input_format, _SAMPLED, f"{label} in") for _ in range(n)]
        self.outputs = [
            create_texture(device, W, H, "rgba16float", _OUTPUT, f"{label} out") for _ in range(n)
        ]
        self.readback = Readback(device, W, H, n)
        self.staged = StagedUpload(device, W, H, n, input_format)

    def matches(self, shape: tuple[int, ...], input_format: str) -> bool:
        return self.shape == tuple(shape) and self.input_format == input_format

    def upload(self, x: Tensor) -> None:
        """Packs ``x`` ``(B, C, H, W)`` (non-finite pixels marked in every group) and writes the inputs."""
        x = mark_invalid_pixels(to_host_float32(x))
        B = self.shape[0]

        def fill(texels: Tensor) -> None:
            pack_rgba(x, out=texels.unflatten(0, (B, self.groups)))

        self.staged.upload(self.device, [t for t, _ in self.inputs], fill)

    def read_outputs(self, encoder: wgpu.GPUCommandEncoder) -> None:
        """Records the output copies into the readback buffer."""
        self.readback.copy(encoder, [t for t, _ in self.outputs])

    def result(self, channels: int, dtype: torch.dtype = torch.float16) -> Tensor:
        """Waits for the work and returns the outputs as a new contiguous ``(B, C, H, W)`` CPU tensor of
        ``dtype``, copied and converted straight out of the mapped readback (one pass)."""
        B, _, H, W = self.shape
        out = torch.empty((B, channels, H, W), dtype=dtype)

        def consume(texels: Tensor) -> Tensor:
            planes = texels.view(B, self.groups, H, W, 4).permute(0, 1, 4, 2, 3)  # (B, G, 4, H, W)
            for g in range(self.groups):
                c0, c1 = 4 * g, min(channels, 4 * g + 4)
                out[:, c0:c1].copy_(planes[:, g, : c1 - c0])
            return out

        return self.readback.read_into(consume)
