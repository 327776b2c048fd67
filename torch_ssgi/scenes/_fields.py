"""Field checks for scene descriptions: each raises :class:`SceneError` naming field, value and rule."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from .errors import SceneError

Vec3 = tuple[float, float, float]


def _show(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def real(
    field: str,
    value: object,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """A finite real number within ``[low, high]`` (open ends when ``*_open``)."""
    lo = "(" if low_open else "["
    hi = ")" if high_open else "]"
    lo_text = "-inf" if low is None else f"{low:g}"
    hi_text = "inf" if high is None else f"{high:g}"
    bounded = low is not None or high is not None
    rule = f"a number in {lo}{lo_text}, {hi_text}{hi}" if bounded else "a finite number"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"{field}: expected {rule}, got {_show(value)}")
    v = float(value)
    if not math.isfinite(v):
        raise SceneError(f"{field}: expected {rule}, got {v}")
    if low is not None and (v < low or (low_open and v == low)):
        raise SceneError(f"{field}: expected {rule}, got {v:g}")
    if high is not None and (v > high or (high_open and v == high)):
        raise SceneError(f"{field}: expected {rule}, got {v:g}")
    return v


def integer(field: str, value: object, *, low: int, high: int) -> int:
    """An int within ``[low, high]`` (bools are not ints here)."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise SceneError(f"{field}: expected an int in [{low}, {high}], got {_show(value)}")
    return value


def vec3(field: str, value: object, *, low: float | None = None, high: float | None = None) -> Vec3:
    """Three finite numbers (a list or tuple), each within ``[low, high]`` when given."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
        raise SceneError(f"{field}: expected a list of 3 numbers, got {_show(value)}")
    items = list(value)
    if len(items) != 3:
        raise SceneError(f"{field}: expected a list of 3 numbers, got {len(items)} items {_show(items)}")
    return tuple(real(f"{field}[{i}]", v, low=low, high=high) for i, v in enumerate(items))  # type: ignore


def non_zero(field: str, v: Vec3) -> Vec3:
    if math.sqrt(sum(c * c for c in v)) < 1e-9:
        raise SceneError(f"{field}: expected a non-zero vector, got {list(v)}")
    return v


def choice(field: str, value: object, choices: Iterable[str]) -> str:
    choices = tuple(choices)
    if value not in choices:
        raise SceneError(f"{field}: expected one of {', '.join(map(repr, choices))}, got {_show(value)}")
    return value  # type: ignore[return-value]


def text(field: str, value: object) -> str:
    if not isinstance(value, str):
        raise SceneError(f"{field}: expected a string, got {_show(value)}")
    return value


def table(field: str, value: object) -> Mapping:
    if not isinstance(value, Mapping):
        raise SceneError(f"{field}: expected a table (mapping), got {_show(value)}")
    return value


def array(field: str, value: object) -> list:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (list, tuple)):
        raise SceneError(f"{field}: expected a list, got {_show(value)}")
    return list(value)


def check_keys(field: str, data: Mapping, allowed: Iterable[str], required: Iterable[str] = ()) -> None:
    """Unknown keys and missing required keys are errors (a typo must not be silently ignored)."""
    allowed = tuple(allowed)
    prefix = f"{field}." if field else ""
    for key in data:
        if key not in allowed:
            raise SceneError(f"{prefix}{key}: unknown key; expected one of {', '.join(allowed)}")
    for key in required:
        if key not in data:
            raise SceneError(f"{prefix}{key}: missing required key")
