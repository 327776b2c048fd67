"""denoise_sequence and DenoiseSettings: streaming, resets at gaps and cuts, atomic outputs, settings I/O."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import typer
from typer.testing import CliRunner

from torch_ssgi import SSGIDenoiser
from torch_ssgi.cli_options import denoise_options, option_name, settings_from_options
from torch_ssgi.io import FramesError
from torch_ssgi.sequence import DenoiseSettings, FrameProgress, SettingsError, denoise_sequence


def write_npz(path, T=4, H=9, W=13, seed=0, motion=False, albedo=False):
    rng = np.random.default_rng(seed)
    normal = np.zeros((T, 3, H, W), np.float32)
    normal[:, 2] = 1
    normal[:, 0, :, W // 2 :] = 0.8
    depth = (1 + 0.5 * (np.arange(W) >= W // 3) * np.ones((T, 1, H, W))).astype(np.float32)
    arrays = {"radiance": rng.random((T, 3, H, W), np.float32), "depth": depth, "normal": normal}
    if motion:
        arrays["motion"] = np.full((T, 2, H, W), 0.5, np.float32)
    if albedo:
        arrays["albedo"] = 0.2 + 0.6 * rng.random((T, 3, H, W), np.float32)
    np.savez(path, **arrays)
    return {k: torch.from_numpy(v) for k, v in arrays.items()}


def reference(arrays, settings, restart_at=()):
    """The denoiser run by hand over the frames, reset before each index in restart_at."""
    den = settings.denoiser()
    outs = []
    for t in range(arrays["radiance"].shape[0]):
        if t in restart_at:
            den.reset()
        one = {k: v[t : t + 1] for k, v in arrays.items()}
        outs.append(
            den(one["radiance"], one["depth"], one["normal"], one.get("motion"), albedo=one.get("albedo"))
        )
    return torch.cat(outs)


@pytest.mark.parametrize("preset", ["seed", "quality"])
@pytest.mark.parametrize("motion", [False, True])
def test_npz_sequence_equals_the_denoiser_run_by_hand(tmp_path, preset, motion):
    arrays = write_npz(tmp_path / "f.npz", motion=motion)
    settings = DenoiseSettings(preset=preset)
    seen = []
    result = denoise_sequence(tmp_path / "f.npz", tmp_path / "out", settings, on_frame=seen.append)
    got = torch.from_numpy(np.load(tmp_path / "out" / "denoised.npz")["denoised"])
    torch.testing.assert_close(got, reference(arrays, settings), rtol=0, atol=0)
    assert result.frames == 4 and result.shape == (3, 9, 13) and result.resets == ()
    assert result.outputs == (tmp_path / "out" / "denoised.npz",) and result.preview.is_file()
    assert [p.index for p in seen] == [0, 1, 2, 3] and all(isinstance(p, FrameProgress) for p in seen)
    assert all(p.total == 4 and p.seconds >= 0 for p in seen) and seen[-1].elapsed <= result.seconds
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["denoised.npz", "preview.png"]


def test_cuts_restart_the_history(tmp_path):
    arrays = write_npz(tmp_path / "f.npz", T=5)
    settings = DenoiseSettings(cuts=(3,))
    result = denoise_sequence(tmp_path / "f.npz", tmp_path / "out", settings)
    got = torch.from_numpy(np.load(tmp_path / "out" / "denoised.npz")["denoised"])
    torch.testing.assert_close(got, reference(arrays, settings, restart_at=(3,)), rtol=0, atol=0)
    assert result.resets == (3,)
    # Without the cut frame 3 differs: the reset is what made it equal.
    assert not torch.equal(got[3], reference(arrays, DenoiseSettings())[3])


def test_albedo_key_demodulates(tmp_path):
    arrays = write_npz(tmp_path / "f.npz", albedo=True)
    settings = DenoiseSettings(albedo="albedo")
    denoise_sequence(tmp_path / "f.npz", tmp_path / "out", settings)
    got = torch.from_numpy(np.load(tmp_path / "out" / "denoised.npz")["denoised"])
    torch.testing.assert_close(got, reference(arrays, settings), rtol=0, atol=0)
    with pytest.raises(FramesError, match=r"missing albedo key 'DiffCol'.*found albedo, depth"):
        denoise_sequence(tmp_path / "f.npz", tmp_path / "o2", DenoiseSettings(albedo="DiffCol"))


def test_a_failure_mid_sequence_leaves_no_output(tmp_path):
    write_npz(tmp_path / "f.npz")
    out = tmp_path / "out"

    def boom(p):
        if p.index == 2:
            raise RuntimeError("crash at frame 2")

    with pytest.raises(RuntimeError, match="crash at frame 2"):
        denoise_sequence(tmp_path / "f.npz", out, on_frame=boom)
    assert list(out.iterdir()) == []  # no denoised.npz, no temporary file
    # An old complete output survives a failed rerun untouched.
    denoise_sequence(tmp_path / "f.npz", out)
    before = (out / "denoised.npz").read_bytes()
    with pytest.raises(RuntimeError):
        denoise_sequence(tmp_path / "f.npz", out, DenoiseSettings(preset="quality"), on_frame=boom)
    assert (out / "denoised.npz").read_bytes() == before
    assert sorted(p.name for p in out.iterdir()) == ["denoised.npz", "preview.png"]


def test_settings_round_trip_through_json():
    s = DenoiseSettings(
        preset="quality",
        blur=False,
        kernel_size=7,
        albedo="DiffCol",
        half=True,
        cuts=(9, 3, 9),
        layer_map={"radiance": "ViewLayer.DiffInd", "depth": "ViewLayer.Depth"},
    )
    assert s.cuts == (3, 9) and s.layer_map == (
        ("depth", "ViewLayer.Depth"),
        ("radiance", "ViewLayer.DiffInd"),
    )
    back = DenoiseSettings.from_dict(json.loads(json.dumps(s.to_dict())))
    assert back == s and hash(back) == hash(s)
    assert DenoiseSettings.from_dict({}) == DenoiseSettings()
    with pytest.raises(SettingsError, match=r"colour: unknown setting"):
        DenoiseSettings.from_dict({"colour": 1})


@pytest.mark.parametrize(
    ("kwargs", "field", "pattern"),
    [
        ({"preset": "best"}, "preset", r"preset: expected one of 'seed', 'quality', got 'best'"),
        ({"strategy": "magic"}, "strategy", r"strategy: expected one of .*'fused'.*got 'magic'"),
        ({"kernel_size": 4}, "kernel_size", r"kernel_size: expected an odd int"),
        ({"sigma_spatial": -1.0}, "sigma_spatial", r"sigma_spatial: "),
        ({"blend_factor": 2.0}, "blend_factor", r"blend_factor: "),
        ({"blur": "yes"}, "blur", r"blur: expected a bool, got 'yes'"),
        ({"cuts": (1.5,)}, "cuts", r"cuts: expected integer frame numbers, got 1.5"),
        ({"layer_map": {"colour": "X"}}, "layer_map", r"unknown role 'colour'; expected one of radiance"),
        ({"layer_map": {"depth": ""}}, "layer_map", r"depth: expected a layer name"),
        ({"albedo": ""}, "albedo", r"albedo: expected a layer name or None"),
    ],
)
def test_bad_settings_name_the_field(kwargs, field, pattern):
    with pytest.raises(SettingsError, match=pattern) as info:
        DenoiseSettings(**kwargs)
    assert info.value.field == field


def test_missing_cuda_is_a_settings_error(tmp_path):
    if torch.cuda.is_available():
        pytest.skip("CUDA is available here")
    write_npz(tmp_path / "f.npz")
    with pytest.raises(SettingsError, match=r"device: CUDA was asked for but is not available") as info:
        denoise_sequence(tmp_path / "f.npz", tmp_path / "out", DenoiseSettings(device="cuda"))
    assert info.value.field == "device" and not (tmp_path / "out").exists()


def test_settings_from_options_and_option_names():
    s = settings_from_options(preset="quality", cuts="40, 12", map=["radiance=ViewLayer.DiffInd"], half=True)
    assert s == DenoiseSettings(
        preset="quality", cuts=(12, 40), layer_map={"radiance": "ViewLayer.DiffInd"}, half=True
    )
    with pytest.raises(SettingsError, match=r"cuts: expected comma-separated frame numbers"):
        settings_from_options(cuts="a,b")
    with pytest.raises(SettingsError, match=r"expected ROLE=LAYER"):
        settings_from_options(map=["radiance"])
    assert option_name("kernel_size") == "--kernel-size" and option_name("layer_map") == "--map"


def test_denoise_options_give_another_command_the_same_settings():
    app = typer.Typer()
    seen = {}

    @app.command()
    @denoise_options
    def many(manifest: str, settings: DenoiseSettings) -> None:
        seen["manifest"], seen["settings"] = manifest, settings

    runner = CliRunner()
    result = runner.invoke(
        app, ["m.txt", "--preset", "quality", "--cuts", "5", "--map", "depth=L.Z", "--half"]
    )
    assert result.exit_code == 0, result.output
    assert seen == {
        "manifest": "m.txt",
        "settings": DenoiseSettings(preset="quality", cuts=(5,), layer_map={"depth": "L.Z"}, half=True),
    }
    bad = runner.invoke(app, ["m.txt", "--kernel-size", "4"])
    assert bad.exit_code == 2 and "torch-ssgi: error: --kernel-size: expected an odd int" in bad.output
    with pytest.raises(TypeError, match="expected a 'settings' parameter"):
        denoise_options(lambda manifest: None)


def test_denoiser_of_settings_matches_the_constructor():
    s = DenoiseSettings(preset="quality", kernel_size=3, blend_factor=0.2, temporal=False)
    den = s.denoiser()
    assert isinstance(den, SSGIDenoiser) and den.preset == "quality" and den.passes == ("blur",)
    assert den.blur.kernel_size == 3 and den.temporal.blend_factor == 0.2
