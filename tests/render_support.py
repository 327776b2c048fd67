"""Shared by tests/test_render_*.py: Mitsuba or a skip (a failure under CI=true), and tiny scenes."""

from __future__ import annotations

import dataclasses
import os
import warnings

import pytest

from torch_ssgi.scenes import builtin_scene


def require_mitsuba() -> None:
    """Skips the calling test when Mitsuba is missing; under CI=true (setup.sh installs it) fails instead."""
    from torch_ssgi.render import RendererUnavailable
    from torch_ssgi.render._mitsuba import load_mitsuba

    try:
        load_mitsuba()
    except RendererUnavailable as err:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but {err}")
        pytest.skip(str(err))


def tiny(name: str, width: int = 16, height: int = 12, frames: int = 1, **changes):
    """A built-in scene at a CI-sized resolution."""
    return dataclasses.replace(builtin_scene(name), width=width, height=height, frames=frames, **changes)


def quiet_render(scene, **kwargs):
    """render_scene with a low reference (the LowReferenceWarning filtered) and no cache unless given."""
    from torch_ssgi.render import LowReferenceWarning, render_scene

    kwargs.setdefault("spp", 2)
    kwargs.setdefault("reference_spp", 16)
    kwargs.setdefault("cache", False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LowReferenceWarning)
        return render_scene(scene, **kwargs)
