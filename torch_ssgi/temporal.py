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

The cores live in their own modules: :mod:`torch_ssgi.temporal_seed` (the blend),
:mod:`torch_ssgi.temporal_moving` (the moving mode's torch paths), :mod:`torch_ssgi.temporal_native` (the
C++ kernels' dispatch) and :mod:`torch_ssgi.temporal_slots` (the history formats); this module holds the
stateful :class:`TemporalAccumulation`.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from ._checks import check_choice, check_image, check_moving_inputs, check_positive, check_unit_interval
from .strategy import AUTO
from .temporal_moving import _accumulate_moving
from .temporal_native import _accumulate_moving_native, _accumulate_native, temporal_path
from .temporal_seed import _accumulate, temporal_blend
from .temporal_slots import history_dtype, slot_channels, with_moments

__all__ = ["TemporalAccumulation", "temporal_blend", "TEMPORAL_STRATEGIES", "temporal_path"]

#: ``strategy=`` choices of :class:`TemporalAccumulation`.
TEMPORAL_STRATEGIES: tuple[str, ...] = ("auto", "eager", "compiled", "native")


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
        return self._buffers["history_b" if self._read_b else "history_a"]

    @property
    def _write_name(self) -> str:
        """The ping-pong buffer the next frame writes."""
        return "history_a" if self._read_b else "history_b"

    def _set_state(self, **state) -> None:
        """Sets plain (non-tensor) attributes directly: nn.Module.__setattr__'s checks for parameters,
        buffers and submodules cost a few microseconds per attribute, per frame."""
        self.__dict__.update(state)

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
        if self._buffers[self._write_name] is None:
            raise RuntimeError("swap_history: no frame has been written since construction or reset()")
        self._set_state(_read_b=not self._read_b, frames_accumulated=self.frames_accumulated + 1)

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
        write = self._buffers[self._write_name]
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
        self._set_state(last_path=path, _mode=mode, _channels=C, _input_dtype=current.dtype)
        if fused:
            moments = new_history[:, C : C + 2]
            self._set_state(_moments=torch.nan_to_num(moments, nan=0.0) if mode == "seed" else moments)
        self._buffers[self._write_name] = new_history  # a registered buffer (what __setattr__ would do)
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
