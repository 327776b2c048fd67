"""Temporal accumulation of the blurred SSGI signal: the seed's ``TemporalAccumulation``.

``out = mix(history, current, blend_factor) = history + blend_factor * (current - history)``, with the
result becoming the next frame's history. The stateful module ping-pongs between two history buffers.

Per-pixel policy (the WGSL twin ``shaders/temporal_accum.wgsl`` implements the same rules). A *sample* is
valid when every channel of ``current`` at that pixel is finite. A history pixel is *empty* after
construction or :meth:`TemporalAccumulation.reset` (stored as NaN in every channel; it never holds a
non-finite value otherwise):

===============  ==============  =====================================  ===================
current sample   history pixel   output                                 new history
===============  ==============  =====================================  ===================
valid            filled          ``mix(history, current, blend)``       the output
valid            empty           ``current`` (the history is seeded)    the output
invalid          filled          ``history`` (the sample is rejected)   unchanged
invalid          empty           ``0``                                  still empty
===============  ==============  =====================================  ===================

So the first frame returns ``current`` itself, not ``0.1 * current`` as a zero-initialised history would,
and a NaN/Inf pixel in one frame never poisons that pixel's history.

Precision: the history is kept in float32 for float16/bfloat16/float32 input (float64 for float64). A
float16 history stalls: with ``blend_factor = 0.1`` it stops moving once ``|current - history|`` is below
about 5 float16 ulp, a steady-state bias of up to ~0.5% at 1.0. Outputs are returned in the input dtype.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor, nn

from ._checks import (
    check_choice,
    check_image,
    check_moving_inputs,
    check_positive,
    check_same_layout,
    check_unit_interval,
)
from ._finite import finite_pixels
from .clamping import clip_box, clip_history
from .reprojection import geometry_mask, reproject, unit_normals
from .strategy import AUTO, native_op, resolve
from .variance import moments_of

__all__ = ["TemporalAccumulation", "temporal_blend", "TEMPORAL_STRATEGIES", "temporal_path"]

#: ``strategy=`` choices of :class:`TemporalAccumulation`.
TEMPORAL_STRATEGIES: tuple[str, ...] = ("auto", "eager", "compiled", "native")
#: The C++ source behind ``strategy="native"``.
NATIVE_KERNEL = "temporal.cpp"

#: Pixels per row tile of the moving mode. Its four row gathers per tile read the whole previous slot;
#: at 1920x1080 the compiled mode ran 145 ms with 64k-pixel tiles and 232 ms with 256k-pixel ones.
MOVING_TILE_PIXELS = 1 << 16


def history_dtype(dtype: torch.dtype) -> torch.dtype:
    """float64 stays float64; every other float dtype keeps its history in float32."""
    return torch.float64 if dtype == torch.float64 else torch.float32


def temporal_blend(history: Tensor, current: Tensor, blend_factor: float) -> Tensor:
    """The seed's pure blend ``mix(history, current, blend_factor)``, elementwise, no state, no policy.

    Args:
        history: last frame's result ``(B, C, H, W)``.
        current: this frame ``(B, C, H, W)``, same dtype and device.
        blend_factor: weight of ``current`` in [0, 1]; 0 returns ``history``, 1 returns ``current``.

    Returns:
        ``history + blend_factor * (current - history)``, ``(B, C, H, W)``. With 0 and 1 the result is
        exactly ``history`` and ``current``.

    Example:
        >>> import torch
        >>> temporal_blend(torch.zeros(1, 1, 1, 1), torch.ones(1, 1, 1, 1), 0.1).item()
        0.10000000149011612
    """
    check_image("history", history)
    check_image("current", current)
    check_same_layout("current", current, "history", history)
    blend_factor = check_unit_interval("blend_factor", blend_factor)
    if blend_factor == 0.0:
        return history.clone()
    if blend_factor == 1.0:
        return current.clone()
    return torch.lerp(history, current, blend_factor)


def temporal_path(strategy: str, *tensors: Tensor | None) -> str:
    """The strategy one temporal call runs: ``strategy``, ``"auto"`` resolved (:mod:`torch_ssgi.strategy`)."""
    return resolve(strategy, "eager", NATIVE_KERNEL, *tensors)


def slot_channels(channels: int, mode: str, moments: bool) -> int:
    """Channels of the history buffer for ``channels`` input channels: the radiance, the luminance
    moments (2, with ``moments``), and in the moving mode the history length, depth and unit normal."""
    values = channels + (2 if moments else 0)
    return values + 5 if mode == "moving" else values


def with_moments(current: Tensor, moments: bool) -> Tensor:
    """``current`` in the history dtype, with its luminance moments (:func:`torch_ssgi.variance.moments_of`)
    after its channels when ``moments``: the signal the fused mode accumulates, ``(B, C [+ 2], H, W)``."""
    cur = current.to(history_dtype(current.dtype))
    return torch.cat([cur, moments_of(cur)], dim=1) if moments else cur


def _accumulate(history: Tensor | None, current: Tensor, blend_factor: float) -> tuple[Tensor, Tensor]:
    """One frame of the policy table above. Returns ``(output, new_history)``; ``history`` may be None."""
    acc = history_dtype(current.dtype)
    cur = current.to(acc)
    valid = finite_pixels(cur)
    cur = torch.where(valid, cur, 0.0)
    if history is None:
        new_history = torch.where(valid, cur, torch.nan)
    else:
        filled = ~torch.isnan(history[:, :1])
        blended = torch.lerp(torch.where(filled, history, cur), cur, blend_factor)
        new_history = torch.where(valid, blended, history)
    output = torch.nan_to_num(new_history, nan=0.0)
    return output.to(current.dtype), new_history.detach()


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
    new_slot = _write_buffer(out_slot, slot, (B, G + 5, H, W), acc, cur.device, torch.contiguous_format)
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


#: The moving mode's settings, in the order of the native kernel's parameters (after the blend factor).
MOVING_PARAMS = (
    "history_length",
    "max_history",
    "clamp",
    "clamp_gamma",
    "clamp_space",
    "depth_threshold",
    "normal_threshold",
    "moments",
)


def _write_buffer(
    candidate: Tensor | None, read: Tensor | None, shape, dtype, device, memory_format
) -> Tensor:
    """The ping-pong's write buffer ``candidate`` when it fits (shape, dtype, device, layout; not the buffer
    being read), else a fresh one: reusing it saves faulting in a fresh full frame (at 1920x1080 a fresh
    66 MB slot per frame cost ~16k page faults)."""
    if (
        candidate is not None
        and candidate is not read
        and tuple(candidate.shape) == tuple(shape)
        and candidate.dtype == dtype
        and candidate.device == device
        and candidate.is_contiguous(memory_format=memory_format)
    ):
        return candidate
    return torch.empty(shape, device=device, dtype=dtype).contiguous(memory_format=memory_format)


def _check_native_device(current: Tensor) -> None:
    if current.device.type != "cpu":
        raise ValueError(
            f"current: strategy='native' runs on CPU tensors, got device {current.device}; "
            "use strategy='eager' or 'compiled' there"
        )


def _accumulate_native(history, current, blend_factor, write) -> tuple[Tensor, Tensor]:
    """The seed blend through the C++ kernel: ``(output, new_history)``, the new history in ``write`` when
    it fits (a fresh buffer, through the differentiable op, where a gradient is needed)."""
    _check_native_device(current)
    acc = history_dtype(current.dtype)
    if torch.is_grad_enabled() and current.requires_grad:
        out, buf = native_op("temporal_seed_native")(history, current, blend_factor)
    else:
        buf = _write_buffer(write, history, current.shape, acc, current.device, torch.contiguous_format)
        out = native_op("temporal_seed_native_")(history, current, buf, blend_factor)
    return out.to(current.dtype), buf.detach()


def _accumulate_moving_native(slot, current, motion, depth, normal, blend_factor, cfg, write):
    """The moving mode through the C++ kernel: ``(output, new slot)``, as :func:`_accumulate_moving`."""
    _check_native_device(current)
    acc = history_dtype(current.dtype)
    B, C, H, W = current.shape
    params = (blend_factor, *(cfg[k] for k in MOVING_PARAMS))
    if torch.is_grad_enabled() and current.requires_grad:
        out, buf = native_op("temporal_moving_native")(slot, current, motion, depth, normal, *params)
    else:
        shape = (B, slot_channels(C, "moving", cfg["moments"]), H, W)
        buf = _write_buffer(write, slot, shape, acc, current.device, torch.contiguous_format)
        out = native_op("temporal_moving_native_")(slot, current, motion, depth, normal, buf, *params)
    return out.to(current.dtype), buf.detach()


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


class TemporalAccumulation(nn.Module):
    """Stateful temporal accumulation with two ping-pong history buffers (the seed's struct).

    Frame N reads history buffer A and writes B, returning B's contents; frame N+1 reads B and writes A.
    The returned tensor is new each frame and never overwritten later; the write buffer takes it as its
    history without a copy. The history is state, not config: it is not in ``state_dict``, it never
    holds an autograd graph (gradients flow into the current frame only), and it is reset by
    :meth:`reset` or by any change of ``current``'s shape, dtype or device. See the module docstring
    for the per-pixel policy (first frame, NaN/Inf, precision).

    Moving mode: when ``motion`` is passed (with the current ``depth`` and ``normal``), the history is
    reprojected to ``pixel + motion`` with per-tap disocclusion tests (see :mod:`torch_ssgi.reprojection`);
    the module keeps the previous frame's depth and normals itself, ping-ponged with the radiance. Two
    options then apply, both on by default: a per-pixel history length ``n`` (capped at ``max_history``)
    with ``alpha = max(blend_factor, 1 / (n + 1))``, so fresh and disoccluded pixels converge at once; and
    neighbourhood clamping of the history to ``mean +- clamp_gamma * std`` of the current 3x3
    neighbourhood (:mod:`torch_ssgi.clamping`). Without ``motion`` the module is exactly the seed's blend.
    Switching between the two modes restarts the history. A rejected (non-finite) current sample holds the
    reprojected history and its length.

    Args:
        blend_factor: weight of the current frame in [0, 1] (the seed: 0.1). A public attribute; it is
            checked again on every call.
        history_length: moving mode: use the per-pixel history length.
        max_history: moving mode: cap of the history length, >= 1.
        clamp: moving mode: clip the reprojected history to the current neighbourhood.
        clamp_gamma: half-width of the clip box in standard deviations, > 0. 2.0: on the built-in
            moving-camera scene (static lighting) gamma 1.0 cost 0.7 dB against 2.0, while 2.0 still
            removes the ghost of a lighting change (benchmarks/results/temporal_moving.md).
        clamp_space: ``"ycocg"`` (3-channel input; others use their own channels) or ``"rgb"``.
        depth_threshold: moving mode: relative depth difference beyond which a tap is rejected, > 0.
        normal_threshold: moving mode: minimum cosine between previous and current normals, in [-1, 1].
        strategy: ``"auto"`` (default: decided per call by :mod:`torch_ssgi.strategy`, ``"native"`` for
            CPU tensors when no gradient is needed and the kernel builds, else ``"eager"``), ``"eager"``
            (the torch ops), ``"compiled"`` (moving mode: each row tile, reprojection, clip box and blend,
            through ``torch.compile`` as one graph; the first frame of each size pays a one-off compile of
            seconds; the seed mode runs eagerly) or ``"native"`` (CPU only: the C++ kernels of
            ``torch_ssgi/native/temporal.cpp``). All paths follow the same policy and share the history
            format, so the path may change from one frame to the next.
        compiled: ``True`` is ``strategy="compiled"`` (kept for older code).
        moments: also accumulate the luminance moments ``(l, l^2)`` of ``current``
            (:func:`torch_ssgi.variance.luminance_moments`, SVGF's temporal variance) in the same pass,
            read back from :attr:`moments`. They share the radiance's taps, weights and history length
            and are never clipped (as SVGF; decided on the real moving-camera renders of
            ``benchmarks/bench_real.py``, where clipping them lowered the quality preset). A sample
            counts as valid when its channels and its moments are finite (the moments of finite values
            overflow only for luminances beyond ~1e19). So :attr:`moments` equals what a second
            ``TemporalAccumulation(clamp=False)`` (same other settings) returns for
            ``luminance_moments(current)``, in one pass over the frame instead of two.

    Attributes:
        last_path: the strategy the last call ran (``"auto"`` resolved), None before the first call.
        moments: with ``moments=True``, the accumulated moments of the last call ``(B, 2, H, W)`` in
            float32 (float64 for float64 input; 0 where the history is empty), else None. In the moving
            mode a view of the module's ping-pong buffer, which the frame after next overwrites: clone
            it to keep it.

    Shape:
        - current: ``(B, C, H, W)``, any float dtype
        - output: ``(B, C, H, W)``, dtype of current

    Example:
        >>> import torch
        >>> temporal = TemporalAccumulation(blend_factor=0.1)
        >>> first = temporal(torch.ones(1, 3, 4, 6))        # seeds the history: returns current
        >>> second = temporal(torch.zeros(1, 3, 4, 6))      # 90% history + 10% current
        >>> round(first.mean().item(), 4), round(second.mean().item(), 4)
        (1.0, 0.9)
        >>> fused = TemporalAccumulation(moments=True)
        >>> _ = fused(torch.full((1, 3, 4, 6), 2.0))
        >>> fused.moments.shape, fused.moments[0, :, 0, 0].tolist()
        (torch.Size([1, 2, 4, 6]), [2.0, 4.0])
    """

    history_a: Tensor | None
    history_b: Tensor | None

    def __init__(
        self,
        blend_factor: float = 0.1,
        *,
        history_length: bool = True,
        max_history: int = 32,
        clamp: bool = True,
        clamp_gamma: float = 2.0,
        clamp_space: str = "ycocg",
        depth_threshold: float = 0.1,
        normal_threshold: float = 0.9,
        strategy: str = AUTO,
        compiled: bool = False,
        moments: bool = False,
    ) -> None:
        super().__init__()
        if not isinstance(moments, bool):
            raise TypeError(f"moments: expected a bool, got {moments!r} ({type(moments).__name__})")
        check_choice("strategy", strategy, TEMPORAL_STRATEGIES)
        if compiled:
            if strategy not in (AUTO, "compiled"):
                raise ValueError(f"compiled=True means strategy='compiled', got strategy={strategy!r} too")
            strategy = "compiled"
        self.strategy = strategy
        self.last_path: str | None = None
        self.blend_factor = check_unit_interval("blend_factor", blend_factor)
        if isinstance(max_history, bool) or not isinstance(max_history, int) or max_history < 1:
            raise ValueError(f"max_history: expected an int >= 1, got {max_history!r}")
        if not -1.0 <= float(normal_threshold) <= 1.0:
            raise ValueError(f"normal_threshold: expected a number in [-1, 1], got {normal_threshold}")
        self.moving = {
            "history_length": bool(history_length),
            "max_history": max_history,
            "clamp": bool(clamp),
            "clamp_gamma": check_positive("clamp_gamma", clamp_gamma),
            "clamp_space": check_choice("clamp_space", clamp_space, ("ycocg", "rgb")),
            "depth_threshold": check_positive("depth_threshold", depth_threshold),
            "normal_threshold": float(normal_threshold),
            "compiled": strategy == "compiled",
            "moments": moments,
        }
        self._moments: Tensor | None = None
        self._mode: str | None = None
        self._channels = 0
        self.register_buffer("history_a", None, persistent=False)
        self.register_buffer("history_b", None, persistent=False)
        self._read_b = False  # which buffer holds the history the next frame reads
        self._input_dtype: torch.dtype | None = None
        self.frames_accumulated = 0

    @property
    def _read_slot(self) -> Tensor | None:
        return self.history_b if self._read_b else self.history_a

    @property
    def history(self) -> Tensor | None:
        """The history the next frame reads, ``(B, C, H, W)`` in float32/float64; NaN marks empty pixels."""
        slot = self._read_slot
        C = self._channels
        if slot is None or self._mode == "seed":
            return slot if slot is None or not self.moving["moments"] else slot[:, :C]
        L = self._length_channel
        return torch.where(slot[:, L : L + 1] > 0, slot[:, :C], torch.nan)

    @property
    def _length_channel(self) -> int:
        """The history length's channel in the moving mode's slot (after the radiance and moments)."""
        return slot_channels(self._channels, "seed", self.moving["moments"])

    @property
    def moments(self) -> Tensor | None:
        """With ``moments=True``: the last call's accumulated luminance moments ``(B, 2, H, W)`` (see the
        class docstring), else None."""
        return self._moments

    @property
    def history_guides(self) -> tuple[Tensor, Tensor] | None:
        """Moving mode: the previous depth ``(B, 1, H, W)`` (NaN without geometry) and unit normals
        ``(B, 3, H, W)`` the next frame tests its taps against, else None. Views of the module's
        ping-pong buffer, which the frame after next overwrites: clone them to keep them."""
        slot = self._read_slot
        if slot is None or self._mode != "moving":
            return None
        L = self._length_channel
        return slot[:, L + 1 : L + 2], slot[:, L + 2 :]

    @property
    def history_length(self) -> Tensor | None:
        """Moving mode: the per-pixel history length ``(B, 1, H, W)`` the next frame reads, else None.
        A view of the module's ping-pong buffer, which the frame after next overwrites: clone it to
        keep it."""
        slot = self._read_slot
        L = self._length_channel
        return None if slot is None or self._mode != "moving" else slot[:, L : L + 1]

    def reset(self) -> None:
        """Forgets the history: the next frame is treated as the first."""
        self.history_a = None
        self.history_b = None
        self._read_b = False
        self._input_dtype = None
        self._mode = None
        self._moments = None
        self.frames_accumulated = 0

    def swap_history(self) -> None:
        """Flips the ping-pong: the buffer written last becomes the one read next.

        :meth:`forward` does this itself unless called with ``advance=False``; ``forward(x,
        advance=False)`` followed by ``swap_history()`` is the seed's ``dispatch`` + ``swap_history``.
        """
        if (self.history_a if self._read_b else self.history_b) is None:
            raise RuntimeError("swap_history: no frame has been written since construction or reset()")
        self._read_b = not self._read_b
        self.frames_accumulated += 1

    def _matches(self, current: Tensor, mode: str) -> bool:
        h = self._read_slot  # the slot itself: ``history`` would build a masked copy in the moving mode
        B, C, H, W = current.shape
        return (
            h is not None
            and self._mode == mode
            and self._channels == C
            and tuple(h.shape) == (B, slot_channels(C, mode, self.moving["moments"]), H, W)
            and h.device == current.device
            and self._input_dtype == current.dtype
            and h.dtype == history_dtype(current.dtype)
        )

    # The ping-pong and the frame count are Python state that changes every frame: traced, each frame would
    # fail torch.compile's guards and recompile. Both paths' work is one opaque call anyway (a native op, or
    # the eager tile loop), so under torch.compile the module runs as it does eagerly.
    @torch.compiler.disable
    def forward(
        self,
        current: Tensor,
        *,
        motion: Tensor | None = None,
        depth: Tensor | None = None,
        normal: Tensor | None = None,
        advance: bool = True,
    ) -> Tensor:
        """Blends ``current`` into the history and returns the result.

        Args:
            current: this frame's (blurred) SSGI signal ``(B, C, H, W)``.
            motion: optional backward motion in pixels ``(B, 2, H, W)`` (``prev_pixel = pixel + motion``);
                turns on the moving mode and needs ``depth`` and ``normal``. Any float dtype.
            depth: current linear depth ``(B, 1, H, W)``, with ``motion``.
            normal: current normals ``(B, 3, H, W)``, with ``motion``.
            advance: when False, the result is written but not made the next history until
                :meth:`swap_history` is called (calling forward again overwrites it).

        Returns:
            The accumulated frame ``(B, C, H, W)`` in the dtype of ``current``.
        """
        check_image("current", current)
        blend = check_unit_interval("blend_factor", self.blend_factor)
        mode = "moving" if check_moving_inputs(current, motion, depth, normal) else "seed"
        if not self._matches(current, mode):
            self.reset()
        path = temporal_path(self.strategy, current, motion, depth, normal)
        write = self.history_a if self._read_b else self.history_b
        C = current.shape[1]
        fused = self.moving["moments"]
        if mode == "seed":  # with the moments: the blend of the radiance and its moments as one signal
            signal = with_moments(current, True) if fused else current
            if path == "native":
                output, new_history = _accumulate_native(self._read_slot, signal, blend, write)
            else:
                output, new_history = _accumulate(self._read_slot, signal, blend)
            if fused:
                output = output[:, :C].to(current.dtype)
        elif path == "native":
            output, new_history = _accumulate_moving_native(
                self._read_slot, current, motion, depth, normal, blend, self.moving, write
            )
        else:
            cfg = {**self.moving, "compiled": path == "compiled"}
            output, new_history = _accumulate_moving(
                self._read_slot, current, motion, depth, normal, blend, cfg, out_slot=write
            )
        self.last_path = path
        self._mode = mode
        self._channels = C
        if fused:
            moments = new_history[:, C : C + 2]
            self._moments = torch.nan_to_num(moments, nan=0.0) if mode == "seed" else moments
        if self._read_b:
            self.history_a = new_history
        else:
            self.history_b = new_history
        self._input_dtype = current.dtype
        if advance:
            self.swap_history()
        return output

    def extra_repr(self) -> str:
        m = self.moving
        return (
            f"blend_factor={self.blend_factor}, history_length={m['history_length']}, "
            f"max_history={m['max_history']}, clamp={m['clamp']}, clamp_gamma={m['clamp_gamma']}, "
            f"strategy={self.strategy!r}"
            + (", compiled=True" if m["compiled"] else "")
            + (", moments=True" if m["moments"] else "")
        )
