"""The seed's ``BilateralBlur`` host struct: pipeline + bind group layout, ``dispatch`` into an encoder.

Runs ``shaders/bilateral_blur.wgsl``, the twin of :func:`torch_ssgi.bilateral_blur` (same formula, same
hard-case policy: see :mod:`torch_ssgi.bilateral`). The output is ``rgba16float``; values beyond the
float16 range are clamped to +-65504 before the store, never written as inf.
"""

from __future__ import annotations

import numpy as np
import wgpu

from .._checks import check_non_negative, check_odd_size, check_positive
from ._bindings import BILATERAL_BINDINGS, BLUR_PARAMS
from ._dispatch import UniformCache, bind, check_device, check_views, record_pass, workgroups
from ._shaders import get_pipeline

__all__ = ["BLOCK", "BilateralBlur", "MAX_INT_POWER", "NORMAL_POW_FLOAT", "normal_power"]

#: ``(COLS, ROWS)``: the pixels one invocation blurs (``const COLS``/``ROWS`` in bilateral_blur.wgsl), so
#: a 16 x 16 workgroup covers ``16 COLS x 16 ROWS`` pixels.
BLOCK = (2, 4)

#: sigma_normal values that are integers in [1, MAX_INT_POWER] use repeated squaring, as the torch core.
MAX_INT_POWER = 1024
#: ``NORMAL_POWER`` of a sigma_normal that goes through ``pow()`` (see bilateral_blur.wgsl).
NORMAL_POW_FLOAT = 0xFFFFFFFF


def normal_power(sigma_normal: float) -> int:
    """The shader's ``NORMAL_POWER`` constant for ``sigma_normal``: 0, the integer exponent, or pow()."""
    if sigma_normal == 0.0:
        return 0
    if sigma_normal >= 1.0 and sigma_normal.is_integer() and sigma_normal <= MAX_INT_POWER:
        return int(sigma_normal)
    return NORMAL_POW_FLOAT


class BilateralBlur:
    """Edge-aware bilateral blur compute pass (the seed's struct).

    Textures: ``ssgi`` (``input_tex``) and ``normal`` any float format (RGB used), ``depth`` any float
    format (R used), bound as unfilterable float; ``output`` an ``rgba16float`` storage texture. The
    parameters are public attributes, read at each :meth:`dispatch`.

    Args:
        device: the ``wgpu.GPUDevice``.
        kernel_size: odd window size ``k >= 1`` (the seed: 5).
        sigma_spatial: spatial standard deviation in pixels, > 0 (the seed: 2.0).
        sigma_depth: depth scale of ``exp(-|dd| / sigma_depth)``, > 0 (the seed: 0.1).
        sigma_normal: exponent of the normal term, >= 0 (the seed: 16.0).

    Example:
        >>> import wgpu
        >>> from torch_ssgi.wgpu import BilateralBlur, get_device
        >>> device = get_device()
        >>> usage = wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.STORAGE_BINDING
        >>> def view(fmt):
        ...     return device.create_texture(size=(640, 360, 1), format=fmt, usage=usage).create_view()
        >>> ssgi, depth, normal = view("rgba16float"), view("r32float"), view("rgba32float")
        >>> output = view("rgba16float")
        >>> blur = BilateralBlur(device)
        >>> encoder = device.create_command_encoder()
        >>> blur.dispatch(encoder, ssgi, depth, normal, output, 640, 360)
        >>> device.queue.submit([encoder.finish()])
    """

    def __init__(
        self,
        device: wgpu.GPUDevice,
        kernel_size: int = 5,
        sigma_spatial: float = 2.0,
        sigma_depth: float = 0.1,
        sigma_normal: float = 16.0,
    ) -> None:
        self.device = check_device(device)
        self.kernel_size = kernel_size
        self.sigma_spatial = sigma_spatial
        self.sigma_depth = sigma_depth
        self.sigma_normal = sigma_normal
        self._params_bytes(1, 1)  # validates the parameters now
        _ = self._pipeline  # compiles the pipeline for the current sigma_normal now
        self._uniforms = UniformCache(device, "bilateral_blur params")

    @property
    def _pipeline(self):
        """The pipeline variant for the current ``sigma_normal`` and kernel radius (compiled once, cached)."""
        sn = check_non_negative("sigma_normal", self.sigma_normal)
        k = check_odd_size("kernel_size", self.kernel_size)
        constants = {"NORMAL_POWER": normal_power(sn), "RADIUS": k // 2}
        return get_pipeline(self.device, "bilateral_blur", BILATERAL_BINDINGS, constants)

    @property
    def bind_group_layout(self) -> wgpu.GPUBindGroupLayout:
        """The bind group layout (the same object for every pipeline variant)."""
        return self._pipeline.bind_group_layout

    @property
    def pipeline(self) -> wgpu.GPUComputePipeline:
        return self._pipeline.pipeline

    def _params_bytes(self, width: int, height: int) -> bytes:
        k = check_odd_size("kernel_size", self.kernel_size)
        ss = check_positive("sigma_spatial", self.sigma_spatial)
        sd = check_positive("sigma_depth", self.sigma_depth)
        sn = check_non_negative("sigma_normal", self.sigma_normal)
        return BLUR_PARAMS.pack(
            size=(width, height),
            radius=k // 2,
            sigma_spatial=ss,
            # float32(1 / sigma_depth), the factor the torch core multiplies depth by.
            inv_sigma_depth=np.float32(1.0 / sd),
            sigma_normal=sn,
        )

    def dispatch(
        self,
        encoder: wgpu.GPUCommandEncoder,
        ssgi_view: wgpu.GPUTextureView,
        depth_view: wgpu.GPUTextureView,
        normal_view: wgpu.GPUTextureView,
        output_view: wgpu.GPUTextureView,
        width: int,
        height: int,
        *,
        timestamp_writes: dict | None = None,
    ) -> None:
        """Records one blur of the ``width x height`` image into ``encoder`` (one compute pass).

        Args:
            encoder: a command encoder; the caller submits it.
            ssgi_view, depth_view, normal_view: inputs, each at least ``width x height``.
            output_view: an ``rgba16float`` storage view, at least ``width x height``.
            width, height: the image size; reads are clamped to it, pixels outside it are not written.
            timestamp_writes: optional ``ComputePassTimestampWrites`` for the pass (needs the
                ``timestamp-query`` feature).
        """
        width, height = check_views(
            width,
            height,
            ssgi_view=ssgi_view,
            depth_view=depth_view,
            normal_view=normal_view,
            output_view=output_view,
        )
        params = self._uniforms.get(self._params_bytes(width, height))
        pipeline = self._pipeline
        group = bind(
            self.device,
            pipeline,
            {
                "input_tex": ssgi_view,
                "depth_tex": depth_view,
                "normal_tex": normal_view,
                "output_tex": output_view,
                "params": params,
            },
        )
        grid = workgroups(width, height, *BLOCK)
        record_pass(encoder, "bilateral_blur", pipeline, group, grid, timestamp_writes)

    def __repr__(self) -> str:
        return (
            f"BilateralBlur(kernel_size={self.kernel_size}, sigma_spatial={self.sigma_spatial}, "
            f"sigma_depth={self.sigma_depth}, sigma_normal={self.sigma_normal})"
        )
