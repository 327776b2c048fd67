"""Tensor <-> texture transfer: packing to RGBA, uploads, and padded-row readback.

Layout rules that bite:

* ``copy_texture_to_buffer`` needs ``bytes_per_row`` to be a multiple of 256
  (``COPY_BYTES_PER_ROW_ALIGNMENT``), so readback rows are padded and the padding is stripped on the host
  (any width works).
* ``queue.write_texture`` has no such rule, but it copies the data into a staging buffer of its own on
  every call. The runners' uploads go through :class:`StagedUpload` instead: a persistent ``MAP_WRITE``
  buffer (rows padded like readback rows) that the packing writes straight into, then
  ``copy_buffer_to_texture``. That saves one full copy of every input per call (at 1920x1080 the blur's
  74 MB of inputs, ~9 ms here).
* Textures hold 1 or 4 channels; a ``(B, C, H, W)`` tensor becomes ``B * ceil(C / 4)`` RGBA slices, channel
  ``c`` in slice ``(b, c // 4)``, channel ``c % 4``, the missing channels of the last group zero. To keep the
  torch per-*pixel* policy (a pixel is invalid when any of its channels is not finite), a pixel with a
  non-finite channel is set to NaN in every slice of every group.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import TypeVar

import numpy as np
import torch
import wgpu
from torch import Tensor

__all__ = [
    "COPY_BYTES_PER_ROW_ALIGNMENT",
    "Readback",
    "StagedUpload",
    "create_texture",
    "mark_invalid_pixels",
    "pack_rgba",
    "padded_bytes_per_row",
    "to_host_float32",
    "unpack_rgba",
    "upload",
]

T = TypeVar("T")

COPY_BYTES_PER_ROW_ALIGNMENT = 256
_BYTES_PER_TEXEL = {"r32float": 4, "rgba16float": 8, "rgba32float": 16}
_NUMPY = {"r32float": np.float32, "rgba16float": np.float16, "rgba32float": np.float32}
#: Fill uploads straight into the mapped memory where wgpu-py exposes it (tests switch it off to cover
#: the ``write_mapped`` fallback).
USE_MAPPED_RANGE = True


def padded_bytes_per_row(width: int, texture_format: str) -> int:
    """Row pitch of a readback buffer: ``width`` texels rounded up to a multiple of 256 bytes."""
    row = width * _BYTES_PER_TEXEL[texture_format]
    return -(-row // COPY_BYTES_PER_ROW_ALIGNMENT) * COPY_BYTES_PER_ROW_ALIGNMENT


def create_texture(
    device: wgpu.GPUDevice, width: int, height: int, texture_format: str, usage: int, label=""
):
    """A 2-D texture and its default view."""
    texture = device.create_texture(
        label=label, size=(width, height, 1), format=texture_format, usage=usage, dimension="2d"
    )
    return texture, texture.create_view()


def upload(queue: wgpu.GPUQueue, texture: wgpu.GPUTexture, array: np.ndarray) -> None:
    """Writes a C-contiguous ``(H, W)`` or ``(H, W, 4)`` array into ``texture`` (tight rows)."""
    height, width = array.shape[:2]
    queue.write_texture(
        {"texture": texture, "mip_level": 0, "origin": (0, 0, 0)},
        array,
        {"offset": 0, "bytes_per_row": array.strides[0], "rows_per_image": height},
        (width, height, 1),
    )


def to_host_float32(x: Tensor) -> Tensor:
    """``x`` on the CPU in float32 (float16 stays float16: rgba16float textures take it as it is)."""
    x = x.detach()
    return x.to(device="cpu", dtype=torch.float16 if x.dtype == torch.float16 else torch.float32)


def mark_invalid_pixels(x: Tensor) -> Tensor:
    """Sets every channel of a pixel to NaN when any of its channels is not finite, ``(B, C, H, W)``.

    A finite total sum proves every element finite (one cheap reduction, the common case); otherwise (a
    non-finite element, or finite values whose sum overflows) the exact per-pixel test runs.
    """
    if bool(torch.isfinite(x.sum())):
        return x
    valid = torch.isfinite(x).all(dim=1, keepdim=True)
    return x if bool(valid.all()) else torch.where(valid, x, torch.nan)


def pack_rgba(x: Tensor, out: Tensor | None = None) -> Tensor:
    """Packs ``(B, C, H, W)`` into RGBA slices ``(B, G, H, W, 4)``, ``G = ceil(C / 4)``, contiguous.

    Args:
        x: the tensor, on the CPU.
        out: an optional ``(B, G, H, W, 4)`` buffer of ``x``'s dtype to reuse; its padding channels must
            be zero (they are never written).

    Returns:
        The packed tensor (``out`` when given); slice ``[b, g]`` is one texture's ``(H, W, 4)`` texels.
    """
    B, C, H, W = x.shape
    G = math.ceil(C / 4)
    if out is None:
        out = x.new_zeros((B, G, H, W, 4))
    for g in range(G):
        c0, c1 = 4 * g, min(C, 4 * g + 4)
        out[:, g, :, :, : c1 - c0].copy_(x[:, c0:c1].permute(0, 2, 3, 1))
    return out


def unpack_rgba(packed: Tensor, channels: int) -> Tensor:
    """Inverse of :func:`pack_rgba`: ``(B, G, H, W, 4)`` -> ``(B, channels, H, W)`` (a new tensor)."""
    B, G, H, W, _ = packed.shape
    return packed.permute(0, 1, 4, 2, 3).reshape(B, G * 4, H, W)[:, :channels].contiguous()


class _SliceBuffer:
    """A buffer holding ``count`` same-size texture slices with 256-byte-aligned rows (``slice(i)``)."""

    def __init__(
        self, device, width: int, height: int, count: int, texture_format: str, label: str, usage: int
    ):
        self.width, self.height, self.count, self.format = width, height, count, texture_format
        self.bytes_per_row = padded_bytes_per_row(width, texture_format)
        self.slice_bytes = self.bytes_per_row * height
        self.buffer = device.create_buffer(
            label=label,
            size=self.slice_bytes * count,
            usage=usage,
            mapped_at_creation=bool(usage & wgpu.BufferUsage.MAP_WRITE),
        )

    def slice(self, i: int) -> dict:
        """The buffer side of a texture copy for slice ``i``."""
        return {
            "buffer": self.buffer,
            "offset": i * self.slice_bytes,
            "bytes_per_row": self.bytes_per_row,
            "rows_per_image": self.height,
        }

    def extent(self) -> tuple[int, int, int]:
        return (self.width, self.height, 1)


class StagedUpload(_SliceBuffer):
    """A mappable buffer that feeds ``count`` same-size textures, filled in place from torch.

    Args:
        device: the wgpu device.
        width, height: the texture size.
        count: how many textures one upload fills.
        texture_format: their format (``"r32float"``, ``"rgba16float"`` or ``"rgba32float"``).

    The buffer is created mapped (zero-filled) and keeps its contents between maps (WebGPU maps a
    ``MAP_WRITE`` buffer with its current contents), so channels that a fill never writes, such as the
    zero padding channels of RGBA packing, stay zero. Where wgpu-py exposes the mapped memory
    (``_experimental_get_mapped_range``, wgpu-py 0.2x-0.3x) the fill writes into it directly; otherwise
    into a host tensor of the same layout that ``write_mapped`` copies over.
    """

    def __init__(self, device: wgpu.GPUDevice, width: int, height: int, count: int, texture_format: str):
        usage = wgpu.BufferUsage.MAP_WRITE | wgpu.BufferUsage.COPY_SRC
        super().__init__(device, width, height, count, texture_format, "torch_ssgi upload", usage)
        self.buffer.unmap()  # created mapped, so zero-filled
        self._dtype = torch.float16 if _NUMPY[texture_format] is np.float16 else torch.float32
        self._item = 2 if self._dtype == torch.float16 else 4
        self._direct = USE_MAPPED_RANGE and hasattr(self.buffer, "_experimental_get_mapped_range")
        self._host = (
            None if self._direct else torch.zeros(self.slice_bytes * count // self._item, dtype=self._dtype)
        )

    def _texels(self, flat: Tensor) -> Tensor:
        """``(count, H, W, texels)`` view of a flat tensor in the buffer's padded-row layout."""
        texels = _BYTES_PER_TEXEL[self.format] // self._item
        rows = flat.view(self.count, self.height, self.bytes_per_row // self._item)
        return rows[:, :, : self.width * texels].unflatten(2, (self.width, texels))

    def write(self, fill: Callable[[Tensor], None]) -> None:
        """Maps the buffer, calls ``fill(texels)`` with a writable ``(count, H, W, texels)`` view, unmaps.

        The view is only valid inside ``fill``: the memory goes at unmap.
        """
        self.buffer.map_sync(wgpu.MapMode.WRITE)
        try:
            if self._direct:
                memory = self.buffer._experimental_get_mapped_range(0, self.buffer.size)
                fill(self._texels(torch.frombuffer(memory, dtype=self._dtype)))
                del memory
            else:
                fill(self._texels(self._host))
                self.buffer.write_mapped(self._host.numpy())
        finally:
            self.buffer.unmap()

    def copy(self, encoder: wgpu.GPUCommandEncoder, textures) -> None:
        """Records the copies of the buffer into ``textures`` (``count`` of them)."""
        for i, texture in enumerate(textures):
            encoder.copy_buffer_to_texture(
                self.slice(i), {"texture": texture, "mip_level": 0, "origin": (0, 0, 0)}, self.extent()
            )

    def upload(self, device: wgpu.GPUDevice, textures, fill: Callable[[Tensor], None]) -> None:
        """:meth:`write` then submit the copies into ``textures`` (ordered before later submits)."""
        self.write(fill)
        encoder = device.create_command_encoder(label="torch_ssgi upload")
        self.copy(encoder, textures)
        device.queue.submit([encoder.finish()])


class Readback(_SliceBuffer):
    """A mappable buffer that receives ``count`` same-size textures, with padded rows.

    Args:
        device: the wgpu device.
        width, height: the texture size.
        count: how many textures one readback holds.
        texture_format: their format (``"rgba16float"`` by default, the passes' output).
    """

    def __init__(
        self, device: wgpu.GPUDevice, width: int, height: int, count: int, texture_format="rgba16float"
    ):
        usage = wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.MAP_READ
        super().__init__(device, width, height, count, texture_format, "torch_ssgi readback", usage)

    def copy(self, encoder: wgpu.GPUCommandEncoder, textures) -> None:
        """Records the copies of ``textures`` (``count`` of them) into the buffer."""
        for i, texture in enumerate(textures):
            encoder.copy_texture_to_buffer(
                {"texture": texture, "mip_level": 0, "origin": (0, 0, 0)}, self.slice(i), self.extent()
            )

    def read(self) -> Tensor:
        """Waits for the copies and returns ``(count, H, W, texels)`` as a new CPU tensor.

        Mapping the buffer is the wait: it returns once the submitted work that writes it has finished.
        """
        return self.read_into(lambda texels: texels.clone())  # a copy: the mapped memory goes at unmap

    def read_into(self, consume: Callable[[Tensor], T]) -> T:
        """Waits for the copies and returns ``consume(texels)``, ``texels`` a ``(count, H, W, texels)``
        view of the mapped memory (row padding stripped by strides, nothing copied).

        ``consume`` must copy what it keeps and never write to the view: the memory goes at unmap. Copying
        straight from it into the caller's layout and dtype saves the intermediate copies of
        :meth:`read` (at 1920x1080 a readback to float32 planes went from ~40 ms to ~8 ms here).
        """
        self.buffer.map_sync(wgpu.MapMode.READ)
        try:
            raw = np.frombuffer(self.buffer.read_mapped(copy=False), dtype=_NUMPY[self.format])
            texels = _BYTES_PER_TEXEL[self.format] // raw.itemsize
            rows = raw.reshape(self.count, self.height, self.bytes_per_row // raw.itemsize)
            tight = rows[:, :, : self.width * texels].reshape(self.count, self.height, self.width, texels)
            with warnings.catch_warnings():
                # The mapped memory is read-only; consume only reads it.
                warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
                view = torch.from_numpy(tight)
            return consume(view)
        finally:
            self.buffer.unmap()
