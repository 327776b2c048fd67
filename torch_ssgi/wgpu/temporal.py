"""The seed's ``TemporalAccumulation`` host struct: history textures A/B (ping-pong), pipeline, dispatch.

Runs ``shaders/temporal_accum.wgsl``, the twin of :class:`torch_ssgi.TemporalAccumulation` (same
per-pixel policy table: first frame, NaN/Inf samples; see :mod:`torch_ssgi.temporal`).

Design: the history stays in float32 as on the torch side (a float16 history stalls at alpha = 0.1), so
the two history textures are ``rgba32float`` and the shader writes the new history to one of them
(binding ``new_history_tex``) beside the user-facing ``rgba16float`` ``output_tex``. Output values beyond
the float16 range are clamped to +-65504 before the store, never written as inf. Because the history is
internal, :meth:`TemporalAccumulation.swap_history` takes no view: it flips which texture is read next.
"""

from __future__ import annotations

import wgpu

from .._checks import check_unit_interval
from ._bindings import TEMPORAL_BINDINGS, TEMPORAL_PARAMS
from ._dispatch import UniformCache, bind, check_size, check_view, workgroups
from ._shaders import get_pipeline
from ._transfer import create_texture

__all__ = ["HISTORY_FORMAT", "TemporalAccumulation"]

HISTORY_FORMAT = "rgba32float"


class TemporalAccumulation:
    """Temporal accumulation compute pass with two ping-pong history textures (the seed's struct).

    Frame N reads history A and writes history B; after :meth:`swap_history`, frame N+1 reads B and
    writes A. After construction or :meth:`reset` every history pixel is empty, so the first frame
    returns ``current`` (not ``0.1 * current``).

    Args:
        device: the ``wgpu.GPUDevice``.
        width, height: the history size; every dispatch must use it.
        blend_factor: weight of the current frame in [0, 1] (the seed: 0.1); a public attribute,
            checked at each :meth:`dispatch`.

    Attributes:
        history_textures: the two ``rgba32float`` textures ``(A, B)``.
        read_index: which of them the next dispatch reads (0 = A).
        frames_accumulated: frames made history by :meth:`swap_history` since construction or reset.

    Example:
        >>> import wgpu
        >>> from torch_ssgi.wgpu import TemporalAccumulation, get_device
        >>> device = get_device()
        >>> usage = wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.STORAGE_BINDING
        >>> def view(fmt):
        ...     return device.create_texture(size=(640, 360, 1), format=fmt, usage=usage).create_view()
        >>> current, output = view("rgba16float"), view("rgba16float")
        >>> temporal = TemporalAccumulation(device, 640, 360)
        >>> temporal.blend_factor = 0.1
        >>> encoder = device.create_command_encoder()
        >>> temporal.dispatch(encoder, current, output, 640, 360)
        >>> device.queue.submit([encoder.finish()])
        >>> temporal.swap_history()
        >>> temporal.read_index, temporal.frames_accumulated
        (1, 1)
    """

    def __init__(self, device: wgpu.GPUDevice, width: int, height: int, blend_factor: float = 0.1) -> None:
        if not isinstance(device, wgpu.GPUDevice):
            raise TypeError(f"device: expected a wgpu.GPUDevice, got {type(device).__name__}")
        self.device = device
        self.width, self.height = check_size(width, height)
        self.blend_factor = check_unit_interval("blend_factor", blend_factor)
        usage = (
            wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC
        )
        pairs = [create_texture(device, width, height, HISTORY_FORMAT, usage, f"history {n}") for n in "AB"]
        self.history_textures = tuple(t for t, _ in pairs)
        self._history_views = tuple(v for _, v in pairs)
        self._pipeline = get_pipeline(device, "temporal_accum", TEMPORAL_BINDINGS)
        self._uniforms = UniformCache(device, "temporal_accum params")
        self.reset()

    @property
    def bind_group_layout(self) -> wgpu.GPUBindGroupLayout:
        return self._pipeline.bind_group_layout

    @property
    def history_view(self) -> wgpu.GPUTextureView:
        """The history the next dispatch reads."""
        return self._history_views[self.read_index]

    @property
    def written_history_view(self) -> wgpu.GPUTextureView:
        """The history the next dispatch writes (the read one after :meth:`swap_history`)."""
        return self._history_views[1 - self.read_index]

    def reset(self) -> None:
        """Forgets the history: the next frame is treated as the first."""
        self.read_index = 0
        self.frames_accumulated = 0
        self._history_empty = True
        self._written = False

    def dispatch(
        self,
        encoder: wgpu.GPUCommandEncoder,
        current_view: wgpu.GPUTextureView,
        output_view: wgpu.GPUTextureView,
        width: int,
        height: int,
        *,
        timestamp_writes: dict | None = None,
    ) -> None:
        """Records one blend into ``encoder``: reads the history, writes ``output_view`` and the new history.

        The new history becomes the one read next only after :meth:`swap_history`; dispatching again
        before that recomputes the same frame.

        Args:
            encoder: a command encoder; the caller submits it.
            current_view: this frame, any float format, at least ``width x height``.
            output_view: an ``rgba16float`` storage view, at least ``width x height``.
            width, height: must equal the history size given at construction.
            timestamp_writes: optional ``ComputePassTimestampWrites`` for the pass.
        """
        width, height = check_size(width, height)
        if (width, height) != (self.width, self.height):
            raise ValueError(
                f"width, height: expected the history size {self.width}x{self.height}, got {width}x{height}"
            )
        check_view("current_view", current_view, width, height)
        check_view("output_view", output_view, width, height)
        blend = check_unit_interval("blend_factor", self.blend_factor)
        data = TEMPORAL_PARAMS.pack(
            size=(width, height), blend_factor=blend, history_empty=int(self._history_empty)
        )
        group = bind(
            self.device,
            self._pipeline,
            {
                "current_tex": current_view,
                "history_tex": self.history_view,
                "output_tex": output_view,
                "params": self._uniforms.get(data),
                "new_history_tex": self.written_history_view,
            },
        )
        kwargs = {"timestamp_writes": timestamp_writes} if timestamp_writes else {}
        compute = encoder.begin_compute_pass(label="temporal_accum", **kwargs)
        compute.set_pipeline(self._pipeline.pipeline)
        compute.set_bind_group(0, group)
        compute.dispatch_workgroups(*workgroups(width, height))
        compute.end()
        self._written = True

    def swap_history(self) -> None:
        """Flips the ping-pong: the history written by the last dispatch is the one read next."""
        if not self._written:
            raise RuntimeError("swap_history: no dispatch since construction, reset() or the last swap")
        self.read_index = 1 - self.read_index
        self._history_empty = False
        self._written = False
        self.frames_accumulated += 1

    def __repr__(self) -> str:
        return f"TemporalAccumulation({self.width}x{self.height}, blend_factor={self.blend_factor})"
