"""The one error type of frame input and output: a message naming the file, the layer and the expectation."""

from __future__ import annotations

__all__ = ["FramesError"]


class FramesError(ValueError):
    """Frames that are missing, unreadable, or do not follow their layout; one line naming file and layer."""
