"""Re-raise a nested :class:`SceneError` with the path of the field that holds it (``objects[2].radius``)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from .errors import SceneError


@contextmanager
def field_prefix(prefix: str) -> Iterator[None]:
    try:
        yield
    except SceneError as err:
        raise SceneError(f"{prefix}.{err}") from None
