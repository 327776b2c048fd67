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
PASSES = {"bilateral_blur": "bilateral_blur.wgsl", "temporal_accum": "temporal_accum.wgsl"}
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
    """The composed WGSL of pass ``name`` (``"bilateral_blur"`` or ``"temporal_accum"``): common + pass."""
    if name not in PASSES:
        raise ValueError(f"name: expected one of {tuple(PASSES)}, got {name!r}")
    return f"{_read(COMMON)}\n// ---- {PASSES[name]} ----\n{_read(PASSES[name])}"


@dataclass(frozen=True)
class Pipeline:
    """A compiled compute pipeline with its explicit bind group layout."""

    pipeline: wgpu.GPUComputePipeline
    bind_group_layout: wgpu.GPUBindGroupLayout
    bindings: tuple[Binding, ...]


# Keyed by (id(device), name); the device is kept in the value so that its id cannot be reused.
_pipelines: dict[tuple[int, str], tuple[wgpu.GPUDevice, Pipeline]] = {}


def get_pipeline(device: wgpu.GPUDevice, name: str, bindings: tuple[Binding, ...]) -> Pipeline:
    """The pipeline of pass ``name`` on ``device``, compiled once per device and reused."""
    key = (id(device), name)
    hit = _pipelines.get(key)
    if hit is not None and hit[0] is device:
        return hit[1]
    module = device.create_shader_module(label=name, code=load_source(name))
    layout = device.create_bind_group_layout(label=name, entries=layout_entries(bindings))
    pipeline = device.create_compute_pipeline(
        label=name,
        layout=device.create_pipeline_layout(label=name, bind_group_layouts=[layout]),
        compute={"module": module, "entry_point": ENTRY_POINT},
    )
    result = Pipeline(pipeline, layout, bindings)
    _pipelines[key] = (device, result)
    return result
