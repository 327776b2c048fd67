"""Binding tables and uniform layouts of the WGSL passes, declared once.

The host builds every bind group layout and bind group from these tables, and
``tests/test_wgpu_bindings.py`` parses each ``.wgsl`` file and checks its ``@group/@binding`` declarations
(index, name, address space, type) and its params struct against them. The layout of each binding is
derived from its WGSL type, never guessed from its name.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ATROUS_BINDINGS",
    "ATROUS_PARAMS",
    "BILATERAL_BINDINGS",
    "BLUR_PARAMS",
    "FIREFLY_BINDINGS",
    "FIREFLY_PARAMS",
    "GROUP",
    "GUIDE_BINDINGS",
    "GUIDE_PARAMS",
    "REPROJECT_BINDINGS",
    "REPROJECT_PARAMS",
    "TEMPORAL_BINDINGS",
    "TEMPORAL_PARAMS",
    "Binding",
    "ParamsLayout",
    "layout_entries",
]

#: Every pass uses one bind group.
GROUP = 0

_STORAGE = re.compile(r"texture_storage_2d<(\w+),\s*(write|read|read_write)>")
_ACCESS = {"write": "write-only", "read": "read-only", "read_write": "read-write"}


@dataclass(frozen=True)
class Binding:
    """One ``@group(0) @binding(index) var<address_space> name: wgsl_type;`` declaration.

    Attributes:
        index: the binding index.
        name: the variable name in the shader.
        wgsl_type: the declared type, e.g. ``"texture_2d<f32>"``,
            ``"texture_storage_2d<rgba16float, write>"`` or a struct name for a uniform.
        address_space: ``"uniform"`` for a uniform buffer, ``""`` for a texture (handle).
    """

    index: int
    name: str
    wgsl_type: str
    address_space: str = ""

    def layout_entry(self) -> dict:
        """The ``create_bind_group_layout`` entry for this binding (compute stage only)."""
        import wgpu

        entry: dict = {"binding": self.index, "visibility": wgpu.ShaderStage.COMPUTE}
        storage = _STORAGE.fullmatch(self.wgsl_type)
        if self.address_space == "uniform":
            entry["buffer"] = {"type": wgpu.BufferBindingType.uniform}
        elif self.wgsl_type == "texture_2d<f32>":
            # r32float / rgba32float are not filterable without a feature: an explicit layout must say
            # "unfilterable-float" (filterable formats such as rgba16float bind to it too).
            entry["texture"] = {
                "sample_type": wgpu.TextureSampleType.unfilterable_float,
                "view_dimension": wgpu.TextureViewDimension.d2,
            }
        elif storage is not None:
            entry["storage_texture"] = {
                "access": _ACCESS[storage.group(2)],
                "format": storage.group(1),
                "view_dimension": wgpu.TextureViewDimension.d2,
            }
        else:
            raise ValueError(f"binding {self.name!r}: unsupported WGSL type {self.wgsl_type!r}")
        return entry


def layout_entries(bindings: tuple[Binding, ...]) -> list[dict]:
    """Bind group layout entries of a pass, in binding order."""
    return [b.layout_entry() for b in bindings]


@dataclass(frozen=True)
class ParamsLayout:
    """A uniform struct: its WGSL name and its members ``(name, wgsl_type)`` in declaration order.

    Every member is a 4-byte scalar (``u32``, ``f32``) or a ``vec2<u32>`` at an 8-aligned offset, and the
    struct is padded to a multiple of 16 bytes by explicit ``_pad`` members, so the numpy packing below is
    byte-for-byte the WGSL layout.
    """

    struct: str
    fields: tuple[tuple[str, str], ...]

    @property
    def dtype(self) -> np.dtype:
        kinds = {"u32": ("<u4", ()), "f32": ("<f4", ()), "vec2<u32>": ("<u4", (2,))}
        return np.dtype([(name, *kinds[t]) for name, t in self.fields])

    def pack(self, **values) -> bytes:
        """The struct's bytes; every member not starting with ``_`` must be given."""
        want = {name for name, _ in self.fields if not name.startswith("_")}
        if set(values) != want:
            raise ValueError(f"{self.struct}: expected members {sorted(want)}, got {sorted(values)}")
        record = np.zeros((), dtype=self.dtype)
        for name, value in values.items():
            record[name] = value
        data = record.tobytes()
        assert len(data) % 16 == 0, f"{self.struct}: {len(data)} bytes is not a multiple of 16"
        return data


BILATERAL_BINDINGS: tuple[Binding, ...] = (
    Binding(0, "input_tex", "texture_2d<f32>"),
    Binding(1, "depth_tex", "texture_2d<f32>"),
    Binding(2, "normal_tex", "texture_2d<f32>"),
    Binding(3, "output_tex", "texture_storage_2d<rgba16float, write>"),
    Binding(4, "params", "BlurParams", "uniform"),
)

BLUR_PARAMS = ParamsLayout(
    "BlurParams",
    (
        ("size", "vec2<u32>"),
        ("radius", "u32"),
        ("_pad0", "u32"),
        ("sigma_spatial", "f32"),
        ("inv_sigma_depth", "f32"),
        ("sigma_normal", "f32"),
        ("_pad1", "u32"),
    ),
)

TEMPORAL_BINDINGS: tuple[Binding, ...] = (
    Binding(0, "current_tex", "texture_2d<f32>"),
    Binding(1, "history_tex", "texture_2d<f32>"),
    Binding(2, "output_tex", "texture_storage_2d<rgba16float, write>"),
    Binding(3, "params", "TemporalParams", "uniform"),
    Binding(4, "new_history_tex", "texture_storage_2d<rgba32float, write>"),
)

TEMPORAL_PARAMS = ParamsLayout(
    "TemporalParams",
    (
        ("size", "vec2<u32>"),
        ("blend_factor", "f32"),
        ("history_empty", "u32"),
    ),
)

#: The moving-mode pass (shaders/temporal_reproject.wgsl): current frame and G-buffer, the previous frame's
#: float32 history (radiance, aux = depth + normal, length), the float16 output and the new history.
REPROJECT_BINDINGS: tuple[Binding, ...] = (
    Binding(0, "current_tex", "texture_2d<f32>"),
    Binding(1, "motion_tex", "texture_2d<f32>"),
    Binding(2, "depth_tex", "texture_2d<f32>"),
    Binding(3, "normal_tex", "texture_2d<f32>"),
    Binding(4, "prev_history_tex", "texture_2d<f32>"),
    Binding(5, "prev_aux_tex", "texture_2d<f32>"),
    Binding(6, "prev_length_tex", "texture_2d<f32>"),
    Binding(7, "output_tex", "texture_storage_2d<rgba16float, write>"),
    Binding(8, "params", "ReprojectParams", "uniform"),
    Binding(9, "history_out", "texture_storage_2d<rgba32float, write>"),
    Binding(10, "aux_out", "texture_storage_2d<rgba32float, write>"),
    Binding(11, "length_out", "texture_storage_2d<r32float, write>"),
)

REPROJECT_PARAMS = ParamsLayout(
    "ReprojectParams",
    (
        ("size", "vec2<u32>"),
        ("blend_factor", "f32"),
        ("history_empty", "u32"),
        ("history_length", "u32"),
        ("max_history", "f32"),
        ("clamp_history", "u32"),
        ("clamp_gamma", "f32"),
        ("ycocg", "u32"),
        ("depth_threshold", "f32"),
        ("normal_threshold", "f32"),
        ("channels", "u32"),
    ),
)

#: One a-trous pass (shaders/atrous_blur.wgsl): float32 in and out, so passes chain at full precision;
#: ``guide_tex`` is the luminance guide (read by pass 0 with ``use_guide``; bound and unread otherwise).
ATROUS_BINDINGS: tuple[Binding, ...] = (
    Binding(0, "input_tex", "texture_2d<f32>"),
    Binding(1, "depth_tex", "texture_2d<f32>"),
    Binding(2, "normal_tex", "texture_2d<f32>"),
    Binding(3, "variance_tex", "texture_2d<f32>"),
    Binding(4, "output_tex", "texture_storage_2d<rgba32float, write>"),
    Binding(5, "variance_out", "texture_storage_2d<r32float, write>"),
    Binding(6, "params", "AtrousParams", "uniform"),
    Binding(7, "guide_tex", "texture_2d<f32>"),
)

ATROUS_PARAMS = ParamsLayout(
    "AtrousParams",
    (
        ("size", "vec2<u32>"),
        ("radius", "u32"),
        ("step", "u32"),
        ("sigma_spatial", "f32"),
        ("inv_sigma_depth", "f32"),
        ("sigma_normal", "f32"),
        ("sigma_luminance", "f32"),
        ("channels", "u32"),
        ("use_luminance", "u32"),
        ("depth_scale", "f32"),
        ("use_guide", "u32"),
    ),
)

#: The luminance guide of the a-trous filter's pass 0 (shaders/luminance_guide.wgsl): float32 out.
GUIDE_BINDINGS: tuple[Binding, ...] = (
    Binding(0, "input_tex", "texture_2d<f32>"),
    Binding(1, "depth_tex", "texture_2d<f32>"),
    Binding(2, "normal_tex", "texture_2d<f32>"),
    Binding(3, "guide_out", "texture_storage_2d<r32float, write>"),
    Binding(4, "params", "GuideParams", "uniform"),
)

GUIDE_PARAMS = ParamsLayout(
    "GuideParams",
    (
        ("size", "vec2<u32>"),
        ("channels", "u32"),
        ("_pad0", "u32"),
    ),
)

#: The firefly clamp (shaders/firefly_clamp.wgsl).
FIREFLY_BINDINGS: tuple[Binding, ...] = (
    Binding(0, "input_tex", "texture_2d<f32>"),
    Binding(1, "depth_tex", "texture_2d<f32>"),
    Binding(2, "normal_tex", "texture_2d<f32>"),
    Binding(3, "output_tex", "texture_storage_2d<rgba32float, write>"),
    Binding(4, "params", "FireflyParams", "uniform"),
)

FIREFLY_PARAMS = ParamsLayout(
    "FireflyParams",
    (
        ("size", "vec2<u32>"),
        ("radius", "u32"),
        ("channels", "u32"),
        ("k_sigma", "f32"),
        ("_pad0", "u32"),
        ("_pad1", "u32"),
        ("_pad2", "u32"),
    ),
)
