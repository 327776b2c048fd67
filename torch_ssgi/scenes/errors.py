"""The one exception type of :mod:`torch_ssgi.scenes`."""

from __future__ import annotations

__all__ = ["SceneError"]


class SceneError(ValueError):
    """A scene description is invalid, or cannot be read or rendered.

    The message is one line that names the field (``camera.fov_y``, ``objects[2].radius``, ...), what it got
    and what it expected, so the CLI can print it as is.

    Example:
        >>> raise SceneError("width: expected an int in [8, 8192], got 3")
        Traceback (most recent call last):
        ...
        torch_ssgi.scenes.errors.SceneError: width: expected an int in [8, 8192], got 3
    """
