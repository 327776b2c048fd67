"""Tensor-level temporal accumulation on wgpu: a stateful module taking and returning tensors."""

from __future__ import annotations

import wgpu
from torch import Tensor, nn

from .._checks import check_image, check_unit_interval
from ._device import get_device
from ._frames import RGBAFrames, check_texture_size, radiance_format
from .temporal import TemporalAccumulation

__all__ = ["TensorTemporalAccumulation"]


class TensorTemporalAccumulation(nn.Module):
    """:class:`torch_ssgi.TemporalAccumulation` on wgpu: same policy, same state rules, tensors in and out.

    Each RGBA slice of the input (``B * ceil(C / 4)`` of them) has its own
    :class:`torch_ssgi.wgpu.TemporalAccumulation` with float32 ping-pong histories; textures, pipelines
    and the readback buffer are kept while the input's shape, dtype and device stay the same. Any change
    of them, or :meth:`reset`, forgets the history (as the torch module does). The output passes through
    an ``rgba16float`` texture: it equals the torch module's output rounded to float16, values beyond the
    float16 range clamped to +-65504, returned in the dtype and on the device of ``current``.

    Args:
        blend_factor: weight of the current frame in [0, 1] (the seed: 0.1); a public attribute.
        device: a ``wgpu.GPUDevice``; default :func:`torch_ssgi.wgpu.get_device`.

    Shape:
        - current: ``(B, C, H, W)``, any float dtype
        - output: ``(B, C, H, W)``, dtype of current

    Example:
        >>> import torch
        >>> from torch_ssgi.wgpu import TensorTemporalAccumulation
        >>> temporal = TensorTemporalAccumulation(blend_factor=0.1)
        >>> first = temporal(torch.ones(1, 3, 4, 6))
        >>> second = temporal(torch.zeros(1, 3, 4, 6))
        >>> round(first.mean().item(), 3), round(second.mean().item(), 3)
        (1.0, 0.9)
    """

    def __init__(self, blend_factor: float = 0.1, device: wgpu.GPUDevice | None = None) -> None:
        super().__init__()
        self.blend_factor = check_unit_interval("blend_factor", blend_factor)
        self.device = device if device is not None else get_device()
        self._frames: RGBAFrames | None = None
        self._passes: list[TemporalAccumulation] = []
        self._key: tuple | None = None  # (shape, dtype, device) of the frames the history belongs to

    @property
    def frames_accumulated(self) -> int:
        return self._passes[0].frames_accumulated if self._passes else 0

    def reset(self) -> None:
        """Forgets the history: the next frame is treated as the first."""
        for p in self._passes:
            p.reset()

    def _prepare(self, current: Tensor) -> RGBAFrames:
        key = (tuple(current.shape), current.dtype, current.device)
        if self._frames is None or self._key != key:
            _, _, H, W = current.shape
            fmt = radiance_format(current.dtype)
            self._frames = RGBAFrames(self.device, current.shape, fmt, "temporal_accum")
            self._passes = [TemporalAccumulation(self.device, W, H) for _ in self._frames.inputs]
            self._key = key
        return self._frames

    def forward(self, current: Tensor) -> Tensor:
        """Blends ``current`` ``(B, C, H, W)`` into the history and returns the result (same shape)."""
        check_image("current", current)
        check_texture_size(self.device, "current", current)
        blend = check_unit_interval("blend_factor", self.blend_factor)
        frames = self._prepare(current)
        frames.upload(current)
        _, C, H, W = current.shape
        encoder = self.device.create_command_encoder(label="temporal_accum")
        for p, (_, in_view), (_, out_view) in zip(self._passes, frames.inputs, frames.outputs, strict=True):
            p.blend_factor = blend
            p.dispatch(encoder, in_view, out_view, W, H)
        frames.read_outputs(encoder)
        self.device.queue.submit([encoder.finish()])
        for p in self._passes:
            p.swap_history()
        return frames.result(C, current.dtype).to(current.device)

    def extra_repr(self) -> str:
        return f"blend_factor={self.blend_factor}"
