"""torch_ssgi.io.npz (the .npz layout; the old import path) and torch_ssgi.io.atomic."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from torch_ssgi.io.atomic import atomic_path, write_atomic
from torch_ssgi.io.npz import FramesError, NpzArrayWriter, read_frames


def test_old_import_path_still_works():
    from torch_ssgi.io import npz
    from torch_ssgi.scenes import frames_npz

    assert frames_npz.read_frames is npz.read_frames and frames_npz.FramesError is npz.FramesError


@pytest.mark.parametrize(("frames", "shape", "sequence"), [(3, (2, 5, 7), True), (1, (3, 4, 9), False)])
def test_streamed_array_equals_savez(tmp_path, frames, shape, sequence):
    data = torch.randn(frames, *shape)
    with NpzArrayWriter(tmp_path / "d.npz", "denoised", frames, shape, sequence=sequence) as w:
        for t in range(frames):
            w.write(data[t].t().contiguous().t() if data[t].ndim == 2 else data[t][:, :, :])  # views are fine
    with np.load(tmp_path / "d.npz") as got:
        assert got.files == ["denoised"]
        want = data.numpy() if sequence else data[0].numpy()
        np.testing.assert_array_equal(got["denoised"], want)
        assert got["denoised"].dtype == np.float32
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"]


def test_streamed_array_checks_and_leaves_nothing_when_unfinished(tmp_path):
    w = NpzArrayWriter(tmp_path / "d.npz", "x", 2, (3, 4))
    with pytest.raises(ValueError, match=r"x: expected a slice of shape \(3, 4\), got \(4, 3\)"):
        w.write(np.zeros((4, 3)))
    w.write(np.zeros((3, 4)))
    with pytest.raises(ValueError, match=r"x: 1 slices written, expected 2"):
        w.close()
    w.abort()
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RuntimeError), NpzArrayWriter(tmp_path / "e.npz", "x", 1, (2,)) as w2:
        w2.write(np.ones(2))
        raise RuntimeError("stop")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match=r"frames: expected 1 without a frame axis"):
        NpzArrayWriter(tmp_path / "f.npz", "x", 2, (2,), sequence=False)


def test_read_frames_with_an_albedo_key(tmp_path):
    ones = np.ones((2, 3, 4, 5))
    np.savez(tmp_path / "f.npz", radiance=ones, depth=ones[:, 0], normal=ones, albedo=0.5 * ones)
    frames = read_frames(tmp_path / "f.npz", albedo="albedo")
    assert frames.albedo.shape == (2, 3, 4, 5) and float(frames.albedo.max()) == 0.5
    assert read_frames(tmp_path / "f.npz").albedo is None
    np.savez(tmp_path / "g.npz", radiance=ones, depth=ones[:, 0], normal=ones, albedo=ones[:, :1])
    with pytest.raises(ValueError, match=r"albedo: expected shape \(T, 3, H, W\)"):
        read_frames(tmp_path / "g.npz", albedo="albedo")


def test_atomic_path_replaces_only_on_success(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash")
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    assert write_atomic(target, lambda tmp: tmp.write_text("new")) == target
    assert target.read_text() == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask  # as open() makes files, not mkstemp's 0600


@pytest.mark.parametrize(
    ("content", "found"),
    [
        (b"garbage bytes, not an archive", r"a file starting with b'garbage "),
        (b"", r"an empty file"),
        (b"\x93NUMPY\x01\x00v\x00{'descr': '<f8'}", r"a single \.npy array"),
        # a real pickle: numpy would answer with its allow_pickle message
        (b"\x80\x04\x95\x05\x00\x00\x00\x00\x00\x00\x00K\x01.", r"a file starting with b'\\x80"),
    ],
)
def test_read_frames_names_the_file_and_what_was_expected_for_a_non_archive(tmp_path, content, found):
    path = tmp_path / "frames.npz"
    path.write_bytes(content)
    with pytest.raises(
        FramesError, match=r"frames\.npz: cannot read as \.npz: expected a zip archive"
    ) as err:
        read_frames(path)
    assert "pickle" not in str(err.value)
    with pytest.raises(FramesError, match=found):
        read_frames(path)


def test_read_frames_still_reads_a_compressed_archive(tmp_path):
    path = tmp_path / "c.npz"
    np.savez_compressed(path, radiance=np.ones((3, 4, 5)), depth=np.ones((4, 5)), normal=np.ones((3, 4, 5)))
    assert read_frames(path).radiance.shape == (1, 3, 4, 5)
