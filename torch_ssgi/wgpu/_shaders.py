"""Shader sources and the per-device pipeline cache.

Shaders ship in the wheel at ``torch_ssgi/shaders`` (hatch force-include) and live at the repository root
``shaders/`` in a checkout; both places are searched, the installed one first. Each pass is compiled as
``common.wgsl`` followed by the pass's own file.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import wgpu

from ._bindings import Binding, layout_entries

__all__ = ["COMMON", "PASSES", "Pipeline", "get_pipeline", "load_source", "shader_dir"]

#: The file every pass is composed after.
COMMON = "common.wgsl"
#: Pass name -> shader file (named after its Python twin).
PASSES = {
    "bilateral_blur": "bilateral_blur.wgsl",
    "temporal_accum": "temporal_accum.wgsl",
    "temporal_reproject": "temporal_reproject.wgsl",
    "atrous_blur": "atrous_blur.wgsl",
    "firefly_clamp": "firefly_clamp.wgsl",
    "luminance_guide": "luminance_guide.wgsl",
}
ENTRY_POINT = "main"

_PACKAGE = Path(__file__).resolve().parent.parent
_CANDIDATES = (_PACKAGE / "shaders", _PACKAGE.parent / "shaders")


def shader_dir() -> Path:
    """The folder holding the ``.wgsl`` files: ``torch_ssgi/shaders`` (wheel) or ``<repo>/shaders``."""
    for folder in _CANDIDATES:
        if (folder / COMMON).is_file():
            return folder
    raise FileNotFoundError(f"WGSL shaders not found; looked in {', '.join(map(str, _CANDIDATES))}")


@cache
def _read(filename: str) -> str:
    return (shader_dir() / filename).read_text(encoding="utf-8")


def load_source(name: str) -> str:
    """The composed WGSL of pass ``name`` (a key of :data:`PASSES`): common + pass."""
    if name not in PASSES:
        raise ValueError(f"name: expected one of {tuple(PASSES)}, got {name!r}")
    return f"{_read(COMMON)}\n// ---- {PASSES[name]} ----\n{_read(PASSES[name])}"


@dataclass(frozen=True)
class Pipeline:
    """A compiled compute pipeline with its explicit bind group layout."""

    pipeline: wgpu.GPUComputePipeline
    bind_group_layout: wgpu.GPUBindGroupLayout
    bindings: tuple[Binding, ...]


# Keyed by (id(device), name[, constants]); the device is kept in the value so that its id cannot be reused.
_layouts: dict[tuple[int, str], tuple[wgpu.GPUDevice, wgpu.GPUBindGroupLayout]] = {}
_pipelines: dict[tuple, tuple[wgpu.GPUDevice, Pipeline]] = {}


def _cached(cache: dict, key: tuple, device: wgpu.GPUDevice, make):
    hit = cache.get(key)
    if hit is None or hit[0] is not device:
        hit = (device, make())
        cache[key] = hit
    return hit[1]


def get_pipeline(
    device: wgpu.GPUDevice, name: str, bindings: tuple[Binding, ...], constants: dict[str, int] | None = None
) -> Pipeline:
    """The pipeline of pass ``name`` on ``device``, compiled once per device and per set of constants.

    Args:
        device: the wgpu device.
        name: the pass (a key of ``PASSES``).
        bindings: its binding table; the bind group layout is built from it, once per device, and shared
            by every variant of the pass, so one bind group fits them all.
        constants: values of the shader's pipeline-overridable constants (``override`` declarations).
    """
    constants = dict(constants or {})
    layout = _cached(
        _layouts,
        (id(device), name),
        device,
        lambda: device.create_bind_group_layout(label=name, entries=layout_entries(bindings)),
    )

    def make() -> Pipeline:
        module = _cached(
            _pipelines,
            (id(device), name, "module"),
            device,
            lambda: device.create_shader_module(label=name, code=load_source(name)),
        )
        stage = {"module": module, "entry_point": ENTRY_POINT}
        if constants:
            stage["constants"] = constants
        pipeline = device.create_compute_pipeline(
            label=name,
            layout=device.create_pipeline_layout(label=name, bind_group_layouts=[layout]),
            compute=stage,
        )
        return Pipeline(pipeline, layout, bindings)

    return _cached(_pipelines, (id(device), name, tuple(sorted(constants.items()))), device, make)
