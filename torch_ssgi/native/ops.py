"""The native operators, one import for :mod:`torch_ssgi.strategy`: every ``torch_ssgi::*_native`` custom op.

Each op lives in its own module beside this one (registration, fake implementation, autograd through the
torch path); this module only gathers them, so that the torch ops reach native code through
:func:`torch_ssgi.strategy.native_op` and never import this package themselves.
"""

from __future__ import annotations

from .albedo_op import albedo_divide_native, albedo_restore_native_
from .atrous_op import atrous_native
from .bilateral_op import bilateral_blur_native
from .emitters_op import emitter_segment_native, emitters_native
from .firefly_op import firefly_native
from .temporal_op import (
    temporal_moving_into,
    temporal_moving_native,
    temporal_moving_native_,
    temporal_seed_into,
    temporal_seed_native,
    temporal_seed_native_,
)

__all__ = [
    "albedo_divide_native",
    "albedo_restore_native_",
    "atrous_native",
    "bilateral_blur_native",
    "emitter_segment_native",
    "emitters_native",
    "firefly_native",
    "temporal_moving_native",
    "temporal_moving_native_",
    "temporal_moving_into",
    "temporal_seed_native",
    "temporal_seed_native_",
    "temporal_seed_into",
]
