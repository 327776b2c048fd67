"""WGSL declarations vs the host's binding tables (no GPU needed), and naga compilation of every pass."""

from __future__ import annotations

import re

import pytest

pytest.importorskip("wgpu", reason="needs the wgpu extra: pip install 'torch-ssgi[wgpu]'")

from torch_ssgi.wgpu import _bindings, _shaders  # noqa: E402

DECL = re.compile(r"@group\((\d+)\)\s*@binding\((\d+)\)\s*var(?:<(\w+)>)?\s+(\w+)\s*:\s*([^;]+);")
PASSES = {
    "bilateral_blur": (_bindings.BILATERAL_BINDINGS, _bindings.BLUR_PARAMS),
    "temporal_accum": (_bindings.TEMPORAL_BINDINGS, _bindings.TEMPORAL_PARAMS),
    "temporal_reproject": (_bindings.REPROJECT_BINDINGS, _bindings.REPROJECT_PARAMS),
    "atrous_blur": (_bindings.ATROUS_BINDINGS, _bindings.ATROUS_PARAMS),
    "firefly_clamp": (_bindings.FIREFLY_BINDINGS, _bindings.FIREFLY_PARAMS),
    "luminance_guide": (_bindings.GUIDE_BINDINGS, _bindings.GUIDE_PARAMS),
}


def _strip_comments(src: str) -> str:
    return re.sub(r"//[^\n]*", "", src)


def _declarations(src: str) -> list[tuple[int, int, str, str, str]]:
    return [
        (int(g), int(b), space or "", name, " ".join(t.split()))
        for g, b, space, name, t in DECL.findall(_strip_comments(src))
    ]


def _struct_fields(src: str, struct: str) -> list[tuple[str, str]]:
    body = re.search(rf"struct\s+{struct}\s*\{{([^}}]*)\}}", _strip_comments(src))
    assert body is not None, f"struct {struct} not found"
    return [(n, " ".join(t.split())) for n, t in re.findall(r"(\w+)\s*:\s*([^,]+),", body.group(1))]


def _pass_source(name: str) -> str:
    return (_shaders.shader_dir() / _shaders.PASSES[name]).read_text()


@pytest.mark.parametrize("name", sorted(PASSES))
def test_bindings_match_host_table(name):
    bindings, _ = PASSES[name]
    got = _declarations(_pass_source(name))
    want = [(_bindings.GROUP, b.index, b.address_space, b.name, b.wgsl_type) for b in bindings]
    assert sorted(got) == sorted(want)


@pytest.mark.parametrize("name", sorted(PASSES))
def test_params_struct_matches_host_packing(name):
    _, params = PASSES[name]
    assert _struct_fields(_pass_source(name), params.struct) == list(params.fields)
    assert params.dtype.itemsize % 16 == 0  # uniform buffers bind in 16-byte rows


def test_every_shader_is_checked():
    # A new .wgsl file is a pass of _shaders.PASSES, and this file checks its table.
    files = {f.name for f in _shaders.shader_dir().glob("*.wgsl")} - {_shaders.COMMON}
    assert files == set(_shaders.PASSES.values())
    assert set(PASSES) == set(_shaders.PASSES)


def test_common_declares_no_binding():
    assert _declarations(_shaders.load_source("bilateral_blur")) == _declarations(
        _pass_source("bilateral_blur")
    )
    assert _declarations((_shaders.shader_dir() / _shaders.COMMON).read_text()) == []


def test_seed_binding_names_and_indices():
    blur = {b.index: (b.name, b.wgsl_type) for b in _bindings.BILATERAL_BINDINGS}
    assert blur[0] == ("input_tex", "texture_2d<f32>")
    assert blur[1][0] == "depth_tex" and blur[2][0] == "normal_tex"
    assert blur[3] == ("output_tex", "texture_storage_2d<rgba16float, write>")
    temporal = {b.index: b.name for b in _bindings.TEMPORAL_BINDINGS}
    assert [temporal[i] for i in range(3)] == ["current_tex", "history_tex", "output_tex"]


def test_parser_sees_a_wrong_binding():
    src = _pass_source("bilateral_blur").replace("@binding(2) var normal_tex", "@binding(7) var normal_tex")
    want = [(0, b.index, b.address_space, b.name, b.wgsl_type) for b in _bindings.BILATERAL_BINDINGS]
    assert sorted(_declarations(src)) != sorted(want)


@pytest.mark.parametrize("name", sorted(PASSES))
def test_workgroup_and_bounds_check(name):
    src = _strip_comments(_pass_source(name))
    assert "@workgroup_size(16, 16)" in src
    if name == "bilateral_blur":
        # One invocation per COLS x ROWS block: its first pixel is tested, and every pixel's store.
        assert re.search(r"let x0 = i32\(gid\.x\) \* COLS;\s*let y0 = i32\(gid\.y\) \* ROWS;", src)
        assert re.search(r"if \(x0 >= size\.x \|\| y0 >= size\.y\) \{\s*return;", src)
        assert re.search(
            r"if \(q\.x < size\.x && q\.y < size\.y\) \{\s*[^}]*textureStore\(output_tex, q,", src
        )
    else:
        assert re.search(r"if \(gid\.x >= size\.x \|\| gid\.y >= size\.y\) \{\s*return;", src)


def test_blur_block_matches_host():
    from torch_ssgi.wgpu.bilateral import BLOCK

    src = _strip_comments(_pass_source("bilateral_blur"))
    cols, rows = re.findall(r"const COLS: i32 = (\d+);", src), re.findall(r"const ROWS: i32 = (\d+);", src)
    assert (cols, rows) == ([str(BLOCK[0])], [str(BLOCK[1])])


def test_layout_entries_follow_types():
    entries = {e["binding"]: e for e in _bindings.layout_entries(_bindings.TEMPORAL_BINDINGS)}
    assert entries[1]["texture"]["sample_type"] == "unfilterable-float"
    assert entries[2]["storage_texture"]["format"] == "rgba16float"
    assert entries[4]["storage_texture"]["format"] == "rgba32float"
    assert entries[3]["buffer"]["type"] == "uniform"


def test_params_pack_checks_members():
    with pytest.raises(ValueError, match="expected members"):
        _bindings.TEMPORAL_PARAMS.pack(size=(1, 1), blend_factor=0.1)
    data = _bindings.TEMPORAL_PARAMS.pack(size=(3, 2), blend_factor=0.5, history_empty=1)
    assert len(data) == 16 and data[:8] == (3).to_bytes(4, "little") + (2).to_bytes(4, "little")


@pytest.mark.parametrize("name", sorted(PASSES))
def test_shader_compiles_with_naga(wgpu_device, name):
    wgpu_device.create_shader_module(code=_shaders.load_source(name))


@pytest.mark.parametrize("name", sorted(PASSES))
def test_naga_rejects_a_broken_shader(wgpu_device, name):
    broken = _shaders.load_source(name).replace("fn main(", "fn main(oops: f32, ")
    with pytest.raises(Exception, match="(?i)(argument|binding|entry|location|error)"):
        wgpu_device.create_shader_module(code=broken)


@pytest.mark.parametrize(
    "module",
    [
        "_device",
        "bilateral",
        "temporal",
        "tensor_blur",
        "tensor_temporal",
        "reproject",
        "tensor_reproject",
        "atrous",
    ],
)
def test_docstring_examples_run(wgpu_device, module):
    import doctest
    import importlib

    mod = importlib.import_module(f"torch_ssgi.wgpu.{module}")
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
