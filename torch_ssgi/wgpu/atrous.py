"""The a-trous filter and the firefly clamp on wgpu: pass structs and tensor runners (``C <= 4``).

Runs ``shaders/atrous_blur.wgsl`` (one pass; the twin of :func:`torch_ssgi.atrous.atrous_filter`'s pass)
and ``shaders/firefly_clamp.wgsl`` (the twin of :func:`torch_ssgi.firefly.firefly_clamp`). Both write
float32 textures (``rgba32float`` / ``r32float``), so passes chain at full precision; results equal the torch
ops within float32 rounding and ``exp``/``pow`` accuracy (tests: the torch result rounded to float16 within
1 float16 ulp, and 1e-4 relative). The default variance (when none is given) is the torch estimate
:func:`torch_ssgi.variance.spatial_variance`, uploaded: computing ``E[l^2] - E[l]^2`` through the float16
output of the bilateral pass would cancel catastrophically.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import wgpu
from torch import Tensor

from ..atrous import _check_params as _check_atrous_params
from ..atrous_variance import check_variance_inputs, given_variance
from ..bilateral import accumulation_dtype, check_blur_inputs
from ..emitters import check_mask
from ..firefly import _check_params as _check_firefly_params
from ..variance import MIN_TEMPORAL_FRAMES, spatial_variance
from ._bindings import ATROUS_BINDINGS, ATROUS_PARAMS, FIREFLY_BINDINGS, FIREFLY_PARAMS
from ._device import get_device
from ._dispatch import UniformCache, bind, workgroups
from ._frames import check_texture_size
from ._shaders import get_pipeline
from ._transfer import Readback, create_texture, mark_invalid_pixels, pack_rgba, upload
from .tensor_blur import _GuideTextures

__all__ = ["TensorATrousFilter", "TensorFireflyClamp"]

_IN = wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST
_OUT = wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_SRC


def _check_channels(radiance: Tensor) -> None:
    if radiance.shape[1] > 4:
        raise ValueError(f"radiance: expected C <= 4 channels on wgpu, got shape {tuple(radiance.shape)}")


class _Frames:
    """Per batch item: radiance in (rgba32float), two ping-pong radiance/variance pairs, a readback."""

    def __init__(self, device, B: int, H: int, W: int) -> None:
        self.key = (B, H, W)
        self.guides = _GuideTextures(device, B, H, W)
        self.x_in = [create_texture(device, W, H, "rgba32float", _IN, "atrous in") for _ in range(B)]
        self.v_in = [create_texture(device, W, H, "r32float", _IN, "atrous var in") for _ in range(B)]
        self.x_out = [
            [create_texture(device, W, H, "rgba32float", _OUT, "atrous out") for _ in range(2)]
            for _ in range(B)
        ]
        self.v_out = [
            [create_texture(device, W, H, "r32float", _OUT, "atrous var") for _ in range(2)] for _ in range(B)
        ]
        self.readback = Readback(device, W, H, B, "rgba32float")

    def upload(self, queue, radiance: Tensor, depth: Tensor, normal: Tensor, variance: Tensor | None) -> None:
        x = mark_invalid_pixels(radiance.detach().to(device="cpu", dtype=torch.float32))
        packed = pack_rgba(x)
        for b in range(self.key[0]):
            upload(queue, self.x_in[b][0], packed[b, 0].contiguous().numpy())
            if variance is not None:
                upload(queue, self.v_in[b][0], variance[b, 0].contiguous().numpy())
        self.guides.upload(queue, depth, normal)


class TensorATrousFilter:
    """:func:`torch_ssgi.atrous.atrous_filter` on wgpu: tensors in, tensors out, textures reused per size.

    Same arguments and hard-case policy as the torch op (``C <= 4``); float32 accumulation and storage,
    results returned in the dtype and on the device of ``radiance``.

    Args:
        device: a ``wgpu.GPUDevice``; default :func:`torch_ssgi.wgpu.get_device`.

    Example:
        >>> import torch
        >>> from torch_ssgi.wgpu.atrous import TensorATrousFilter
        >>> x, d = torch.rand(1, 3, 16, 20), torch.ones(1, 1, 16, 20)
        >>> n = torch.zeros(1, 3, 16, 20); n[:, 2] = 1
        >>> TensorATrousFilter()(x, d, n, passes=2).shape
        torch.Size([1, 3, 16, 20])
    """

    def __init__(self, device: wgpu.GPUDevice | None = None) -> None:
        self.device = device if device is not None else get_device()
        self.pipeline = get_pipeline(self.device, "atrous_blur", ATROUS_BINDINGS)
        self._uniforms = UniformCache(self.device, "atrous params")
        self._frames: _Frames | None = None

    def __call__(
        self,
        radiance: Tensor,
        depth: Tensor,
        normal: Tensor,
        variance: Tensor | None = None,
        *,
        passes: int = 2,
        kernel_size: int = 5,
        sigma_spatial: float = 2.0,
        sigma_depth: float = 0.1,
        sigma_normal: float = 16.0,
        sigma_luminance: float | None = 4.0,
        variance_kernel_size: int = 3,
        exclude: Tensor | None = None,
        moments: Tensor | None = None,
        history_length: Tensor | None = None,
        max_frames: float = math.inf,
    ) -> Tensor:
        """Filters ``radiance`` ``(B, C <= 4, H, W)``; see :func:`torch_ssgi.atrous.atrous_filter`.

        ``exclude`` (bool ``(B, 1, H, W)``): pixels kept out of the filter. The torch op treats them as
        pixels without geometry, so here their depth is uploaded as ``inf`` (the shader's own "no
        geometry" case): the same rule, with no change to the shader. ``moments`` / ``history_length`` /
        ``max_frames``: pass 0's variance chosen per pixel as the torch op does (the temporal moments'
        variance, or the spatial estimate where the history is too short), computed here with torch and
        uploaded as the variance texture: the shader is the same.
        """
        check_blur_inputs(radiance, depth, normal)
        check_variance_inputs(radiance, variance, moments, history_length, max_frames)
        if exclude is not None:
            check_mask("exclude", exclude, radiance)
            depth = torch.where(exclude, math.inf, depth)
        _check_channels(radiance)
        check_texture_size(self.device, "radiance", radiance)
        _check_atrous_params(
            passes,
            kernel_size,
            sigma_spatial,
            sigma_depth,
            sigma_normal,
            sigma_luminance,
            variance_kernel_size,
        )
        B, C, H, W = radiance.shape
        acc = accumulation_dtype(radiance.dtype)
        if sigma_luminance is not None:
            cpu = {"device": "cpu"}
            given = given_variance(
                None if variance is None else variance.detach().to(**cpu),
                None if moments is None else moments.detach().to(**cpu),
                None if history_length is None else history_length.detach().to(**cpu),
                float(max_frames),
                acc,
            )
            if given is None or moments is not None:
                own = (
                    spatial_variance(
                        radiance,
                        depth,
                        normal,
                        kernel_size=variance_kernel_size,
                        sigma_spatial=sigma_spatial,
                        sigma_depth=sigma_depth,
                        sigma_normal=sigma_normal,
                    )
                    .detach()
                    .to(device="cpu", dtype=acc)
                )
                if given is None:
                    given = own
                else:  # a history too short to trust (NaN too) takes the spatial estimate
                    trusted = history_length.detach().to(**cpu) >= MIN_TEMPORAL_FRAMES
                    given = torch.where(trusted, given, own)
            variance = given.float()
        else:
            variance = torch.zeros(B, 1, H, W)
        if self._frames is None or self._frames.key != (B, H, W):
            self._frames = _Frames(self.device, B, H, W)
        fr = self._frames
        fr.upload(self.device.queue, radiance, depth, normal, variance)
        encoder = self.device.create_command_encoder(label="atrous")
        finals = []
        for b in range(B):
            x_view, v_view = fr.x_in[b][1], fr.v_in[b][1]
            for i in range(passes):
                out_x, out_v = fr.x_out[b][i % 2], fr.v_out[b][i % 2]
                params = self._uniforms.get(
                    ATROUS_PARAMS.pack(
                        size=(W, H),
                        radius=kernel_size // 2,
                        step=1 << i,
                        sigma_spatial=float(sigma_spatial),
                        inv_sigma_depth=np.float32(1.0 / float(sigma_depth)),
                        sigma_normal=float(sigma_normal),
                        sigma_luminance=float(sigma_luminance or 1.0),
                        channels=C,
                        use_luminance=int(sigma_luminance is not None),
                    )
                )
                group = bind(
                    self.device,
                    self.pipeline,
                    {
                        "input_tex": x_view,
                        "depth_tex": fr.guides.depth[b][1],
                        "normal_tex": fr.guides.normal[b][1],
                        "variance_tex": v_view,
                        "output_tex": out_x[1],
                        "variance_out": out_v[1],
                        "params": params,
                    },
                )
                compute = encoder.begin_compute_pass(label="atrous_blur")
                compute.set_pipeline(self.pipeline.pipeline)
                compute.set_bind_group(0, group)
                compute.dispatch_workgroups(*workgroups(W, H))
                compute.end()
                x_view, v_view = out_x[1], out_v[1]
            finals.append(fr.x_out[b][(passes - 1) % 2][0])
        fr.readback.copy(encoder, finals)
        self.device.queue.submit([encoder.finish()])
        texels = fr.readback.read()  # (B, H, W, 4)
        out = texels.permute(0, 3, 1, 2)[:, :C].contiguous()
        return out.to(device=radiance.device, dtype=radiance.dtype)


class TensorFireflyClamp:
    """:func:`torch_ssgi.firefly.firefly_clamp` on wgpu (``C <= 4``), float32 throughout.

    Args:
        device: a ``wgpu.GPUDevice``; default :func:`torch_ssgi.wgpu.get_device`.

    Example:
        >>> import torch
        >>> from torch_ssgi.wgpu.atrous import TensorFireflyClamp
        >>> x = torch.ones(1, 3, 9, 9); x[:, :, 4, 4] = 100.0
        >>> d = torch.ones(1, 1, 9, 9); n = torch.zeros(1, 3, 9, 9); n[:, 2] = 1
        >>> TensorFireflyClamp()(x, d, n)[0, 0, 4, 4].item()
        1.0
    """

    def __init__(self, device: wgpu.GPUDevice | None = None) -> None:
        self.device = device if device is not None else get_device()
        self.pipeline = get_pipeline(self.device, "firefly_clamp", FIREFLY_BINDINGS)
        self._uniforms = UniformCache(self.device, "firefly params")
        self._frames: _Frames | None = None

    def __call__(
        self, radiance: Tensor, depth: Tensor, normal: Tensor, *, k_sigma: float = 3.0, kernel_size: int = 5
    ) -> Tensor:
        """Clamps ``radiance`` ``(B, C <= 4, H, W)``; see :func:`torch_ssgi.firefly.firefly_clamp`."""
        check_blur_inputs(radiance, depth, normal)
        _check_channels(radiance)
        check_texture_size(self.device, "radiance", radiance)
        k_sigma, kernel_size = _check_firefly_params(k_sigma, kernel_size)
        B, C, H, W = radiance.shape
        if self._frames is None or self._frames.key != (B, H, W):
            self._frames = _Frames(self.device, B, H, W)
        fr = self._frames
        x = radiance.detach().to(device="cpu", dtype=torch.float32)
        packed = pack_rgba(x)  # non-finite values go up as they are: invalid pixels are written unchanged
        for b in range(B):
            upload(self.device.queue, fr.x_in[b][0], packed[b, 0].contiguous().numpy())
        fr.guides.upload(self.device.queue, depth, normal)
        params = self._uniforms.get(
            FIREFLY_PARAMS.pack(size=(W, H), radius=kernel_size // 2, channels=C, k_sigma=k_sigma)
        )
        encoder = self.device.create_command_encoder(label="firefly")
        for b in range(B):
            group = bind(
                self.device,
                self.pipeline,
                {
                    "input_tex": fr.x_in[b][1],
                    "depth_tex": fr.guides.depth[b][1],
                    "normal_tex": fr.guides.normal[b][1],
                    "output_tex": fr.x_out[b][0][1],
                    "params": params,
                },
            )
            compute = encoder.begin_compute_pass(label="firefly_clamp")
            compute.set_pipeline(self.pipeline.pipeline)
            compute.set_bind_group(0, group)
            compute.dispatch_workgroups(*workgroups(W, H))
            compute.end()
        fr.readback.copy(encoder, [fr.x_out[b][0][0] for b in range(B)])
        self.device.queue.submit([encoder.finish()])
        out = fr.readback.read().permute(0, 3, 1, 2)[:, :C].contiguous()
        return out.to(device=radiance.device, dtype=radiance.dtype)
