"""Real path-traced frames of torch_ssgi scenes, rendered by Mitsuba 3 (the ``render`` extra).

:func:`render_scene` returns the simulator's :class:`~torch_ssgi.scenes.SceneFrame` objects (same keys,
shapes and conventions) with real Monte-Carlo noise: ``noisy`` at a few samples per pixel, ``clean`` a
reference at thousands, and a pixel-centre G-buffer. ``torch-ssgi render`` writes them in the ``.npz``
layout of ``torch-ssgi simulate``. Renders are cached on disk (:mod:`torch_ssgi.render.cache`).

Mitsuba is imported on first use (:func:`~torch_ssgi.render._mitsuba.load_mitsuba`): without it, rendering
raises :class:`RendererUnavailable` (an ``ImportError``) saying how to install it.
"""

from ._mitsuba import RendererUnavailable
from .cache import CACHE_ENV, RenderCache, default_cache_folder
from .renderer import DEFAULT_REFERENCE_SPP, DEFAULT_SPP, LowReferenceWarning, render_scene

__all__ = [
    "CACHE_ENV",
    "DEFAULT_REFERENCE_SPP",
    "DEFAULT_SPP",
    "LowReferenceWarning",
    "RenderCache",
    "RendererUnavailable",
    "default_cache_folder",
    "render_scene",
]
