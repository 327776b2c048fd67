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

import torch
from torch import Tensor, nn

from ._checks import check_image, check_same_layout, check_unit_interval

__all__ = ["TemporalAccumulation", "temporal_blend"]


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


def _accumulate(history: Tensor | None, current: Tensor, blend_factor: float) -> tuple[Tensor, Tensor]:
    """One frame of the policy table above. Returns ``(output, new_history)``; ``history`` may be None."""
    acc = history_dtype(current.dtype)
    cur = current.to(acc)
    valid = torch.isfinite(cur).all(dim=1, keepdim=True)
    cur = torch.where(valid, cur, 0.0)
    if history is None:
        new_history = torch.where(valid, cur, torch.nan)
    else:
        filled = ~torch.isnan(history[:, :1])
        blended = torch.lerp(torch.where(filled, history, cur), cur, blend_factor)
        new_history = torch.where(valid, blended, history)
    output = torch.nan_to_num(new_history, nan=0.0)
    return output.to(current.dtype), new_history.detach()


class TemporalAccumulation(nn.Module):
    """Stateful temporal accumulation with two ping-pong history buffers (the seed's struct).

    Frame N reads history buffer A and writes B, returning B's contents; frame N+1 reads B and writes A.
    The returned tensor is new each frame and never overwritten later; the write buffer takes it as its
    history without a copy. The history is state, not config: it is not in ``state_dict``, it never
    holds an autograd graph (gradients flow into the current frame only), and it is reset by
    :meth:`reset` or by any change of ``current``'s shape, dtype or device. See the module docstring
    for the per-pixel policy (first frame, NaN/Inf, precision).

    Args:
        blend_factor: weight of the current frame in [0, 1] (the seed: 0.1). A public attribute; it is
            checked again on every call.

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
    """

    history_a: Tensor | None
    history_b: Tensor | None

    def __init__(self, blend_factor: float = 0.1) -> None:
        super().__init__()
        self.blend_factor = check_unit_interval("blend_factor", blend_factor)
        self.register_buffer("history_a", None, persistent=False)
        self.register_buffer("history_b", None, persistent=False)
        self._read_b = False  # which buffer holds the history the next frame reads
        self._input_dtype: torch.dtype | None = None
        self.frames_accumulated = 0

    @property
    def history(self) -> Tensor | None:
        """The history the next frame reads, ``(B, C, H, W)`` in float32/float64; NaN marks empty pixels."""
        return self.history_b if self._read_b else self.history_a

    def reset(self) -> None:
        """Forgets the history: the next frame is treated as the first."""
        self.history_a = None
        self.history_b = None
        self._read_b = False
        self._input_dtype = None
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

    def _matches(self, current: Tensor) -> bool:
        h = self.history
        return (
            h is not None
            and h.shape == current.shape
            and h.device == current.device
            and self._input_dtype == current.dtype
            and h.dtype == history_dtype(current.dtype)
        )

    def forward(self, current: Tensor, *, advance: bool = True) -> Tensor:
        """Blends ``current`` into the history and returns the result.

        Args:
            current: this frame's (blurred) SSGI signal ``(B, C, H, W)``.
            advance: when False, the result is written but not made the next history until
                :meth:`swap_history` is called (calling forward again overwrites it).

        Returns:
            The accumulated frame ``(B, C, H, W)`` in the dtype of ``current``.
        """
        check_image("current", current)
        blend = check_unit_interval("blend_factor", self.blend_factor)
        if not self._matches(current):
            self.reset()
        output, new_history = _accumulate(self.history, current, blend)
        if self._read_b:
            self.history_a = new_history
        else:
            self.history_b = new_history
        self._input_dtype = current.dtype
        if advance:
            self.swap_history()
        return output

    def extra_repr(self) -> str:
        return f"blend_factor={self.blend_factor}"
