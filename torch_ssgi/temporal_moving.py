"""The moving mode's torch core: one frame in row tiles, eagerly or each tile through ``torch.compile``.

The per-pixel policy is :class:`torch_ssgi.TemporalAccumulation`'s (reprojection of
:mod:`torch_ssgi.reprojection`, clip box of :mod:`torch_ssgi.clamping`, history-length blend); the native
kernel (``torch_ssgi/native/temporal.cpp``) implements the same rules.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from ._finite import finite_pixels
from .clamping import clip_box, clip_history
from .reprojection import geometry_mask, reproject, unit_normals
from .temporal_slots import history_dtype, with_moments, write_buffer

#: Pixels per row tile of the moving mode. Its four row gathers per tile read the whole previous slot;
#: at 1920x1080 the compiled mode ran 145 ms with 64k-pixel tiles and 232 ms with 256k-pixel ones.
MOVING_TILE_PIXELS = 1 << 16


@torch.compiler.disable  # an eager tile loop: one opaque call under torch.compile (as in bilateral.py)
def _accumulate_moving(
    slot: Tensor | None,
    current: Tensor,
    motion: Tensor,
    depth: Tensor,
    normal: Tensor,
    blend_factor: float,
    cfg: dict,
    out_slot: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """One frame of the moving mode, in row tiles of about 64k pixels (reprojection gathers from the
    whole previous slot; the clip box reads a one-row halo), so temporaries stay tile-sized.

    ``slot`` is ``(B, K, H, W)``, contiguous (:func:`slot_channels`): radiance (0 where empty), with
    ``cfg["moments"]`` the luminance moments (0 where empty), history length (0 = empty), depth (NaN
    without geometry), unit normal. See :func:`reproject`. ``out_slot``, the ping-pong's other buffer, is
    overwritten with the new slot when its layout fits (at 1920x1080 a fresh 66 MB slot per frame cost
    ~16k page faults). Returns ``(output (B, C, H, W), new slot)``.
    """
    acc = history_dtype(current.dtype)
    B, C, H, W = current.shape
    cur = with_moments(current, cfg["moments"])
    G = cur.shape[1]
    valid = finite_pixels(cur)
    cur = torch.where(valid, cur, 0.0)
    rows_per_tile = min(H, max(1, MOVING_TILE_PIXELS // (W * B)))
    output = torch.empty((B, G, H, W), device=cur.device, dtype=acc)
    new_slot = write_buffer(out_slot, slot, (B, G + 5, H, W), acc, cur.device, torch.contiguous_format)
    if slot is not None:  # pixel-major for the taps' row gathers (the native kernel reads the planes)
        slot = slot.contiguous(memory_format=torch.channels_last)
    starts = list(range(0, H, rows_per_tile))
    if cfg["compiled"]:  # equal tiles, the last one overlapping its neighbour: one compiled graph
        starts = list(range(0, H - rows_per_tile, rows_per_tile)) + [H - rows_per_tile]
    for y0 in starts:
        y1 = min(H, y0 + rows_per_tile)
        out_t, slot_t = _moving_rows(slot, cur, valid, motion, depth, normal, blend_factor, cfg, y0, y1)
        if rows_per_tile >= H:
            output, new_slot = out_t, slot_t.contiguous()
        else:
            output[:, :, y0:y1] = out_t
            new_slot[:, :, y0:y1] = slot_t
    return output[:, :C].to(current.dtype), new_slot.detach()


_compiled_tile_fn: Callable | None = None


def _compiled_tile() -> Callable:
    """:func:`_moving_tile` through ``torch.compile`` (built on first use): its few hundred elementwise
    ops and four row gathers per tile fuse into a handful of loops."""
    global _compiled_tile_fn
    if _compiled_tile_fn is None:
        _compiled_tile_fn = torch.compile(_moving_tile, dynamic=False)
    return _compiled_tile_fn


def _halo_rows(t: Tensor, y0: int, y1: int) -> Tensor:
    """Rows ``[y0 - 1, y1 + 1)`` of ``t``, the rows outside the image replicated (a view inside it)."""
    H = t.shape[2]
    if y0 >= 1 and y1 < H:
        return t[:, :, y0 - 1 : y1 + 1]
    top = [t[:, :, :1]] if y0 == 0 else []
    bottom = [t[:, :, -1:]] if y1 == H else []
    return torch.cat(top + [t[:, :, max(0, y0 - 1) : min(H, y1 + 1)]] + bottom, dim=2)


def _moving_rows(slot, cur, valid, motion, depth, normal, blend_factor, cfg, y0, y1):
    """Rows ``[y0, y1)`` of the moving mode: ``(output, new slot rows)``; ``cur`` is sanitised, whole.

    Slices the tile (and the one-row halo the clip box reads) and runs :func:`_moving_tile` on it,
    eagerly or, with ``cfg["compiled"]``, through ``torch.compile``: the tile's inputs then have the
    same shapes and strides wherever it sits (the halo rows are copied), so one graph serves the frame.
    """
    rows = (slice(None), slice(None), slice(y0, y1))
    halo = tuple(_halo_rows(t, y0, y1).clone(memory_format=torch.contiguous_format) for t in (cur, valid))
    args = (slot, *halo, motion[rows], depth[rows], normal[rows])
    if cfg["compiled"] and slot is not None:  # the first frame (no history) runs eagerly: one graph
        row0 = torch.tensor(float(y0), dtype=cur.dtype, device=cur.device)
        return _compiled_tile()(*args, row0, blend_factor, cfg)
    return _moving_tile(*args, y0, blend_factor, cfg)


def _moving_tile(slot, cur_halo, valid_halo, motion, depth, normal, row0, blend_factor, cfg):
    """One row tile of the moving mode: ``(output, new slot rows)``.

    ``cur_halo``/``valid_halo`` hold the tile's rows plus one row above and below (replicated at the
    image border); ``motion``, ``depth``, ``normal`` the tile's rows; ``row0`` the tile's first row in the
    frame (an int, or a 0-dim tensor under ``torch.compile``); ``slot`` the whole previous slot.
    """
    acc = cur_halo.dtype
    C = cur_halo.shape[1]  # the values: the radiance, then the moments with cfg["moments"]
    n = C - 2 if cfg["moments"] else C  # the radiance: what the clip box clips
    h = cur_halo.shape[2] - 2
    cur_t, valid_t = cur_halo[:, :, 1 : h + 1], valid_halo[:, :, 1 : h + 1]
    unit = unit_normals(normal.to(acc))
    d = depth.to(acc)
    if slot is None:
        history = torch.full_like(cur_t, torch.nan)
        length = torch.zeros_like(d)
    else:
        history, length, _ = reproject(
            slot,
            C,
            motion,
            d,
            unit,
            depth_threshold=cfg["depth_threshold"],
            normal_threshold=cfg["normal_threshold"],
            row0=row0,
        )
    has_history = ~torch.isnan(history[:, :1])
    start = torch.where(has_history, history, cur_t)
    if cfg["clamp"]:
        space = cfg["clamp_space"]
        low, high = clip_box(cur_halo[:, :n], valid_halo, cfg["clamp_gamma"], space, rows=(1, h + 1))
        clipped = clip_history(start[:, :n], low, high, space)
        start = torch.cat([clipped, start[:, n:]], dim=1) if n < C else clipped
    if cfg["history_length"]:
        alpha = torch.clamp_min(1.0 / (length + 1.0), blend_factor)
    else:
        alpha = torch.full_like(length, blend_factor)
    blended = torch.lerp(start, cur_t, alpha)
    new_radiance = torch.where(valid_t, blended, history)
    new_length = torch.where(valid_t, (length + 1.0).clamp_max(cfg["max_history"]), length)
    stored_depth = torch.where(geometry_mask(d, unit), d, torch.nan)
    output = torch.nan_to_num(new_radiance, nan=0.0)  # empty pixels: 0 out, and 0 with length 0 in the slot
    return output, torch.cat([output, new_length, stored_depth, unit], dim=1)
