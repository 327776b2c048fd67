"""EXR input and output: renderer namings and their conventions, pinned on files Blender and Mitsuba wrote.

tests/data/blender/ was rendered by Blender 5.0.1 Cycles (scripts/make_blender_fixtures.py) and
tests/data/mitsuba/ by Mitsuba 3.9.1 (scripts/make_mitsuba_fixtures.py); each folder's scene.json holds the
camera and plane the expected values are computed from here.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import OpenEXR
import pytest
import torch

from torch_ssgi.io import FramesError
from torch_ssgi.io.conventions import distance_to_view_depth
from torch_ssgi.io.exr import read_exr
from torch_ssgi.io.exr_sequence import ExrSource, find_frames
from torch_ssgi.io.frames import open_frames
from torch_ssgi.sequence import DenoiseSettings, denoise_sequence

DATA = Path(__file__).parent / "data"
BLENDER, MITSUBA = DATA / "blender", DATA / "mitsuba"


def scene_of(folder: Path) -> dict:
    return json.loads((folder / "scene.json").read_text())


def plane_footprint(
    scene: dict, camera_xy: tuple[float, float], focal: float
) -> tuple[np.ndarray, np.ndarray]:
    """(inside, outside): pixels whose footprint, grown by one pixel (the renderers' pixel filters reach
    that far), sees only the plane / only the background, for a camera looking down -z."""
    W, H, Z = scene["width"], scene["height"], scene["plane_distance"]
    hx, hy = scene["plane_half_size"]

    def world(px, py):  # image x right, y down -> world x right, y up on the plane z = 0
        return camera_xy[0] + (px - W / 2) / focal * Z, camera_xy[1] - (py - H / 2) / focal * Z

    x0, y0 = world(np.arange(W)[None, :] - 1, np.arange(H)[:, None] - 1)
    x1, y1 = world(np.arange(W)[None, :] + 2, np.arange(H)[:, None] + 2)
    inside = (
        (np.minimum(x0, x1) > -hx)
        & (np.maximum(x0, x1) < hx)
        & (np.minimum(y0, y1) > -hy)
        & (np.maximum(y0, y1) < hy)
    )
    outside = (
        (np.maximum(x0, x1) < -hx)
        | (np.minimum(x0, x1) > hx)
        | (np.maximum(y0, y1) < -hy)
        | (np.minimum(y0, y1) > hy)
    )
    return inside, outside


# ---- Blender Cycles 5.0.1 ----


def test_blender_naming_is_detected_and_resolved():
    src = ExrSource(BLENDER, albedo="DiffCol")
    assert src.naming.name == "blender" and src.frames == 3 and src.size == (16, 24)
    assert src.roles == {
        "radiance": ("ViewLayer.Combined.R", "ViewLayer.Combined.G", "ViewLayer.Combined.B"),
        "depth": ("ViewLayer.Depth.Z",),
        "normal": ("ViewLayer.Normal.X", "ViewLayer.Normal.Y", "ViewLayer.Normal.Z"),
        "motion": ("ViewLayer.Vector.X", "ViewLayer.Vector.Y"),
        "albedo": ("ViewLayer.Diffuse Color.R", "ViewLayer.Diffuse Color.G", "ViewLayer.Diffuse Color.B"),
    }


def test_blender_depth_is_view_depth_and_background_is_no_geometry():
    scene = scene_of(BLENDER)
    step = scene["camera_step_per_frame_xy_up"]
    background = 0
    for k, frame in enumerate(ExrSource(BLENDER)):
        inside, outside = plane_footprint(scene, (step[0] * k, step[1] * k), scene["focal_px"])
        assert inside.sum() > 100
        background += outside.sum()
        depth = frame.depth[0, 0].numpy()
        # The plane faces the camera: its view depth is 5 everywhere; a distance would be 5.2 in the corners.
        np.testing.assert_allclose(depth[inside], scene["plane_distance"], rtol=1e-6)
        assert np.isposinf(depth[outside]).all()  # Cycles' 1e10 -> inf
        normal = frame.normal[0].numpy()
        np.testing.assert_allclose(
            normal[:, inside], np.array([[0], [0], [1]]).repeat(inside.sum(), 1), atol=1e-6
        )
        assert (normal[:, outside] == 0).all()
    assert background > 10


def test_blender_vector_becomes_backward_motion_y_down():
    scene = scene_of(BLENDER)
    f, step, Z = scene["focal_px"], scene["camera_step_per_frame_xy_up"], scene["plane_distance"]
    # The camera moves right and up: the plane moves left and down on screen, so the surface at a pixel
    # was to the right (+x) and above (-y, rows grow downwards) in the previous frame.
    want = (f * step[0] / Z, -f * step[1] / Z)
    for k, frame in enumerate(ExrSource(BLENDER)):
        inside, _ = plane_footprint(scene, (step[0] * k, step[1] * k), f)
        motion = frame.motion[0].numpy()
        np.testing.assert_allclose(motion[0][inside], want[0], rtol=1e-4)
        np.testing.assert_allclose(motion[1][inside], want[1], rtol=1e-4)
    raw = read_exr(BLENDER / "frame_0002.exr")
    assert raw.channel("ViewLayer.Vector.Y").pixels.max() > 0  # the file's own sign is y up


def test_blender_reprojection_with_the_converted_motion_lands_on_the_previous_frame():
    frames = list(ExrSource(BLENDER))
    prev, cur = frames[1], frames[2]
    H, W = cur.depth.shape[-2:]
    ys, xs = torch.meshgrid(torch.arange(H), torch.arange(W), indexing="ij")
    px = (xs + cur.motion[0, 0]).round().long()
    py = (ys + cur.motion[0, 1]).round().long()
    ok = torch.isfinite(cur.depth[0, 0]) & (px >= 0) & (px < W) & (py >= 0) & (py < H)
    assert ok.sum() > 100
    assert torch.isfinite(prev.depth[0, 0][py[ok], px[ok]]).float().mean() > 0.97  # it was on the plane too


def test_blender_denoise_writes_the_same_files_with_only_rgb_replaced(tmp_path):
    out = tmp_path / "out"
    result = denoise_sequence(BLENDER / "frame_####.exr", out, DenoiseSettings(albedo="DiffCol"))
    names = ["frame_0001.exr", "frame_0002.exr", "frame_0003.exr"]
    assert [p.name for p in result.outputs] == names
    assert sorted(p.name for p in out.iterdir()) == [*names, "preview.png"]
    for name in names:
        a, b = read_exr(BLENDER / name), read_exr(out / name)
        assert [p.name for p in a.parts] == [p.name for p in b.parts]
        for pa, pb in zip(a.parts, b.parts, strict=True):
            assert {k: str(v) for k, v in pa.header.items()} == {k: str(v) for k, v in pb.header.items()}
            for channel, ca in pa.channels.items():
                cb = pb.channels[channel]
                assert ca.pixels.dtype == cb.pixels.dtype, channel  # Combined stays half
                if channel in ("ViewLayer.Combined.R", "ViewLayer.Combined.G", "ViewLayer.Combined.B"):
                    assert not np.array_equal(ca.pixels, cb.pixels) and np.isfinite(cb.pixels).all()
                else:
                    np.testing.assert_array_equal(ca.pixels, cb.pixels, err_msg=channel)


def test_map_picks_another_radiance_layer(tmp_path):
    settings = DenoiseSettings(layer_map={"radiance": "Diffuse Color"}, temporal=False)
    denoise_sequence(BLENDER, tmp_path, settings)
    a, b = read_exr(BLENDER / "frame_0001.exr"), read_exr(tmp_path / "frame_0001.exr")
    assert np.array_equal(a.channel("ViewLayer.Combined.R").pixels, b.channel("ViewLayer.Combined.R").pixels)
    assert not np.array_equal(
        a.channel("ViewLayer.Diffuse Color.R").pixels, b.channel("ViewLayer.Diffuse Color.R").pixels
    )
    with pytest.raises(
        FramesError, match=r"radiance: no layer 'Glossy'; layers: ViewLayer.Combined \(A,B,G,R\)"
    ):
        ExrSource(BLENDER, layer_map={"radiance": "Glossy"})
    with pytest.raises(
        FramesError, match=r"depth: layer 'ViewLayer.Vector' has channels W,X,Y,Z; expected Z"
    ):
        ExrSource(BLENDER, layer_map={"depth": "ViewLayer.Vector"})
    # One channel's full name is a layer too.
    assert ExrSource(BLENDER, layer_map={"depth": "ViewLayer.Depth.Z"}).roles["depth"] == (
        "ViewLayer.Depth.Z",
    )


# ---- Mitsuba 3.9.1 ----


def test_mitsuba_depth_is_a_distance_converted_with_the_fov():
    scene = scene_of(MITSUBA)
    with pytest.raises(FramesError, match=r"depth 'depth.T' is a distance along the camera ray .*give --fov"):
        ExrSource(MITSUBA)
    src = ExrSource(MITSUBA, fov=scene["fov_deg_horizontal"], albedo="albedo")
    assert src.naming.name == "mitsuba" and src.roles["motion"] is None
    assert src.roles["normal"] == ("sh_normal.X", "sh_normal.Y", "sh_normal.Z")
    W = scene["width"]
    focal = (W / 2) / math.tan(math.radians(scene["fov_deg_horizontal"]) / 2)
    inside, outside = plane_footprint(scene, (0.0, 0.0), focal)
    raw = read_exr(MITSUBA / "frame_0001.exr").channel("depth.T").pixels
    assert raw[inside].max() > 5.1  # the file holds distances: the corners of the plane are further
    for frame in src:
        depth = frame.depth[0, 0].numpy()
        np.testing.assert_allclose(
            depth[inside], scene["plane_distance"], atol=0.03
        )  # sample jitter in the pixel
        assert np.isposinf(depth[outside]).all()  # Mitsuba's 0 -> inf
        assert frame.motion is None
        np.testing.assert_allclose(frame.normal[0, 2].numpy()[inside], 1.0, atol=1e-6)
        np.testing.assert_allclose(
            frame.albedo[0, :, inside].T.numpy(), [scene["albedo"]] * int(inside.sum()), atol=1e-6
        )


def test_distance_to_view_depth_undoes_the_ray_length():
    H, W, fov = 5, 8, 70.0
    f = (W / 2) / math.tan(math.radians(fov) / 2)
    u = (np.arange(W) + 0.5 - W / 2) / f
    v = (np.arange(H) + 0.5 - H / 2) / f
    distance = 3.0 * np.sqrt(1 + u[None] ** 2 + v[:, None] ** 2)  # a plane at view depth 3
    got = distance_to_view_depth(torch.from_numpy(distance).float()[None, None], fov)
    torch.testing.assert_close(got, torch.full((1, 1, H, W), 3.0))
    with pytest.raises(ValueError, match=r"fov: expected degrees in \(0, 180\)"):
        distance_to_view_depth(got, 180.0)


# ---- plain naming, written here ----


def plain_frame(path: Path, H=7, W=11, seed=0, *, dtype=np.float32, motion=True, extra=None, header=None):
    """R,G,B,A / Z / N.X,N.Y,N.Z / motion.X,motion.Y with known values; returns them."""
    rng = np.random.default_rng(seed)
    rgb = rng.random((3, H, W)).astype(dtype)
    depth = np.full((H, W), 2.0, np.float32)
    depth[:, W // 2 :] = 4.0
    depth[0, 0] = np.inf
    normal = np.zeros((3, H, W), np.float32)
    normal[2] = 1
    channels = {"R": rgb[0], "G": rgb[1], "B": rgb[2], "A": np.full((H, W), 0.5, dtype), "Z": depth}
    channels.update({f"N.{c}": normal[i] for i, c in enumerate("XYZ")})
    mv = np.stack([np.full((H, W), 0.25, np.float32), np.full((H, W), -0.5, np.float32)])
    if motion:
        channels.update({"motion.X": mv[0], "motion.Y": mv[1]})
    channels.update(extra or {})
    hdr = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, **(header or {})}
    OpenEXR.File(hdr, channels).write(str(path))
    return {"rgb": rgb, "depth": depth, "normal": normal, "motion": mv}


def test_plain_naming_reads_values_as_written(tmp_path):
    want = plain_frame(tmp_path / "frame_0007.exr")
    src = open_frames(tmp_path / "frame_0007.exr")
    assert src.naming.name == "plain" and src.frames == 1
    frame = next(iter(src))
    assert frame.number == 7 and frame.name == "frame_0007.exr"
    np.testing.assert_array_equal(frame.radiance[0].numpy(), want["rgb"])
    np.testing.assert_array_equal(frame.depth[0, 0].numpy(), want["depth"])  # inf stays inf
    np.testing.assert_array_equal(frame.normal[0].numpy(), want["normal"])
    np.testing.assert_array_equal(frame.motion[0].numpy(), want["motion"])  # already backward, y down
    for t in (frame.radiance, frame.depth, frame.normal, frame.motion):
        assert t.dtype == torch.float32 and t.is_contiguous() and t.ndim == 4


def test_plain_denoise_equals_the_denoiser_and_copies_the_rest(tmp_path):
    ids = np.arange(77, dtype=np.uint32).reshape(7, 11)
    (tmp_path / "in").mkdir()
    frames = [
        plain_frame(tmp_path / "in" / f"shot.{n:03d}.exr", seed=n, extra={"id": ids}, header={"note": "kept"})
        for n in (1, 2, 3)
    ]
    settings = DenoiseSettings(preset="quality")
    denoise_sequence(tmp_path / "in" / "shot.###.exr", tmp_path / "out", settings)
    den = settings.denoiser()
    for n, want in zip((1, 2, 3), frames, strict=True):
        x = torch.from_numpy(want["rgb"])[None]
        d = torch.from_numpy(want["depth"])[None, None]
        ref = den(x, d, torch.from_numpy(want["normal"])[None], torch.from_numpy(want["motion"])[None])
        out = read_exr(tmp_path / "out" / f"shot.{n:03d}.exr")
        got = np.stack([out.channel(c).pixels for c in "RGB"])
        assert got.dtype == np.float32
        np.testing.assert_array_equal(got, ref[0].numpy())
        np.testing.assert_array_equal(out.channel("A").pixels, np.full((7, 11), 0.5, np.float32))
        np.testing.assert_array_equal(out.channel("id").pixels, ids)
        np.testing.assert_array_equal(out.channel("Z").pixels, want["depth"])
        assert out.parts[0].header["note"] == "kept" and not out.multipart


def test_half_stores_the_denoised_channels_as_float16(tmp_path):
    (tmp_path / "in").mkdir()
    plain_frame(tmp_path / "in" / "f_1.exr")
    denoise_sequence(tmp_path / "in", tmp_path / "out", DenoiseSettings(half=True, temporal=False))
    out = read_exr(tmp_path / "out" / "f_1.exr")
    assert {c: out.channel(c).pixels.dtype for c in ("R", "G", "B", "A", "Z")} == {
        "R": np.float16,
        "G": np.float16,
        "B": np.float16,
        "A": np.float32,
        "Z": np.float32,
    }


def test_gaps_in_frame_numbers_restart_the_history(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    for n in (1, 2, 4, 5):
        plain_frame(folder / f"frame_{n:04d}.exr", seed=n)
    result = denoise_sequence(folder, tmp_path / "out", DenoiseSettings(cuts=(5,)))
    assert result.resets == (4, 5) and result.frames == 4


def test_one_file_per_pass_per_frame(tmp_path):
    folder = tmp_path / "passes"
    folder.mkdir()
    rng = np.random.default_rng(1)
    H, W = 6, 9
    for n in (1, 2):
        rgba = {c: rng.random((H, W)).astype(np.float32) for c in "RGBA"}
        OpenEXR.File({}, rgba).write(str(folder / f"Combined_{n:04d}.exr"))
        OpenEXR.File({}, {"V": np.full((H, W), 3.0, np.float32)}).write(str(folder / f"Depth_{n:04d}.exr"))
        normal = {"X": np.zeros((H, W), "f"), "Y": np.zeros((H, W), "f"), "Z": np.ones((H, W), "f")}
        OpenEXR.File({}, normal).write(str(folder / f"Normal_{n:04d}.exr"))
    frames = find_frames(folder)
    assert [sorted(f.files) for f in frames] == [["Combined", "Depth", "Normal"]] * 2
    src = ExrSource(folder)
    assert src.roles["depth"] == ("Depth.V",) and src.roles["radiance"][0] == "Combined.R"
    result = denoise_sequence(folder, tmp_path / "out")
    assert [p.name for p in result.outputs] == ["Combined_0001.exr", "Combined_0002.exr"]
    (folder / "Depth_0002.exr").unlink()
    with pytest.raises(
        FramesError,
        match=r"frame-count mismatch between passes: Combined 2, Depth 1, Normal 2; "
        r"pass 'Depth' lacks frame\(s\) 2",
    ):
        ExrSource(folder)


def test_simulated_exr_reads_back_as_the_simulator_made_it(tmp_path):
    import dataclasses

    from torch_ssgi.scenes import SceneSimulator, builtin_scene
    from torch_ssgi.scenes.exr_export import write_exr_frames

    scene = dataclasses.replace(builtin_scene("moving-camera"), width=40, height=28, frames=3)
    write_exr_frames(scene, tmp_path / "sim")
    src = ExrSource(tmp_path / "sim", albedo="DiffCol")
    assert src.naming.name == "blender"
    for got, want in zip(src, SceneSimulator(scene), strict=True):
        assert got.number == want.index + 1
        torch.testing.assert_close(got.radiance, want.noisy.half().float())
        torch.testing.assert_close(got.albedo, want.albedo.half().float())
        torch.testing.assert_close(got.depth, torch.where(want.geometry, want.depth, torch.inf))
        torch.testing.assert_close(got.normal, want.normal)
        torch.testing.assert_close(got.motion, want.motion)  # through Blender's y-up Vector and back


# ---- errors: file, layer, expectation; nothing written ----


def test_errors_name_the_file_the_layer_and_the_expectation(tmp_path):
    def case(name):
        folder = tmp_path / name
        folder.mkdir()
        return folder

    no_normal = case("no_normal")
    OpenEXR.File(
        {},
        {
            "R": np.ones((4, 5), "f"),
            "G": np.ones((4, 5), "f"),
            "B": np.ones((4, 5), "f"),
            "Z": np.ones((4, 5), "f"),
        },
    ).write(str(no_normal / "f_1.exr"))
    with pytest.raises(
        FramesError,
        match=r"f_1.exr: missing the normal layer \(plain naming: tried "
        r"'N', 'normal', 'normals'\); layers: \(root\) \(B,G,R,Z\); name one with --map normal=LAYER",
    ):
        ExrSource(no_normal)

    uint_depth = case("uint")
    plain_frame(uint_depth / "f_1.exr", extra={"Z": np.ones((7, 11), np.uint32)})
    with pytest.raises(FramesError, match=r"f_1.exr: depth: channel 'Z' is UINT; expected a float channel"):
        list(ExrSource(uint_depth))

    sizes = case("sizes")
    plain_frame(sizes / "f_1.exr")
    plain_frame(sizes / "f_2.exr", H=8)
    with pytest.raises(FramesError, match=r"f_2.exr: size mismatch: 11x8, expected 11x7 like f_1.exr"):
        ExrSource(sizes)

    differ = case("differ")
    plain_frame(differ / "f_1.exr")
    plain_frame(differ / "f_2.exr", motion=False)
    with pytest.raises(
        FramesError, match=r"f_2.exr: channels differ from f_1.exr: missing motion.X, motion.Y"
    ):
        ExrSource(differ)

    junk = case("junk")
    (junk / "f_1.exr").write_bytes(b"not an exr at all")
    with pytest.raises(FramesError, match=r"f_1.exr: cannot read as OpenEXR"):
        ExrSource(junk)

    with pytest.raises(
        FramesError, match=r"frame_####.exr: no file matches \(expected names like frame_0000.exr\)"
    ):
        ExrSource(junk / "frame_####.exr")
    with pytest.raises(FramesError, match=r"expected one run of '#'"):
        ExrSource(junk / "f_##_##.exr")
    (junk / "f_1.exr").rename(junk / "beauty.exr")
    with pytest.raises(FramesError, match=r"beauty.exr: expected a frame number at the end of the file name"):
        ExrSource(junk)

    ambiguous = case("ambiguous")
    plain = {f"{v}.Combined.{c}": np.ones((4, 5), "f") for v in ("Left", "Right") for c in "RGB"}
    plain.update(
        {"Left.Depth.Z": np.ones((4, 5), "f")}, **{f"Left.Normal.{c}": np.ones((4, 5), "f") for c in "XYZ"}
    )
    OpenEXR.File({}, plain).write(str(ambiguous / "f_1.exr"))
    with pytest.raises(
        FramesError,
        match=r"radiance: layer 'Combined' is ambiguous, it matches 'Left.Combined', "
        r"'Right.Combined'; name one with --map radiance=LAYER",
    ):
        ExrSource(ambiguous)
    assert (
        ExrSource(ambiguous, layer_map={"radiance": "Right.Combined"}).roles["radiance"][0]
        == "Right.Combined.R"
    )

    for folder in (no_normal, uint_depth, sizes):
        out = tmp_path / f"out_{folder.name}"
        with pytest.raises(FramesError):
            denoise_sequence(folder, out)
        assert not out.exists() or list(out.iterdir()) == []  # nothing written, not even half


def test_output_folder_may_not_be_the_input_folder(tmp_path):
    plain_frame(tmp_path / "f_1.exr")
    with pytest.raises(FramesError, match=r"the output folder holds the input frames; choose another --out"):
        denoise_sequence(tmp_path, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f_1.exr"]


def test_a_failure_mid_sequence_keeps_finished_frames_whole(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    for n in (1, 2, 3):
        plain_frame(folder / f"f_{n}.exr", seed=n)

    def boom(p):
        if p.index == 1:
            raise RuntimeError("crash")

    with pytest.raises(RuntimeError):
        denoise_sequence(folder, tmp_path / "out", on_frame=boom)
    # Frames 1 and 2 were complete when the crash came; no temporary file, no frame 3.
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["f_1.exr", "f_2.exr"]
    assert read_exr(tmp_path / "out" / "f_2.exr").channel("R").pixels.shape == (7, 11)


def test_a_data_window_off_the_origin_is_kept(tmp_path):
    window = {
        "dataWindow": (np.array([2, 3], np.int32), np.array([12, 9], np.int32)),  # 11 x 7 pixels at (2, 3)
        "displayWindow": (np.array([0, 0], np.int32), np.array([19, 14], np.int32)),
    }
    (tmp_path / "in").mkdir()
    plain_frame(tmp_path / "in" / "f_1.exr", header=window)
    src = ExrSource(tmp_path / "in")
    assert src.size == (7, 11)
    denoise_sequence(tmp_path / "in", tmp_path / "out", DenoiseSettings(temporal=False))
    header = read_exr(tmp_path / "out" / "f_1.exr").parts[0].header
    for key, value in window.items():
        np.testing.assert_array_equal(np.stack(header[key]), np.stack(value))
