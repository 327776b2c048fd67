"""Argument checks and helpers shared by the pass classes."""

from __future__ import annotations

import wgpu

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


def workgroups(width: int, height: int) -> tuple[int, int]:
    """Workgroups covering ``width x height`` with 16 x 16 invocations each."""
    return -(-width // WORKGROUP), -(-height // WORKGROUP)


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
