"""Argument checks and helpers shared by the pass classes."""

from __future__ import annotations

import wgpu

from ._shaders import get_pipeline
from ._transfer import create_texture

WORKGROUP = 16  # @workgroup_size(16, 16) in every pass


def check_view(name: str, view: object, width: int, height: int) -> wgpu.GPUTextureView:
    """``view`` is a texture view at least ``width x height``."""
    if not isinstance(view, wgpu.GPUTextureView):
        raise TypeError(f"{name}: expected a wgpu.GPUTextureView, got {type(view).__name__}")
    w, h = view.size[:2]
    if w < width or h < height:
        raise ValueError(f"{name}: expected a texture of at least {width}x{height}, got {w}x{h}")
    return view


def check_size(width: object, height: object) -> tuple[int, int]:
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
    return width, height  # type: ignore[return-value]


def check_device(device: object) -> wgpu.GPUDevice:
    if not isinstance(device, wgpu.GPUDevice):
        raise TypeError(f"device: expected a wgpu.GPUDevice, got {type(device).__name__}")
    return device


def check_views(width: object, height: object, **views: object) -> tuple[int, int]:
    """Checks the size, then every ``name=view`` (in the given order) against it; returns the size."""
    width, height = check_size(width, height)
    for name, view in views.items():
        check_view(name, view, width, height)
    return width, height


def workgroups(width: int, height: int, cols: int = 1, rows: int = 1) -> tuple[int, int]:
    """Workgroups covering ``width x height`` with 16 x 16 invocations each, one block of ``cols x rows``
    pixels per invocation (one pixel in every pass but the blur)."""
    return -(-width // (WORKGROUP * cols)), -(-height // (WORKGROUP * rows))


class UniformCache:
    """One uniform buffer per distinct parameter block, created once and never rewritten.

    A buffer is never updated in place, so several dispatches recorded into one encoder with different
    parameters each see their own values (``queue.write_buffer`` would apply before the whole submit).
    """

    def __init__(self, device: wgpu.GPUDevice, label: str, max_entries: int = 64) -> None:
        self.device, self.label, self.max_entries = device, label, max_entries
        self._buffers: dict[bytes, wgpu.GPUBuffer] = {}

    def get(self, data: bytes) -> wgpu.GPUBuffer:
        buffer = self._buffers.get(data)
        if buffer is None:
            if len(self._buffers) >= self.max_entries:
                # Drop the oldest; an encoder that still references it keeps it alive.
                self._buffers.pop(next(iter(self._buffers)))
            buffer = self.device.create_buffer_with_data(
                label=self.label, data=data, usage=wgpu.BufferUsage.UNIFORM
            )
            self._buffers[data] = buffer
        return buffer


def bind(device, pipeline, resources: dict[str, object]) -> wgpu.GPUBindGroup:
    """A bind group from ``{binding name: view or buffer}``, indices taken from the pipeline's table."""
    entries = []
    for b in pipeline.bindings:
        res = resources[b.name]
        if b.address_space == "uniform":
            res = {"buffer": res, "offset": 0, "size": res.size}
        entries.append({"binding": b.index, "resource": res})
    return device.create_bind_group(layout=pipeline.bind_group_layout, entries=entries)


def record_pass(
    encoder: wgpu.GPUCommandEncoder,
    label: str,
    pipeline,
    group: wgpu.GPUBindGroup,
    grid: tuple[int, int],
    timestamp_writes: dict | None = None,
) -> None:
    """Records one compute pass: ``pipeline`` (a ``_shaders.Pipeline``) with bind group 0 over ``grid``
    workgroups; ``timestamp_writes`` optional (``ComputePassTimestampWrites``)."""
    kwargs = {"timestamp_writes": timestamp_writes} if timestamp_writes else {}
    compute = encoder.begin_compute_pass(label=label, **kwargs)
    compute.set_pipeline(pipeline.pipeline)
    compute.set_bind_group(0, group)
    compute.dispatch_workgroups(*grid)
    compute.end()


def history_pair(device: wgpu.GPUDevice, width: int, height: int, texture_format: str, label: str):
    """Two history textures A/B (sampled, storage, copy source) and their views: ``((A, B), (vA, vB))``."""
    usage = wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.STORAGE_BINDING | wgpu.TextureUsage.COPY_SRC
    made = [create_texture(device, width, height, texture_format, usage, f"{label} {n}") for n in "AB"]
    return tuple(t for t, _ in made), tuple(v for _, v in made)


class PingPong:
    """The ping-pong bookkeeping of a pass with history textures A/B (the seed's ``swap_history``).

    Frame N reads set ``read_index`` and writes the other; :meth:`swap_history` flips them once a dispatch
    has written; dispatching again before that recomputes the same frame. After construction or
    :meth:`reset` the history is empty. Subclasses call :meth:`_init_history_size` (``device``, ``width``,
    ``height``: the history size) and :meth:`_init_pipeline` when built, and :meth:`_check_history_size`
    and :meth:`_mark_written` in each dispatch.
    """

    device: wgpu.GPUDevice
    width: int
    height: int

    def _init_history_size(self, device: object, width: object, height: object) -> None:
        self.device = check_device(device)
        self.width, self.height = check_size(width, height)

    def _init_pipeline(self, name: str, bindings) -> None:
        """The pass's pipeline and uniform buffers, then an empty history (:meth:`reset`)."""
        self._pipeline = get_pipeline(self.device, name, bindings)
        self._uniforms = UniformCache(self.device, f"{name} params")
        self.reset()

    @property
    def bind_group_layout(self) -> wgpu.GPUBindGroupLayout:
        return self._pipeline.bind_group_layout

    def reset(self) -> None:
        """Forgets the history: the next frame is treated as the first."""
        self.read_index = 0
        self.frames_accumulated = 0
        self._history_empty = True
        self._written = False

    @property
    def write_index(self) -> int:
        """Which texture of each pair the next dispatch writes."""
        return 1 - self.read_index

    def _check_history_size(self, width: object, height: object) -> tuple[int, int]:
        width, height = check_size(width, height)
        if (width, height) != (self.width, self.height):
            raise ValueError(
                f"width, height: expected the history size {self.width}x{self.height}, got {width}x{height}"
            )
        return width, height

    def _mark_written(self) -> None:
        self._written = True

    def swap_history(self) -> None:
        """Flips the ping-pong: the history written by the last dispatch is the one read next."""
        if not self._written:
            raise RuntimeError("swap_history: no dispatch since construction, reset() or the last swap")
        self.read_index = 1 - self.read_index
        self._history_empty = False
        self._written = False
        self.frames_accumulated += 1
