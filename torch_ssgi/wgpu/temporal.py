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
from ._dispatch import PingPong, bind, check_views, history_pair, record_pass, workgroups

__all__ = ["HISTORY_FORMAT", "TemporalAccumulation"]

HISTORY_FORMAT = "rgba32float"


class TemporalAccumulation(PingPong):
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
        self._init_history_size(device, width, height)
        self.blend_factor = check_unit_interval("blend_factor", blend_factor)
        self.history_textures, self._history_views = history_pair(
            device, width, height, HISTORY_FORMAT, "history"
        )
        self._init_pipeline("temporal_accum", TEMPORAL_BINDINGS)

    @property
    def history_view(self) -> wgpu.GPUTextureView:
        """The history the next dispatch reads."""
        return self._history_views[self.read_index]

    @property
    def written_history_view(self) -> wgpu.GPUTextureView:
        """The history the next dispatch writes (the read one after :meth:`swap_history`)."""
        return self._history_views[self.write_index]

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

        The new history is read only after :meth:`swap_history` (see :class:`PingPong`).

        Args:
            encoder: a command encoder; the caller submits it.
            current_view: this frame, any float format, at least ``width x height``.
            output_view: an ``rgba16float`` storage view, at least ``width x height``.
            width, height: must equal the history size given at construction.
            timestamp_writes: optional ``ComputePassTimestampWrites`` for the pass.
        """
        width, height = self._check_history_size(width, height)
        check_views(width, height, current_view=current_view, output_view=output_view)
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
        record_pass(
            encoder, "temporal_accum", self._pipeline, group, workgroups(width, height), timestamp_writes
        )
        self._mark_written()

    def __repr__(self) -> str:
        return f"TemporalAccumulation({self.width}x{self.height}, blend_factor={self.blend_factor})"
