"""Frames in and out: the project's ``.npz`` layout and OpenEXR files from renderers.

:mod:`torch_ssgi.io.npz` reads and writes the ``.npz`` layout; :mod:`torch_ssgi.io.exr` reads and writes
OpenEXR frames (one multi-layer file per frame, or one file per pass per frame) with the channel names and
conventions of :mod:`torch_ssgi.io.conventions`; :func:`torch_ssgi.io.frames.open_frames` streams either as
:class:`~torch_ssgi.io.frames.InputFrame` objects. Every output file is written atomically
(:mod:`torch_ssgi.io.atomic`). Errors are :class:`FramesError`, one line naming the file and the layer.
"""

from .errors import FramesError

__all__ = ["FramesError"]
