"""Argument checks shared by every op: each message names the argument, what it got and what it expected."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

FLOAT_DTYPES = (torch.float16, torch.bfloat16, torch.float32, torch.float64)


def check_tensor(name: str, x: object) -> torch.Tensor:
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor, got {type(x).__name__}")
    return x


def check_float_dtype(name: str, x: torch.Tensor) -> None:
    if x.dtype not in FLOAT_DTYPES:
        allowed = ", ".join(str(d).removeprefix("torch.") for d in FLOAT_DTYPES)
        raise TypeError(f"{name}: expected a floating dtype ({allowed}), got {x.dtype}")


def check_image(name: str, x: object, channels: int | None = None) -> torch.Tensor:
    """Checks that ``x`` is a float ``(B, C, H, W)`` tensor, with ``C == channels`` when given."""
    x = check_tensor(name, x)
    want = f"(B, {channels if channels is not None else 'C'}, H, W)"
    if x.ndim != 4:
        raise ValueError(f"{name}: expected a 4-D tensor {want}, got shape {tuple(x.shape)}")
    if channels is not None and x.shape[1] != channels:
        raise ValueError(f"{name}: expected shape {want} with {channels} channels, got {tuple(x.shape)}")
    if x.shape[1] < 1 or x.shape[2] < 1 or x.shape[3] < 1:
        raise ValueError(f"{name}: expected C, H, W >= 1, got shape {tuple(x.shape)}")
    check_float_dtype(name, x)
    return x


def check_same_layout(
    name: str,
    x: torch.Tensor,
    ref_name: str,
    ref: torch.Tensor,
    channels: int | None = None,
    *,
    same_dtype: bool = True,
) -> None:
    """Checks that ``x`` matches ``ref`` in batch and spatial size, device and (unless told not to) dtype."""
    want = (ref.shape[0], channels if channels is not None else x.shape[1], ref.shape[2], ref.shape[3])
    if tuple(x.shape) != want:
        raise ValueError(
            f"{name}: expected shape {want} to match {ref_name} {tuple(ref.shape)}, got {tuple(x.shape)}"
        )
    if x.device != ref.device:
        raise ValueError(f"{name}: expected device {ref.device} to match {ref_name}, got {x.device}")
    if same_dtype and x.dtype != ref.dtype:
        raise TypeError(f"{name}: expected dtype {ref.dtype} to match {ref_name}, got {x.dtype}")


def check_odd_size(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name}: expected an odd int >= 1, got {value!r} ({type(value).__name__})")
    if value < 1 or value % 2 == 0:
        raise ValueError(f"{name}: expected an odd int >= 1, got {value}")
    return value


def _as_float(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{name}: expected a real number, got {value!r} ({type(value).__name__})")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name}: expected a finite number, got {value}")
    return value


def check_positive(name: str, value: object) -> float:
    v = _as_float(name, value)
    if v <= 0:
        raise ValueError(f"{name}: expected a number > 0, got {v}")
    return v


def check_non_negative(name: str, value: object) -> float:
    v = _as_float(name, value)
    if v < 0:
        raise ValueError(f"{name}: expected a number >= 0, got {v}")
    return v


def check_unit_interval(name: str, value: object) -> float:
    v = _as_float(name, value)
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"{name}: expected a number in [0, 1], got {v}")
    return v


def check_choice(name: str, value: object, choices: Sequence[str]) -> str:
    if value not in choices:
        raise ValueError(f"{name}: expected one of {', '.join(map(repr, choices))}, got {value!r}")
    return value  # type: ignore[return-value]


def check_moving_inputs(
    current: torch.Tensor,
    motion: torch.Tensor | None,
    depth: torch.Tensor | None,
    normal: torch.Tensor | None,
) -> bool:
    """False in the temporal seed mode (none given); True in the moving mode, after checking all three.

    ``motion`` ``(B, 2, H, W)``, ``depth`` ``(B, 1, H, W)`` and ``normal`` ``(B, 3, H, W)`` must come
    together and match ``current`` in batch, spatial size and device (any float dtype).
    """
    if motion is None and depth is None and normal is None:
        return False
    for name, t, ch in (("motion", motion, 2), ("depth", depth, 1), ("normal", normal, 3)):
        if t is None:
            raise ValueError(
                f"{name}: required in the moving mode (motion, depth and normal together), got None"
            )
        check_image(name, t, channels=ch)
        check_same_layout(name, t, "current", current, channels=ch, same_dtype=False)
    return True
