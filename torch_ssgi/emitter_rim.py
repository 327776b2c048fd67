"""A directly visible light and its rim, filtered among themselves: the quality preset's emitter policy.

A path tracer's pixel on a light's edge averages samples that hit the light (``L``) and samples that hit the
surface beside it, so at 2 spp it holds ``0``, ``L/2`` or ``L`` where the reference holds ``c L`` for the
pixel's coverage ``c``. Those pixels, on both sides of the edge that
:func:`torch_ssgi.emitters.find_emitters` draws, carry most of a frame's linear HDR error. Kept raw they
keep it; filtered with the room they smear the light onto the ceiling and are themselves pulled to the
ceiling's value. The policy here: the *segment* ``S`` (:func:`emitter_segment`) = the emitter mask and the
pixels of its ring (the mask dilated by ``rim`` pixels, less the mask) that lie within ``reach`` pixels of
*coverage evidence*, a bright ring pixel (:func:`torch_ssgi.emitters.bright_at`: a hit on the light beside
it that the mask did not take); ``S`` is kept out of the room's filter (``atrous_filter(exclude=S)``), and
its own pixels are filtered among themselves only (:func:`filter_among`): one pass of the seed's weight
(Gaussian of the tap, depth and normal terms, no luminance term) over the ``k x k`` window, every tap
outside ``S`` weighted 0. Along a light's edge the neighbours share the edge's coverage, so their average is
close to ``c L``, and no light reaches a pixel outside ``S``. An edge without evidence (all-or-nothing, as
the simulator's, or pixel-aligned) has nothing to average: its ring stays out and the light is filtered
among its own, flat, pixels. On the real renders the rim took the linear HDR PSNR above the seed blur's
for a small loss of display PSNR on the brightest light (``benchmarks/results/real_renders.md``).

:func:`filter_among` is :func:`torch_ssgi.atrous.atrous_filter` with ``exclude=~S`` and one pass, run on
the ``TILE``-sized tiles that hold a pixel of ``S`` (one batch, each with the window's reach around it), so
it costs nothing on a frame without lights and follows every path of the a-trous filter (torch, native;
the WGSL twin takes the same ``exclude``). The
dilation is sparse (a light is ~1% of a frame). Pixels outside ``S`` come back unchanged. Not
differentiable through the mask (a bool); differentiable in ``radiance`` as the a-trous filter is.

:func:`find_segment` (the pipeline's call, :meth:`FilterAmong.find`) gives the emitter mask, ``S`` and its
bounding box in one call: the frame's level computed once, and on the CPU one pass of the C++ emitter kernel
(``native/emitters.cpp``: the ring and its evidence built on the mask's box), the same masks bit for bit
as :func:`torch_ssgi.emitters.find_emitters` followed by :meth:`FilterAmong.segment`. The box lets the
filter skip looking for ``S``; an empty ``S`` lets the pipeline exclude nothing.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn

from ._checks import check_odd_size
from .atrous import atrous_filter
from .bilateral import _needs_grad, check_blur_inputs, check_blur_params
from .emitters import (
    EMITTER_RATIO,
    EMITTER_TOLERANCE,
    MIN_EMITTER_NEIGHBOURS,
    FindEmitters,
    _check_params,
    _stride,
    bright_and_emitters,
    bright_at,
    check_mask,
    emitters_path,
)
from .strategy import AUTO, NATIVE, native_op

__all__ = [
    "EMITTER_RIM",
    "EVIDENCE_REACH",
    "TILE",
    "EmitterSegment",
    "FilterAmong",
    "emitter_segment",
    "filter_among",
    "find_segment",
]

#: Default ``rim``: pixels around a found light that join its segment (its edge pixels' other side).
EMITTER_RIM = 1
#: Default ``reach``: a bright pixel of a light's ring lets the ring within this many pixels join it.
EVIDENCE_REACH = 8
#: Tile side of :func:`filter_among`'s sparse pass (tiles holding a segment pixel are filtered).
TILE = 32


def _check_rim(rim: object) -> int:
    if isinstance(rim, bool) or not isinstance(rim, int) or rim < 0:
        raise ValueError(f"rim: expected an int >= 0, got {rim!r}")
    return rim


def _box(mask: Tensor, reach: int) -> tuple[int, int, int, int] | None:
    """``(y0, y1, x0, x1)``: the bounding box of ``mask`` ``(B, 1, H, W)`` over the batch, grown by ``reach``
    and clipped to the image; None when the mask is empty."""
    H, W = mask.shape[2], mask.shape[3]
    rows = mask.any(dim=3).any(dim=0).view(H).nonzero()
    if rows.numel() == 0:
        return None
    cols = mask.any(dim=2).any(dim=0).view(W).nonzero()
    y0, y1 = int(rows[0]), int(rows[-1]) + 1
    x0, x1 = int(cols[0]), int(cols[-1]) + 1
    return max(0, y0 - reach), min(H, y1 + reach), max(0, x0 - reach), min(W, x1 + reach)


def _dilate(mask: Tensor, r: int) -> Tensor:
    """``mask`` dilated by a ``(2 r + 1)^2`` square (clipped to the image), sparse and separable: each
    set pixel marks its row window, then each of those its column window."""
    out = mask.clone()
    if r == 0:
        return out
    H, W = mask.shape[2], mask.shape[3]
    flat = out.view(-1)  # a clone is contiguous
    for axis in (3, 2):
        b, _, y, x = out.nonzero(as_tuple=True)
        for o in range(-r, r + 1):
            if o == 0:
                continue
            qy, qx = (y, x + o) if axis == 3 else (y + o, x)
            ok = (qy >= 0) & (qy < H) & (qx >= 0) & (qx < W)
            flat[((b * H + qy) * W + qx)[ok]] = True
    return out


def _check_box(box: object, segment: Tensor) -> tuple[int, int, int, int]:
    """A non-empty ``(y0, y1, x0, x1)`` inside ``segment``'s image."""
    H, W = segment.shape[-2], segment.shape[-1]
    ok = isinstance(box, tuple) and len(box) == 4 and all(isinstance(v, int) for v in box)
    if not ok or not (0 <= box[0] < box[1] <= H and 0 <= box[2] < box[3] <= W):
        raise ValueError(
            f"box: expected a non-empty (y0, y1, x0, x1) inside the image ({H}x{W}), got {box!r}"
        )
    return box


def _check_mask4(name: str, mask: object) -> Tensor:
    if not isinstance(mask, Tensor) or mask.dtype != torch.bool or mask.dim() != 4 or mask.shape[1] != 1:
        got = f"{mask.dtype} {tuple(mask.shape)}" if isinstance(mask, Tensor) else type(mask).__name__
        raise ValueError(f"{name}: expected a bool tensor of shape (B, 1, H, W), got {got}")
    return mask


def emitter_segment(
    mask: Tensor, rim: int = EMITTER_RIM, bright: Tensor | None = None, reach: int = EVIDENCE_REACH
) -> Tensor:
    """The segment ``S`` of the module docstring: ``mask`` and the pixels of its ``rim`` that join it.

    The ring ``R`` = ``mask`` dilated by ``rim`` pixels (a ``(2 rim + 1)^2`` square), less ``mask``. Without
    ``bright``, ``S = mask | R``. With it (the bright pixels: :func:`torch_ssgi.emitters.bright_at` of the
    ring), ``S = mask | (R & near)``, ``near`` the pixels within ``reach`` (a square) of a bright pixel of
    ``R``: a light's rim joins where it shows sub-pixel coverage, hits beside the light that are not part
    of it; an edge with none (all-or-nothing, e.g. pixel-aligned) keeps the light to itself.

    Args:
        mask: ``(B, 1, H, W)`` bool, e.g. :func:`torch_ssgi.emitters.find_emitters`.
        rim: pixels of dilation, >= 0 (0: the mask itself).
        bright: optional ``(B, 1, H, W)`` bool, same shape: the coverage evidence (read on ``R`` only).
        reach: how far (pixels, a square) a bright ring pixel lets the ring join, >= 0.

    Returns:
        ``(B, 1, H, W)`` bool, a new tensor.

    Example:
        >>> import torch
        >>> m = torch.zeros(1, 1, 5, 6, dtype=torch.bool); m[0, 0, 2, 2] = True
        >>> int(emitter_segment(m).sum()), int(emitter_segment(m, rim=0).sum())
        (9, 1)
        >>> hit = torch.zeros_like(m); hit[0, 0, 1, 1] = True
        >>> none = torch.zeros_like(m)
        >>> int(emitter_segment(m, bright=none).sum()), int(emitter_segment(m, bright=hit).sum())
        (1, 9)
    """
    _check_mask4("mask", mask)
    rim = _check_rim(rim)
    grown = _dilate(mask, rim)
    if bright is None:
        return grown
    _check_mask4("bright", bright)
    if bright.shape != mask.shape:
        raise ValueError(
            f"bright: expected shape {tuple(mask.shape)} to match mask, got {tuple(bright.shape)}"
        )
    _check_reach(reach)
    ring = grown & ~mask
    return mask | (ring & _dilate(ring & bright, reach))


class EmitterSegment(NamedTuple):
    """What :func:`find_segment` returns.

    Attributes:
        emitters: ``(B, 1, H, W)`` bool, :func:`torch_ssgi.emitters.find_emitters`'s mask.
        segment: ``(B, 1, H, W)`` bool, its segment ``S`` (:meth:`FilterAmong.segment` of the frame).
        box: ``(y0, y1, x0, x1)``, the bounding box of ``segment`` over the batch (ends exclusive); None
            when the segment is empty.
    """

    emitters: Tensor
    segment: Tensor
    box: tuple[int, int, int, int] | None


def _segment_box(segment: Tensor) -> tuple[int, int, int, int] | None:
    """The bounding box of ``segment`` ``(B, 1, H, W)`` over the batch, ungrown; None when empty."""
    return _box(segment, 0)


@torch.compiler.disable  # the box is read on the host (data-dependent): under torch.compile as eagerly
def _find_core(
    radiance, depth, normal, ratio, min_neighbours, tolerance, rim, reach, strategy
) -> EmitterSegment:
    """The emitters, their segment and its box in one call: one C++ pass (``native/emitters.cpp``) where the
    emitter search runs natively, else the torch path (the level computed once, the bright pixels of the
    frame read on the ring, sparse dilations)."""
    if emitters_path(strategy, radiance) == NATIVE:
        H, W = radiance.shape[2], radiance.shape[3]
        mask, segment, box = native_op("emitter_segment_native")(
            radiance, depth, normal, _stride(H, W), float(ratio), min_neighbours, float(tolerance), rim, reach
        )
        y0, y1, x0, x1 = box.tolist()
        return EmitterSegment(mask, segment, (y0, y1, x0, x1) if y1 > y0 else None)
    bright, mask = bright_and_emitters(radiance, depth, normal, ratio, min_neighbours, tolerance)
    # The segment lies within ``rim`` of the emitters: its set logic runs on their box grown by ``rim``
    # (a dilation inside it reads nothing outside it, since the result is cut to the ring).
    grown = _box(mask, rim)
    if grown is None:
        return EmitterSegment(mask, mask.clone(), None)
    y0, y1, x0, x1 = grown
    crop = (slice(None), slice(None), slice(y0, y1), slice(x0, x1))
    m = mask[crop]
    ring = _dilate(m, rim) & ~m
    segment = torch.zeros_like(mask)
    segment[crop] = m | (ring & _dilate(ring & bright[crop], reach))
    sy0, sy1, sx0, sx1 = _box(segment[crop], 0)  # the emitters themselves are in it: never None
    return EmitterSegment(mask, segment, (y0 + sy0, y0 + sy1, x0 + sx0, x0 + sx1))


def _check_reach(reach: object) -> int:
    if isinstance(reach, bool) or not isinstance(reach, int) or reach < 0:
        raise ValueError(f"reach: expected an int >= 0, got {reach!r}")
    return reach


def find_segment(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    *,
    rim: int = EMITTER_RIM,
    reach: int = EVIDENCE_REACH,
    ratio: float = EMITTER_RATIO,
    min_neighbours: int = MIN_EMITTER_NEIGHBOURS,
    tolerance: float = EMITTER_TOLERANCE,
    strategy: str = AUTO,
) -> EmitterSegment:
    """The frame's emitters and their segment in one call: what :func:`torch_ssgi.emitters.find_emitters`
    and :meth:`FilterAmong.segment` of the frame give, computed together (one level, one pass over the
    frame; the C++ kernel where ``strategy`` resolves to it), with the segment's box.

    Args:
        radiance, depth, normal: as :func:`torch_ssgi.emitters.find_emitters`.
        rim, reach: as :func:`emitter_segment`, ints >= 0.
        ratio, min_neighbours, tolerance, strategy: as :func:`torch_ssgi.emitters.find_emitters`; every
            path gives the same masks.

    Returns:
        :class:`EmitterSegment` ``(emitters, segment, box)``: ``(B, 1, H, W)`` bool masks, the box a tuple
        or None.

    Example:
        >>> import torch
        >>> x = torch.full((1, 3, 8, 10), 0.1); x[:, :, 2:4, 2:6] = 20.0   # a 2x4 light
        >>> x[:, :, 4, 3] = 10.0                                         # a half-covered rim pixel
        >>> d = torch.ones(1, 1, 8, 10); n = torch.zeros(1, 3, 8, 10); n[:, 2] = 1
        >>> found = find_segment(x, d, n)
        >>> int(found.emitters.sum()), int(found.segment.sum()), found.box
        (8, 24, (1, 5, 1, 7))
    """
    check_blur_inputs(radiance, depth, normal)
    ratio, min_neighbours, tolerance = _check_params(ratio, min_neighbours, tolerance)
    rim, reach = _check_rim(rim), _check_reach(reach)
    return _find_core(radiance, depth, normal, ratio, min_neighbours, tolerance, rim, reach, strategy)


def _tiles(segment: Tensor, th: int, tw: int, box: tuple[int, int, int, int] | None = None):
    """``(b, y0, x0)``: the batch index and origin of every ``th x tw`` tile holding a pixel of ``segment``
    (looked for in ``box`` ``(y0, y1, x0, x1)``, which holds them all; default the whole image).

    Tiles sit on a grid of their size, the last row and column of tiles moved back inside the image, so
    every tile lies in the image (tiles may overlap there)."""
    H, W = segment.shape[2], segment.shape[3]
    by0, by1, bx0, bx1 = (0, H, 0, W) if box is None else box
    b, _, y, x = segment[:, :, by0:by1, bx0:bx1].nonzero(as_tuple=True)
    y, x = y + by0, x + bx0
    ny, nx = -(-H // th), -(-W // tw)
    ids = torch.unique((b * ny + y // th) * nx + x // tw)
    tb, rest = ids // (ny * nx), ids % (ny * nx)
    y0 = (rest // nx * th).clamp_(max=H - th)
    x0 = (rest % nx * tw).clamp_(max=W - tw)
    return tb, y0, x0


def _flat_index(t: Tensor, tb: Tensor, pix: Tensor) -> Tensor:
    """``(C, K, h, w)``: the flat indices in ``t`` ``(B, C, H, W)`` (contiguous) of every channel at the
    tiles' pixels ``pix`` ``(K, h, w)`` (``y W + x``) of the images ``tb`` ``(K,)``."""
    B, C, H, W = t.shape
    channel = torch.arange(C, device=pix.device).view(C, 1, 1, 1) * (H * W)
    return (tb.view(-1, 1, 1) * (C * H * W) + pix).unsqueeze(0) + channel


def _gather(t: Tensor, tb: Tensor, pix: Tensor) -> Tensor:
    """``(1, C, K h, w)``: ``t`` ``(B, C, H, W)`` at the tiles' pixels ``pix`` ``(K, h, w)`` (``y W + x``) of
    the images ``tb``, the tiles stacked in one column (a pass reads each tile's margin, never its
    neighbour tile, at the pixels it keeps: one image, not a batch of small ones, so the filter's threads
    split its rows). One flat gather, already in that layout."""
    (B, C, H, W), (K, h, w) = t.shape, pix.shape
    if B == 1:  # the pixel index is the flat index within each channel's plane
        return t.reshape(C, H * W).index_select(1, pix.reshape(-1)).view(1, C, K * h, w)
    return t.reshape(-1).index_select(0, _flat_index(t, tb, pix).view(-1)).view(1, C, K * h, w)


def _core(
    radiance,
    depth,
    normal,
    segment,
    kernel_size,
    sigma_spatial,
    sigma_depth,
    sigma_normal,
    strategy,
    inplace,
    tight=None,
):
    """``inplace``: ``radiance`` is written in place and returned when no gradient is recorded. ``tight``:
    the segment's bounding box when known (:attr:`EmitterSegment.box`), else found here.

    The pass runs on the ``TILE``-sized tiles that hold a pixel of the segment, gathered into one batch with
    a margin of the window's reach (clamped coordinates: the image's own border rule), when they cover
    less than the segment's bounding box; else on the bounding box."""
    r = kernel_size // 2
    tight = _segment_box(segment) if tight is None else tight
    if tight is None:
        return radiance
    H, W = radiance.shape[2], radiance.shape[3]
    box = max(0, tight[0] - r), min(H, tight[1] + r), max(0, tight[2] - r), min(W, tight[3] + r)
    kw = dict(
        passes=1,
        kernel_size=kernel_size,
        sigma_spatial=sigma_spatial,
        sigma_depth=sigma_depth,
        sigma_normal=sigma_normal,
        sigma_luminance=None,
        strategy=strategy,
    )
    y0, y1, x0, x1 = box
    th, tw = min(TILE, H), min(TILE, W)
    grad = _needs_grad(radiance, depth, normal)
    if not grad:
        tb, ty, tx = _tiles(segment, th, tw, tight)
        if tb.numel() * (th + 2 * r) * (tw + 2 * r) < (y1 - y0) * (x1 - x0):
            dev = segment.device
            ry, rx = torch.arange(-r, th + r, device=dev), torch.arange(-r, tw + r, device=dev)
            rows, cols = (ty[:, None] + ry).clamp_(0, H - 1), (tx[:, None] + rx).clamp_(0, W - 1)
            pix = rows[:, :, None] * W + cols[:, None, :]  # (K, h, w)
            seg = _gather(segment, tb, pix)
            f = atrous_filter(
                _gather(radiance, tb, pix),
                _gather(depth, tb, pix),
                _gather(normal, tb, pix),
                exclude=~seg,
                **kw,
            )
            K, h, w = tb.numel(), th + 2 * r, tw + 2 * r
            inner = (slice(None), slice(None), slice(r, r + th), slice(r, r + tw))
            f = f.view(-1, K, h, w)[inner]  # (C, K, th, tw)
            keep = seg.view(1, K, h, w)[inner]
            out = radiance if inplace else radiance.clone()
            if out.is_contiguous():  # one flat scatter of the kept pixels (overlapping tiles: equal values)
                C = out.shape[1]
                sel = keep.reshape(-1).nonzero().squeeze(1)
                kept = f.reshape(C, -1).index_select(1, sel)
                inner_pix = pix[:, r : r + th, r : r + tw]
                if out.shape[0] == 1:  # per-plane pixel indices, as in _gather
                    out.view(C, -1).index_copy_(1, inner_pix.reshape(-1).index_select(0, sel), kept)
                    return out
                index = _flat_index(out, tb, inner_pix).view(C, -1).index_select(1, sel)
                out.view(-1).scatter_(0, index.view(-1), kept.view(-1))
                return out
            ri, ci = rows[:, r : r + th], cols[:, r : r + tw]
            index = (tb[:, None, None], slice(None), ri[:, :, None], ci[:, None, :])
            kept = out[index].permute(3, 0, 1, 2)  # (K, th, tw, C) as (C, K, th, tw)
            out[index] = torch.where(keep, f, kept).permute(1, 2, 3, 0)
            return out
    win = (slice(None), slice(None), slice(y0, y1), slice(x0, x1))
    seg = segment[win]
    filtered = atrous_filter(
        radiance[win].contiguous(), depth[win].contiguous(), normal[win].contiguous(), exclude=~seg, **kw
    )
    inside = torch.where(seg, filtered, radiance[win])
    if inside.requires_grad:
        top = radiance[:, :, :y0]
        mid = torch.cat([radiance[:, :, y0:y1, :x0], inside, radiance[:, :, y0:y1, x1:]], dim=3)
        return torch.cat([top, mid, radiance[:, :, y1:]], dim=2)
    out = radiance if inplace else radiance.clone()
    out[win] = inside
    return out


def filter_among(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    segment: Tensor,
    *,
    kernel_size: int = 3,
    sigma_spatial: float = 2.0,
    sigma_depth: float = 0.1,
    sigma_normal: float = 16.0,
    strategy: str = AUTO,
) -> Tensor:
    """Filters the pixels of ``segment`` among themselves (see the module docstring); others unchanged.

    Args:
        radiance: ``(B, C, H, W)``, float16/bfloat16/float32/float64.
        depth: ``(B, 1, H, W)``, same dtype and device.
        normal: ``(B, 3, H, W)``, same dtype and device.
        segment: ``(B, 1, H, W)`` bool, same device (e.g. :func:`emitter_segment`).
        kernel_size: odd taps per axis of the one pass.
        sigma_spatial, sigma_depth, sigma_normal: the seed's weight (as :func:`torch_ssgi.bilateral_blur`).
        strategy: the a-trous filter's (``"auto"``, ``"fused"``, ``"native"``).

    Returns:
        ``(B, C, H, W)``, dtype of radiance: the filtered values on ``segment``, ``radiance`` elsewhere
        (``radiance`` itself when the segment is empty).

    Example:
        >>> import torch
        >>> x = torch.full((1, 3, 6, 8), 0.1); d = torch.ones(1, 1, 6, 8)
        >>> n = torch.zeros(1, 3, 6, 8); n[:, 2] = 1
        >>> x[:, :, 2, 2:5] = torch.tensor([10.0, 0.0, 5.0])      # a rim at 2 spp: L, 0, L/2
        >>> s = torch.zeros(1, 1, 6, 8, dtype=torch.bool); s[:, :, 2, 2:5] = True
        >>> out = filter_among(x, d, n, s)
        >>> bool(out[0, 0, 0, 0] == 0.1), 0.0 < out[0, 0, 2, 3].item() < 10.0
        (True, True)
    """
    check_blur_inputs(radiance, depth, normal)
    check_blur_params(kernel_size, sigma_spatial, sigma_depth, sigma_normal)
    check_mask("segment", segment, radiance)
    return _core(
        radiance,
        depth,
        normal,
        segment,
        kernel_size,
        float(sigma_spatial),
        float(sigma_depth),
        float(sigma_normal),
        strategy,
        False,
    )


class FilterAmong(nn.Module):
    """Module form of :func:`filter_among`, with the ``rim`` of its segments (:meth:`segment`).

    Args:
        rim: dilation of the emitter mask (default :data:`EMITTER_RIM`).
        reach: how far coverage evidence lets the ring join (default :data:`EVIDENCE_REACH`).
        kernel_size, sigma_spatial, sigma_depth, sigma_normal, strategy: see :func:`filter_among`.

    Shape:
        - radiance ``(B, C, H, W)``, depth ``(B, 1, H, W)``, normal ``(B, 3, H, W)``, segment
          ``(B, 1, H, W)`` bool
        - output ``(B, C, H, W)``, dtype of radiance

    Example:
        >>> import torch
        >>> x, d = torch.rand(1, 3, 8, 10), torch.ones(1, 1, 8, 10)
        >>> n = torch.zeros(1, 3, 8, 10); n[:, 2] = 1
        >>> m = torch.zeros(1, 1, 8, 10, dtype=torch.bool); m[..., 3:5, 3:6] = True
        >>> f = FilterAmong()
        >>> f(x, d, n, f.segment(m)).shape
        torch.Size([1, 3, 8, 10])
    """

    def __init__(
        self,
        rim: int = EMITTER_RIM,
        kernel_size: int = 3,
        sigma_spatial: float = 2.0,
        sigma_depth: float = 0.1,
        sigma_normal: float = 16.0,
        *,
        reach: int = EVIDENCE_REACH,
        strategy: str = AUTO,
    ) -> None:
        super().__init__()
        self.rim = _check_rim(rim)
        self.reach = _check_reach(reach)
        check_odd_size("kernel_size", kernel_size)
        check_blur_params(kernel_size, sigma_spatial, sigma_depth, sigma_normal)
        self.kernel_size = kernel_size
        self.sigma_spatial, self.sigma_depth = float(sigma_spatial), float(sigma_depth)
        self.sigma_normal = float(sigma_normal)
        self.strategy = strategy

    def segment(
        self,
        mask: Tensor,
        radiance: Tensor | None = None,
        depth: Tensor | None = None,
        normal: Tensor | None = None,
        ratio: float = EMITTER_RATIO,
    ) -> Tensor:
        """:func:`emitter_segment` with this module's ``rim`` and ``reach``; with the frame (``radiance``,
        ``depth``, ``normal``), its coverage evidence is the ring's bright pixels
        (:func:`torch_ssgi.emitters.bright_at` with ``ratio``, read on the ring only)."""
        if radiance is None:
            return emitter_segment(mask, self.rim)
        ring = _dilate(_check_mask4("mask", mask), self.rim) & ~mask
        bright = bright_at(radiance, depth, normal, ring, ratio)
        return mask | (ring & _dilate(bright, self.reach))

    def find(
        self, radiance: Tensor, depth: Tensor, normal: Tensor, emitters: FindEmitters | None = None
    ) -> EmitterSegment:
        """:func:`find_segment` with this module's ``rim`` and ``reach`` and the settings of ``emitters``
        (a :class:`torch_ssgi.emitters.FindEmitters`; None: its defaults)."""
        e = FindEmitters() if emitters is None else emitters
        check_blur_inputs(radiance, depth, normal)
        return _find_core(
            radiance,
            depth,
            normal,
            e.ratio,
            e.min_neighbours,
            e.tolerance,
            self.rim,
            self.reach,
            e.strategy,
        )

    def forward(
        self,
        radiance: Tensor,
        depth: Tensor,
        normal: Tensor,
        segment: Tensor,
        *,
        inplace: bool = False,
        box: tuple[int, int, int, int] | None = None,
    ) -> Tensor:
        """:func:`filter_among`; ``inplace``: write into ``radiance`` (a tensor the caller owns, no
        gradient recorded) instead of a copy; ``box``: the segment's bounding box when known
        (:attr:`EmitterSegment.box` of a non-empty segment), which saves finding it."""
        if not inplace and box is None:
            return filter_among(
                radiance,
                depth,
                normal,
                segment,
                kernel_size=self.kernel_size,
                sigma_spatial=self.sigma_spatial,
                sigma_depth=self.sigma_depth,
                sigma_normal=self.sigma_normal,
                strategy=self.strategy,
            )
        check_blur_inputs(radiance, depth, normal)
        check_mask("segment", segment, radiance)
        if box is not None:
            box = _check_box(box, segment)
        return _core(
            radiance,
            depth,
            normal,
            segment,
            self.kernel_size,
            self.sigma_spatial,
            self.sigma_depth,
            self.sigma_normal,
            self.strategy,
            inplace,
            box,
        )

    def extra_repr(self) -> str:
        return (
            f"rim={self.rim}, reach={self.reach}, kernel_size={self.kernel_size}, "
            f"sigma_spatial={self.sigma_spatial}, "
            f"sigma_depth={self.sigma_depth}, sigma_normal={self.sigma_normal}, strategy={self.strategy!r}"
        )
