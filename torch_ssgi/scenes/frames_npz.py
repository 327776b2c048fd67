"""The ``.npz`` frame layout; moved to :mod:`torch_ssgi.io.npz` (this import path keeps working)."""

from ..io.npz import FramesError, GBufferFrames, read_frames, write_frames

__all__ = ["FramesError", "GBufferFrames", "read_frames", "write_frames"]
