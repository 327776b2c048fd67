"""The render cache: hits skip Mitsuba, anything that changes a render misses, writes are atomic."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from render_support import quiet_render, tiny

from torch_ssgi.render import CACHE_ENV, RenderCache, default_cache_folder
from torch_ssgi.render import renderer as renderer_module


def _count_renders(monkeypatch) -> list:
    calls: list = []
    real = renderer_module._Renderer._render

    def counting(self, sensor, integrator, spp, seed):
        calls.append(spp)
        return real(self, sensor, integrator, spp, seed)

    monkeypatch.setattr(renderer_module._Renderer, "_render", counting)
    return calls


def test_second_render_is_read_from_the_cache(mitsuba, monkeypatch, tmp_path):
    scene = tiny("cornell", frames=2)
    calls = _count_renders(monkeypatch)
    first = quiet_render(scene, cache=tmp_path)
    assert len(calls) == 4  # one G-buffer, one reference pass, two noisy frames
    again = quiet_render(scene, cache=tmp_path)
    assert len(calls) == 4  # nothing rendered
    for a, b in zip(first, again, strict=True):
        for key in ("noisy", "clean", "depth", "normal", "albedo", "geometry"):
            assert torch.equal(getattr(a, key), getattr(b, key)), key
    assert not list(tmp_path.glob("*.tmp")) and len(list(tmp_path.glob("*.npz"))) == 4


def test_what_changes_a_render_misses_and_only_that(mitsuba, monkeypatch, tmp_path):
    scene = tiny("cornell")
    quiet_render(scene, cache=tmp_path)
    calls = _count_renders(monkeypatch)
    quiet_render(scene, cache=tmp_path, spp=3)  # only the noisy frame changes
    assert calls == [3]
    quiet_render(scene, cache=tmp_path, reference_spp=8)  # only the reference
    assert calls == [3, 8]
    quiet_render(scene, cache=tmp_path, seed=5)  # reference and noisy frame
    assert len(calls) == 4 and sorted(calls[2:]) == [2, 16]
    quiet_render(tiny("cornell", 17, 12), cache=tmp_path)  # size: everything
    assert len(calls) == 7
    quiet_render(tiny("emitter"), cache=tmp_path)  # another scene: everything
    assert len(calls) == 10


def test_a_broken_or_foreign_entry_is_rendered_again(mitsuba, monkeypatch, tmp_path):
    scene = tiny("emitter")
    first = quiet_render(scene, cache=tmp_path)[0]
    files = sorted(tmp_path.glob("noisy-*.npz"))
    assert len(files) == 1
    files[0].write_bytes(b"not an npz")
    calls = _count_renders(monkeypatch)
    again = quiet_render(scene, cache=tmp_path)[0]
    assert calls == [2] and torch.equal(first.noisy, again.noisy)


def test_cache_store_and_load_check_the_stored_key(tmp_path):
    cache = RenderCache(tmp_path)
    cache.store("gbuffer", {"a": 1}, {"x": np.arange(3.0)})
    path = cache.path("gbuffer", {"a": 1})
    assert path.is_file() and path.parent == tmp_path
    other = cache.path("gbuffer", {"a": 2})
    path.rename(other)  # a file under another key's name is not that key's entry
    assert cache.load("gbuffer", {"a": 2}) is None
    assert RenderCache(None).load("gbuffer", {"a": 1}) is None and RenderCache(None).path("x", {}) is None


def test_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "renders-here"))
    assert default_cache_folder() == tmp_path / "renders-here"
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_folder() == tmp_path / "xdg" / "torch_ssgi" / "renders"


def test_cache_true_writes_to_the_default_folder(mitsuba, monkeypatch, tmp_path):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    quiet_render(tiny("cornell"), cache=True)
    assert len(list(tmp_path.glob("*.npz"))) == 3


def test_interrupted_write_leaves_no_entry(monkeypatch, tmp_path):
    cache = RenderCache(tmp_path)

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(KeyboardInterrupt):
        cache.store("noisy", {"k": 1}, {"x": np.zeros(2)})
    assert list(tmp_path.iterdir()) == []
