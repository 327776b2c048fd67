"""The a-trous filter and the firefly clamp on wgpu: pass structs and tensor runners (``C <= 4``).

Runs ``shaders/atrous_blur.wgsl`` (one pass; the twin of :func:`torch_ssgi.atrous.atrous_filter`'s pass),
``shaders/luminance_guide.wgsl`` (the twin of :func:`torch_ssgi.atrous.luminance_guide`, which pass 0
compares with ``prefilter_luminance=True``) and ``shaders/firefly_clamp.wgsl`` (the twin of
:func:`torch_ssgi.firefly.firefly_clamp`). All write float32 textures (``rgba32float`` / ``r32float``),
so passes chain at full precision; results equal the torch ops within float32 rounding and ``exp``/``pow``
accuracy (tests: the torch result rounded to float16 within 1 float16 ulp, and 1e-4 relative). The default
variance (when none is given) is the torch estimate :func:`torch_ssgi.variance.spatial_variance`, uploaded:
computing ``E[l^2] - E[l]^2`` through the float16 output of the bilateral pass would cancel
catastrophically.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import wgpu
from torch import Tensor

from ..atrous import _check_params as _check_atrous_params
from ..atrous import depth_scales
from ..atrous_variance import check_variance_inputs, given_variance
from ..bilateral import accumulation_dtype, check_blur_inputs
from ..emitters import check_mask
from ..firefly import _check_params as _check_firefly_params
from ..variance import MIN_TEMPORAL_FRAMES, spatial_variance
from ._bindings import (
    ATROUS_BINDINGS,
    ATROUS_PARAMS,
    FIREFLY_BINDINGS,
    FIREFLY_PARAMS,
    GUIDE_BINDINGS,
    GUIDE_PARAMS,
)
from ._device import get_device
from ._dispatch import UniformCache, bind, record_pass, workgroups
from ._frames import check_texture_size
from ._shaders import get_pipeline
from ._transfer import Readback, create_texture, mark_invalid_pixels, pack_rgba, upload
from .tensor_blur import _GuideTextures

__all__ = ["TensorATrousFilter", "TensorFireflyClamp", "TensorLuminanceGuide"]

_IN = wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST
_OUT = wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_SRC


def _check_channels(radiance: Tensor) -> None:
    if radiance.shape[1] > 4:
        raise ValueError(f"radiance: expected C <= 4 channels on wgpu, got shape {tuple(radiance.shape)}")


def _upload_radiance(queue, textures, radiance: Tensor) -> None:
    """``radiance`` ``(B, C <= 4, H, W)`` into one rgba32float texture per batch item, a pixel with a
    non-finite channel NaN in every channel (the shaders' test for it)."""
    packed = pack_rgba(mark_invalid_pixels(radiance.detach().to(device="cpu", dtype=torch.float32)))
    for b, (texture, _) in enumerate(textures):
        upload(queue, texture, packed[b, 0].contiguous().numpy())


class _GuidePass:
    """``shaders/luminance_guide.wgsl`` on one device: records the guide of one batch item."""

    def __init__(self, device) -> None:
        self.device = device
        self.pipeline = get_pipeline(device, "luminance_guide", GUIDE_BINDINGS)
        self._uniforms = UniformCache(device, "luminance guide params")

    def record(self, encoder, x_view, depth_view, normal_view, out_view, W: int, H: int, C: int) -> None:
        params = self._uniforms.get(GUIDE_PARAMS.pack(size=(W, H), channels=C))
        group = bind(
            self.device,
            self.pipeline,
            {
                "input_tex": x_view,
                "depth_tex": depth_view,
                "normal_tex": normal_view,
                "guide_out": out_view,
                "params": params,
            },
        )
        record_pass(encoder, "luminance_guide", self.pipeline, group, workgroups(W, H))


class _Frames:
    """Per batch item: radiance in (rgba32float), two ping-pong radiance/variance pairs, the luminance
    guide (r32float; written only with ``prefilter_luminance``), a readback."""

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
        self.guide = [create_texture(device, W, H, "r32float", _OUT, "luminance guide") for _ in range(B)]
        self.readback = Readback(device, W, H, B, "rgba32float")

    def upload(self, queue, radiance: Tensor, depth: Tensor, normal: Tensor, variance: Tensor | None) -> None:
        _upload_radiance(queue, self.x_in, radiance)
        for b in range(self.key[0]):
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
        >>> quality = dict(passes=4, kernel_size=3, sigma_luminance=6.0, sigma_depth=0.03)
        >>> TensorATrousFilter()(x, d, n, **quality, depth_step_power=2.0, prefilter_luminance=True).shape
        torch.Size([1, 3, 16, 20])
    """

    def __init__(self, device: wgpu.GPUDevice | None = None) -> None:
        self.device = device if device is not None else get_device()
        self.pipeline = get_pipeline(self.device, "atrous_blur", ATROUS_BINDINGS)
        self._uniforms = UniformCache(self.device, "atrous params")
        self._guide = _GuidePass(self.device)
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
        depth_step_power: float = 0.0,
        prefilter_luminance: bool = False,
    ) -> Tensor:
        """Filters ``radiance`` ``(B, C <= 4, H, W)``; see :func:`torch_ssgi.atrous.atrous_filter`.

        ``depth_step_power`` ``p``: pass ``i``'s depth differences are multiplied by ``2^(-i p)`` (float32,
        a uniform of the pass). ``prefilter_luminance``: a first dispatch per batch item writes the
        luminance guide (``shaders/luminance_guide.wgsl``, the twin of
        :func:`torch_ssgi.atrous.luminance_guide`), which pass 0 compares instead of the luminance of its
        input, at the centre and at every tap; later passes are unchanged.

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
        power, prefilter = _check_atrous_params(
            passes,
            kernel_size,
            sigma_spatial,
            sigma_depth,
            sigma_normal,
            sigma_luminance,
            variance_kernel_size,
            depth_step_power,
            prefilter_luminance,
        )
        scales = depth_scales(passes, power)  # rounded to float32 by the uniform's packing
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
            depth_view, normal_view = fr.guides.depth[b][1], fr.guides.normal[b][1]
            if prefilter:
                self._guide.record(encoder, x_view, depth_view, normal_view, fr.guide[b][1], W, H, C)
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
                        depth_scale=np.float32(scales[i]),
                        use_guide=int(prefilter and i == 0),
                    )
                )
                group = bind(
                    self.device,
                    self.pipeline,
                    {
                        "input_tex": x_view,
                        "depth_tex": depth_view,
                        "normal_tex": normal_view,
                        "variance_tex": v_view,
                        "output_tex": out_x[1],
                        "variance_out": out_v[1],
                        "params": params,
                        "guide_tex": fr.guide[b][1],
                    },
                )
                record_pass(encoder, "atrous_blur", self.pipeline, group, workgroups(W, H))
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


class _GuideFrames:
    """Per batch item: radiance in (rgba32float) and the guide out (r32float); the G-buffer; a readback."""

    def __init__(self, device, B: int, H: int, W: int) -> None:
        self.key = (B, H, W)
        self.guides = _GuideTextures(device, B, H, W)
        self.x_in = [create_texture(device, W, H, "rgba32float", _IN, "guide in") for _ in range(B)]
        self.out = [create_texture(device, W, H, "r32float", _OUT, "luminance guide") for _ in range(B)]
        self.readback = Readback(device, W, H, B, "r32float")


class TensorLuminanceGuide:
    """:func:`torch_ssgi.atrous.luminance_guide` on wgpu (``C <= 4``): the guide that
    :class:`TensorATrousFilter` computes on the GPU for pass 0 with ``prefilter_luminance=True``.

    float32 throughout; equal to the torch op within float32 rounding (the sums run in its order).

    Args:
        device: a ``wgpu.GPUDevice``; default :func:`torch_ssgi.wgpu.get_device`.

    Example:
        >>> import torch
        >>> from torch_ssgi.wgpu.atrous import TensorLuminanceGuide
        >>> x = torch.ones(1, 3, 4, 5); x[0, :, 1, 1] = 17.0          # one bright sample
        >>> d = torch.ones(1, 1, 4, 5); n = torch.zeros(1, 3, 4, 5); n[:, 2] = 1
        >>> TensorLuminanceGuide()(x, d, n)[0, 0, 1, 1].item()       # (17 * 4 + 12) / 16
        5.0
    """

    def __init__(self, device: wgpu.GPUDevice | None = None) -> None:
        self.device = device if device is not None else get_device()
        self._guide = _GuidePass(self.device)
        self._frames: _GuideFrames | None = None

    def __call__(
        self, radiance: Tensor, depth: Tensor, normal: Tensor, exclude: Tensor | None = None
    ) -> Tensor:
        """The guide ``(B, 1, H, W)`` of ``radiance`` ``(B, C <= 4, H, W)`` with ``depth`` ``(B, 1, H, W)``,
        ``normal`` ``(B, 3, H, W)`` and the optional bool ``exclude`` ``(B, 1, H, W)`` (pixels that give no
        weight, uploaded as depth ``inf`` as in :class:`TensorATrousFilter`); float32 (float64 for float64
        radiance, with float32's precision), on the device of ``radiance``."""
        check_blur_inputs(radiance, depth, normal)
        if exclude is not None:
            check_mask("exclude", exclude, radiance)
            depth = torch.where(exclude, math.inf, depth)
        _check_channels(radiance)
        check_texture_size(self.device, "radiance", radiance)
        B, C, H, W = radiance.shape
        if self._frames is None or self._frames.key != (B, H, W):
            self._frames = _GuideFrames(self.device, B, H, W)
        fr = self._frames
        queue = self.device.queue
        _upload_radiance(queue, fr.x_in, radiance)
        fr.guides.upload(queue, depth, normal)
        encoder = self.device.create_command_encoder(label="luminance guide")
        for b in range(B):
            views = (fr.x_in[b][1], fr.guides.depth[b][1], fr.guides.normal[b][1], fr.out[b][1])
            self._guide.record(encoder, *views, W, H, C)
        fr.readback.copy(encoder, [t for t, _ in fr.out])
        queue.submit([encoder.finish()])
        out = fr.readback.read().permute(0, 3, 1, 2).contiguous()
        return out.to(device=radiance.device, dtype=accumulation_dtype(radiance.dtype))
