"""The moving mode's host struct: reprojected temporal accumulation with ping-pong float32 histories.

Runs ``shaders/temporal_reproject.wgsl``, the twin of the moving mode of
:class:`torch_ssgi.TemporalAccumulation` (``forward(current, motion=, depth=, normal=)``): bilinear
reprojection with per-tap disocclusion tests (:mod:`torch_ssgi.reprojection`), a per-pixel history
length, and YCoCg variance clipping (:mod:`torch_ssgi.clamping`).
The parameters and their defaults are the torch module's, checked by it.

State: two sets of three float32 textures, ping-ponged like the seed struct's history: ``history``
(``rgba32float``: the radiance, up to 4 channels, NaN in every channel = empty), ``aux`` (``rgba32float``:
the frame's depth, NaN where it had no geometry, and its unit normal) and ``length`` (``r32float``: the
history length). Five values per pixel beside the radiance do not fit one RGBA texel, and packing the
normal (octahedral, or ``z`` from ``x, y``) would change the normal test near its threshold, so the length
has its own texture. The pass writes four storage textures, the WebGPU default limit
(``maxStorageTexturesPerShaderStage = 4``). Only ``output_view`` is ``rgba16float``; its values are
clamped to +-65504 before the store, never written as inf.
"""

from __future__ import annotations

import wgpu

from .._checks import check_unit_interval
from ._bindings import REPROJECT_BINDINGS, REPROJECT_PARAMS
from ._dispatch import PingPong, bind, check_views, history_pair, record_pass, workgroups

__all__ = [
    "AUX_FORMAT",
    "HISTORY_FORMAT",
    "LENGTH_FORMAT",
    "MAX_CHANNELS",
    "ReprojectingTemporalAccumulation",
    "moving_options",
]

HISTORY_FORMAT = "rgba32float"
AUX_FORMAT = "rgba32float"
LENGTH_FORMAT = "r32float"
#: One RGBA texel of radiance per pixel.
MAX_CHANNELS = 4


def moving_options(blend_factor: float = 0.1, **options) -> tuple[float, dict]:
    """``(blend_factor, moving)`` as :class:`torch_ssgi.TemporalAccumulation` checks and stores them.

    The torch module is the one place that validates the moving mode's keyword arguments and holds their
    defaults; the wgpu classes take the same keywords and get the same errors.
    """
    from ..temporal import TemporalAccumulation

    ref = TemporalAccumulation(blend_factor, **options)
    return ref.blend_factor, dict(ref.moving)


def check_channels(name: str, channels: object) -> int:
    if isinstance(channels, bool) or not isinstance(channels, int) or not 1 <= channels <= MAX_CHANNELS:
        raise ValueError(
            f"{name}: the wgpu moving mode takes 1 to {MAX_CHANNELS} channels (one RGBA texel of history "
            f"per pixel), got {channels!r}; run C > 4 in torch (torch_ssgi.TemporalAccumulation)"
        )
    return channels


class ReprojectingTemporalAccumulation(PingPong):
    """Moving-mode temporal accumulation compute pass with ping-pong float32 histories.

    Frame N reads history set A and writes set B; after :meth:`swap_history`, frame N+1 reads B and
    writes A. After construction or :meth:`reset` the history is empty, so the first frame returns
    ``current`` and every pixel's history length becomes 1.

    Args:
        device: the ``wgpu.GPUDevice``.
        width, height: the history size; every dispatch must use it.
        blend_factor: weight of the current frame in [0, 1]; a public attribute, checked at each dispatch.
        channels: how many channels of the RGBA textures are radiance, 1 to 4 (3 enables the YCoCg box);
            the other channels of ``current_view`` must be zero.
        **options: the moving mode's keywords of :class:`torch_ssgi.TemporalAccumulation`
            (``history_length``, ``max_history``, ``clamp``, ``clamp_gamma``, ``clamp_space``,
            ``depth_threshold``, ``normal_threshold``), same defaults; stored in :attr:`moving`.

    Attributes:
        moving: the options dict (the torch module's ``moving``), read at each dispatch.
        history_textures, aux_textures, length_textures: the ping-pong pairs ``(A, B)``.
        read_index: which of each pair the next dispatch reads (0 = A).
        frames_accumulated: frames made history by :meth:`swap_history` since construction or reset.

    Example:
        >>> import wgpu
        >>> from torch_ssgi.wgpu import ReprojectingTemporalAccumulation, get_device
        >>> from torch_ssgi.wgpu._transfer import create_texture
        >>> device = get_device()
        >>> temporal = ReprojectingTemporalAccumulation(device, 8, 4, channels=3)
        >>> use = wgpu.TextureUsage
        >>> cur, motion, normal = (create_texture(device, 8, 4, "rgba32float", use.TEXTURE_BINDING)[1]
        ...                        for _ in range(3))
        >>> depth = create_texture(device, 8, 4, "r32float", use.TEXTURE_BINDING)[1]
        >>> out = create_texture(device, 8, 4, "rgba16float", use.STORAGE_BINDING | use.COPY_SRC)[1]
        >>> encoder = device.create_command_encoder()
        >>> temporal.dispatch(encoder, cur, motion, depth, normal, out, 8, 4)
        >>> device.queue.submit([encoder.finish()]); temporal.swap_history()
        >>> temporal.frames_accumulated
        1
    """

    def __init__(
        self,
        device: wgpu.GPUDevice,
        width: int,
        height: int,
        blend_factor: float = 0.1,
        *,
        channels: int = 3,
        **options,
    ) -> None:
        self._init_history_size(device, width, height)
        self.channels = check_channels("channels", channels)
        self.blend_factor, self.moving = moving_options(blend_factor, **options)
        size = (device, width, height)
        self.history_textures, self._history_views = history_pair(*size, HISTORY_FORMAT, "reproject history")
        self.aux_textures, self._aux_views = history_pair(*size, AUX_FORMAT, "reproject aux")
        self.length_textures, self._length_views = history_pair(*size, LENGTH_FORMAT, "reproject length")
        self._init_pipeline("temporal_reproject", REPROJECT_BINDINGS)

    def _params(self, width: int, height: int) -> bytes:
        m = self.moving
        channels = check_channels("channels", self.channels)
        return REPROJECT_PARAMS.pack(
            size=(width, height),
            blend_factor=check_unit_interval("blend_factor", self.blend_factor),
            history_empty=int(self._history_empty),
            history_length=int(bool(m["history_length"])),
            max_history=float(m["max_history"]),
            clamp_history=int(bool(m["clamp"])),
            clamp_gamma=m["clamp_gamma"],
            ycocg=int(m["clamp_space"] == "ycocg"),
            depth_threshold=m["depth_threshold"],
            normal_threshold=m["normal_threshold"],
            channels=channels,
        )

    def dispatch(
        self,
        encoder: wgpu.GPUCommandEncoder,
        current_view: wgpu.GPUTextureView,
        motion_view: wgpu.GPUTextureView,
        depth_view: wgpu.GPUTextureView,
        normal_view: wgpu.GPUTextureView,
        output_view: wgpu.GPUTextureView,
        width: int,
        height: int,
        *,
        timestamp_writes: dict | None = None,
    ) -> None:
        """Records one frame into ``encoder``: reprojects the history, writes the output and the new history.

        As in every ping-pong pass (:class:`PingPong`), the history written here is read from the next
        :meth:`swap_history` on.

        Args:
            encoder: a command encoder; the caller submits it.
            current_view: this frame, radiance in the first :attr:`channels` channels, the rest 0.
            motion_view: backward motion in pixels in RG (``prev_pixel = pixel + motion``), float32 format.
            depth_view: linear depth in R; normal_view: normals in RGB (any length), float32 formats.
            output_view: an ``rgba16float`` storage view.
            width, height: must equal the history size given at construction; every view at least as large.
            timestamp_writes: optional ``ComputePassTimestampWrites`` for the pass.
        """
        width, height = self._check_history_size(width, height)
        check_views(
            width,
            height,
            current_view=current_view,
            motion_view=motion_view,
            depth_view=depth_view,
            normal_view=normal_view,
            output_view=output_view,
        )
        read, write = self.read_index, self.write_index
        group = bind(
            self.device,
            self._pipeline,
            {
                "current_tex": current_view,
                "motion_tex": motion_view,
                "depth_tex": depth_view,
                "normal_tex": normal_view,
                "prev_history_tex": self._history_views[read],
                "prev_aux_tex": self._aux_views[read],
                "prev_length_tex": self._length_views[read],
                "output_tex": output_view,
                "params": self._uniforms.get(self._params(width, height)),
                "history_out": self._history_views[write],
                "aux_out": self._aux_views[write],
                "length_out": self._length_views[write],
            },
        )
        grid = workgroups(width, height)
        record_pass(encoder, "temporal_reproject", self._pipeline, group, grid, timestamp_writes)
        self._mark_written()

    def __repr__(self) -> str:
        m = self.moving
        return (
            f"ReprojectingTemporalAccumulation({self.width}x{self.height}, channels={self.channels}, "
            f"blend_factor={self.blend_factor}, history_length={m['history_length']}, clamp={m['clamp']})"
        )
