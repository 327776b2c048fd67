"""torch_ssgi.batch.manifest: the text and JSON manifests of denoise-many, default names, errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from torch_ssgi.batch.manifest import ManifestError, default_name, read_manifest


def write(tmp_path: Path, text: str, name: str = "jobs.txt") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_text_manifest_comments_blank_lines_and_relative_paths(tmp_path):
    path = write(
        tmp_path,
        "# shots for the training set\n\nshot_a.npz\n  /data/b.npz   # absolute, trailing comment\n"
        "renders/c/frame_####.exr\nrenders/d/\n\n",
    )
    specs = read_manifest(path)
    assert [s.name for s in specs] == ["shot_a", "b", "frame", "d"]
    assert specs[0].input == tmp_path.resolve() / "shot_a.npz"  # relative to the manifest's folder
    assert specs[1].input == Path("/data/b.npz")
    assert specs[2].input == tmp_path.resolve() / "renders/c/frame_####.exr"  # '#' inside a path is kept
    assert [s.where for s in specs] == ["jobs.txt:3", "jobs.txt:4", "jobs.txt:5", "jobs.txt:6"]


def test_json_manifest_names_and_defaults(tmp_path):
    entries = [{"input": "a.npz", "name": "shot_010"}, {"input": "renders/b/####.exr"}]
    specs = read_manifest(write(tmp_path, json.dumps(entries), "jobs.json"))
    assert [(s.name, s.input.name) for s in specs] == [("shot_010", "a.npz"), ("b", "####.exr")]
    assert specs[1].where == "jobs.json[1]"


@pytest.mark.parametrize(
    "path, name",
    [
        ("x/shot_a.npz", "shot_a"),
        ("x/shot_b_####.exr", "shot_b"),
        ("x/shot_c/####.exr", "shot_c"),
        ("x/shot_d/*.exr", "shot_d"),
        ("x/shot_e", "shot_e"),
        ("x/shot_f/", "shot_f"),
        ("x/one.exr", "one"),
    ],
)
def test_default_name(path, name):
    assert default_name(Path(path)) == name


def test_duplicate_names_name_both_inputs(tmp_path):
    path = write(tmp_path, "a/shot.npz\nb/shot.npz\n")
    with pytest.raises(
        ManifestError, match=r"'shot'.*a/shot\.npz \(jobs\.txt:1\).*b/shot\.npz \(jobs\.txt:2\)"
    ):
        read_manifest(path)


def test_duplicate_json_name(tmp_path):
    entries = [{"input": "a.npz", "name": "s"}, {"input": "b.npz", "name": "s"}]
    with pytest.raises(ManifestError, match=r"two inputs have the name 's'.*a\.npz.*b\.npz"):
        read_manifest(write(tmp_path, json.dumps(entries), "jobs.json"))


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "lists no input"),
        ("# only a comment\n\n", "lists no input"),
        ("[1, 2", "not valid JSON"),
        ('[{"name": "a"}]', r"jobs.txt\[0\]: expected an object with 'input'"),
        ('[{"input": "a.npz", "frames": 3}]', r"unknown key\(s\) frames"),
        ('[{"input": ""}]', "input: expected a non-empty path string"),
        ('[{"input": "a.npz", "name": "x/y"}]', "name: expected one folder name"),
        ('[{"input": "a.npz", "name": ".."}]', "name: expected one folder name"),
        ('[{"input": "a.npz", "name": 3}]', "name: expected a non-empty string"),
        ('[{"input": "a.npz", "name": "summary.json"}]', "'summary.json' is reserved"),
    ],
)
def test_bad_manifests(tmp_path, text, match):
    with pytest.raises(ManifestError, match=match):
        read_manifest(write(tmp_path, text))


def test_missing_manifest(tmp_path):
    with pytest.raises(ManifestError, match=r"nope\.txt: manifest not found"):
        read_manifest(tmp_path / "nope.txt")


def test_unreadable_manifest(tmp_path):
    path = tmp_path / "jobs.txt"
    path.write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(ManifestError, match="cannot read the manifest"):
        read_manifest(path)
