"""Tensor-level temporal accumulation on wgpu with the moving mode: the torch module's full interface."""

from __future__ import annotations

import torch
import wgpu
from torch import Tensor, nn

from .._checks import check_image, check_moving_inputs
from ._device import get_device
from ._frames import RGBAFrames, check_texture_size, radiance_format
from ._transfer import Readback, create_texture, pack_rgba, upload
from .reproject import ReprojectingTemporalAccumulation, check_channels, moving_options
from .tensor_blur import _GuideTextures
from .tensor_temporal import TensorTemporalAccumulation

__all__ = ["TensorReprojectingTemporalAccumulation"]

_SAMPLED = wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST


class _MovingFrames:
    """Everything one input size needs: radiance in/out, depth/normal/motion textures, one pass per item."""

    def __init__(self, device: wgpu.GPUDevice, current: Tensor, blend_factor: float, moving: dict) -> None:
        B, C, H, W = current.shape
        self.key = (tuple(current.shape), current.dtype, current.device)
        self.frames = RGBAFrames(device, current.shape, radiance_format(current.dtype), "temporal_reproject")
        self.guides = _GuideTextures(device, B, H, W)
        self.motion = [create_texture(device, W, H, "rgba32float", _SAMPLED, "motion") for _ in range(B)]
        self._motion_staging = torch.zeros((B, 1, H, W, 4), dtype=torch.float32)
        self.passes = [
            ReprojectingTemporalAccumulation(device, W, H, blend_factor, channels=C) for _ in range(B)
        ]
        for p in self.passes:
            p.moving = moving  # shared: the runner's options, read at each dispatch

    def upload(self, device: wgpu.GPUDevice, current: Tensor, motion: Tensor, depth: Tensor, normal: Tensor):
        self.frames.upload(current)
        self.guides.upload(device.queue, depth, normal)
        packed = pack_rgba(motion.detach().to(device="cpu", dtype=torch.float32), out=self._motion_staging)
        for b, (texture, _) in enumerate(self.motion):
            upload(device.queue, texture, packed[b, 0].numpy())


class TensorReprojectingTemporalAccumulation(nn.Module):
    """:class:`torch_ssgi.TemporalAccumulation` on wgpu, both modes: same arguments, policy and state rules.

    ``forward(current)`` is the seed mode (run by :class:`TensorTemporalAccumulation`);
    ``forward(current, motion=, depth=, normal=)`` is the moving mode (``shaders/temporal_reproject.wgsl``,
    one :class:`ReprojectingTemporalAccumulation` per batch item). As in the torch module, switching modes,
    a change of shape, dtype or device, or :meth:`reset` restarts the history; textures, pipelines and
    the readback buffer are kept while the shape and dtype stay the same.

    The moving mode takes ``C <= 4`` channels (the float32 history is one RGBA texel per pixel); larger
    ``C`` raises ``ValueError``. Its output passes through an ``rgba16float`` texture: it equals the torch
    module's output rounded to float16 (within 2 float16 ulp, see ``tests/test_wgpu_reprojection.py``), values
    beyond the float16 range clamped to +-65504, returned in the dtype and on the device of ``current``. The
    history is float32 for every input dtype (float64 input is computed in float32, unlike torch).

    Args:
        blend_factor: weight of the current frame in [0, 1] (the seed: 0.1); a public attribute.
        device: a ``wgpu.GPUDevice``; default :func:`torch_ssgi.wgpu.get_device`.
        **options: the moving-mode keywords of :class:`torch_ssgi.TemporalAccumulation`, same defaults,
            checked by it; kept in :attr:`moving` (read at each frame).

    Example:
        >>> import torch
        >>> from torch_ssgi.wgpu import TensorReprojectingTemporalAccumulation
        >>> temporal = TensorReprojectingTemporalAccumulation(0.1, clamp=False)
        >>> depth, normal = torch.ones(1, 1, 4, 6), torch.zeros(1, 3, 4, 6)
        >>> normal[:, 2] = 1
        >>> still = torch.zeros(1, 2, 4, 6)
        >>> first = temporal(torch.ones(1, 3, 4, 6), motion=still, depth=depth, normal=normal)
        >>> second = temporal(torch.zeros(1, 3, 4, 6), motion=still, depth=depth, normal=normal)
        >>> first.mean().item(), second.mean().item()  # history length 1: alpha = 1/2
        (1.0, 0.5)
    """

    def __init__(self, blend_factor: float = 0.1, device: wgpu.GPUDevice | None = None, **options) -> None:
        super().__init__()
        self.blend_factor, self.moving = moving_options(blend_factor, **options)
        self.device = device if device is not None else get_device()
        self._seed = TensorTemporalAccumulation(self.blend_factor, device=self.device)
        self._state: _MovingFrames | None = None
        self._mode: str | None = None

    @property
    def frames_accumulated(self) -> int:
        if self._mode == "seed":
            return self._seed.frames_accumulated
        return self._state.passes[0].frames_accumulated if self._mode == "moving" and self._state else 0

    def reset(self) -> None:
        """Forgets the history (both modes): the next frame is treated as the first."""
        self._seed.reset()
        if self._state is not None:
            for p in self._state.passes:
                p.reset()
        self._mode = None

    def forward(
        self,
        current: Tensor,
        *,
        motion: Tensor | None = None,
        depth: Tensor | None = None,
        normal: Tensor | None = None,
    ) -> Tensor:
        """Blends ``current`` into the history and returns the result, as the torch module's ``forward``.

        Args:
            current: this frame ``(B, C, H, W)``; ``C <= 4`` in the moving mode.
            motion: optional backward motion in pixels ``(B, 2, H, W)``; turns on the moving mode and needs
                ``depth`` ``(B, 1, H, W)`` and ``normal`` ``(B, 3, H, W)``.

        Returns:
            ``(B, C, H, W)`` in the dtype and on the device of ``current``.
        """
        check_image("current", current)
        if not check_moving_inputs(current, motion, depth, normal):
            if self._mode != "seed":
                self.reset()
            self._mode = "seed"
            self._seed.blend_factor = self.blend_factor
            return self._seed(current)
        B, C, H, W = current.shape
        check_channels("current channels", C)
        check_texture_size(self.device, "current", current)
        state = self._state
        if state is None or state.key != (tuple(current.shape), current.dtype, current.device):
            state = self._state = _MovingFrames(self.device, current, self.blend_factor, self.moving)
            self._mode = None
        if self._mode != "moving":
            self.reset()
        for p in state.passes:
            p.blend_factor = self.blend_factor
            p.moving = self.moving
            p._params(W, H)  # validates before any upload
        state.upload(self.device, current, motion, depth, normal)
        encoder = self.device.create_command_encoder(label="temporal_reproject")
        frames = state.frames
        for b, p in enumerate(state.passes):
            p.dispatch(
                encoder,
                frames.inputs[b][1],
                state.motion[b][1],
                state.guides.depth[b][1],
                state.guides.normal[b][1],
                frames.outputs[b][1],
                W,
                H,
            )
        frames.read_outputs(encoder)
        self.device.queue.submit([encoder.finish()])
        for p in state.passes:
            p.swap_history()
        self._mode = "moving"
        return frames.result(C, current.dtype).to(current.device)

    def read_history(self) -> tuple[Tensor, Tensor, Tensor]:
        """Moving mode: the float32 history the next frame reads, copied back (for tests and debugging).

        Returns:
            ``(radiance, length, aux)``: ``(B, C, H, W)`` (NaN = empty), ``(B, 1, H, W)`` and ``(B, 4, H, W)``
            (depth, NaN where the pixel had no geometry, and the unit normal).
        """
        if self._mode != "moving" or self._state is None:
            raise RuntimeError(
                "read_history: no moving-mode frame since construction, reset() or a mode switch"
            )
        passes = self._state.passes
        B, C, H, W = self._state.frames.shape
        out = []
        for textures, fmt in (
            ("history_textures", "rgba32float"),
            ("length_textures", "r32float"),
            ("aux_textures", "rgba32float"),
        ):
            rb = Readback(self.device, W, H, B, fmt)
            encoder = self.device.create_command_encoder()
            rb.copy(encoder, [getattr(p, textures)[p.read_index] for p in passes])
            self.device.queue.submit([encoder.finish()])
            out.append(rb.read().permute(0, 3, 1, 2))
        return out[0][:, :C].contiguous(), out[1].contiguous(), out[2].contiguous()

    def extra_repr(self) -> str:
        m = self.moving
        return (
            f"blend_factor={self.blend_factor}, history_length={m['history_length']}, "
            f"max_history={m['max_history']}, clamp={m['clamp']}, clamp_gamma={m['clamp_gamma']}"
        )
