"""Research sweep: settings of the quality preset measured on the cached real renders.

Each setting overrides :data:`torch_ssgi.pipeline.PRESETS` ``["quality"]`` (patched while its denoisers are
built, then restored). For each setting, in bench_real.py's spaces (display: exposure, Reinhard, gamma;
tonemap: no exposure; linear HDR), the table gives:

* the stills ``emitter``, ``cornell``, ``hard-cases`` (2 spp, frame 0): the quality spatial filter with the
  albedo (``enable_temporal=False``) minus the seed blur (emitter: display / tonemap / linear);
* the worst still (display / linear) and the mean display gap to OIDN high with albedo + normal;
* ``moving-camera`` (4 spp, 8 frames): spatial filter minus seed blur (worst frame); the pipeline fed the
  motion minus its spatial filter (last frame / worst frame) and minus the seed pipeline + motion (worst);
* ``guard``: ``tests/test_pipeline.py::test_noise_free_image_is_barely_changed`` (simulated noise-free
  frames at 128x96, display PSNR of the output against its input; the test needs cornell > 34,
  hard-cases > 34, emitter > 30, each above the seed blur's): FAIL marks a setting that breaks it.

Overrides: any ``PRESETS["quality"]`` key; ``sigma_depth``, ``sigma_normal``, ``blend_factor`` (constructor
arguments: the filter takes the normal sigma from the blur's, its depth sigmas scaled by the preset's
``sigma_depth_scale`` / ``rim_sigma_depth_scale``); prototypes, measured before anyone writes them into the
filter and its twins (the rows up to "depth / step ..." below were measured when the preset had neither
option and the filter took ``sigma_depth`` unscaled: their ``sigma_depth`` 0.03 is ``sigma_depth_scale``
0.3 now):

* ``_proto``: a dict of :func:`proto_atrous.proto_atrous` options (the a-trous filter replaced by that
  torch re-implementation: ``depth_step_power``, ``depth_mode``, ``guide_passes``, ``guide_mode``,
  ``sl_schedule``; the filter's own ``depth_step_power`` and ``prefilter_luminance`` where not given);
* ``_residual_variance``: ``c``, the spatial variance estimate replaced by :func:`residual_variance`
  (where the filter gets no variance: the stills and a first frame; a moving pipeline's short-history
  pixels keep the filter's own estimate);
* ``_firefly_k``: the firefly clamp on, with this ``k_sigma``.

Renders come from :func:`torch_ssgi.render.render_scene`'s on-disk cache (rendered when missing: minutes).

Run: ``python benchmarks/sweep_quality.py [NAME ...]``: no names, every setting of :data:`SETTINGS`;
``--list`` prints them; a name such as ``"passes=5,sigma_luminance=8.0"`` or
``"_proto={'guide_passes': (0,)}"`` is parsed as the overrides; ``--time`` adds the 1080p time of each
setting's spatial filter, round-robin with the preset in the same process (prototypes run the torch
re-implementation, so only their ratio to ``"preset torch"`` means anything). Prints a markdown table.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import statistics
import warnings
from typing import Annotated

import kornia
import torch
import torch.nn.functional as F
import typer
from proto_atrous import proto_atrous

from torch_ssgi import SSGIDenoiser
from torch_ssgi.atrous import prefilter_variance
from torch_ssgi.benchtools import interleaved_rounds
from torch_ssgi.bilateral import bilateral_blur
from torch_ssgi.firefly import FireflyClamp
from torch_ssgi.peers import oidn_denoise
from torch_ssgi.pipeline import PRESETS
from torch_ssgi.render import LowReferenceWarning, render_scene
from torch_ssgi.scenes import builtin_scene, simulate
from torch_ssgi.scenes.metrics import display, exposure_for, linear_psnr
from torch_ssgi.variance import luminance

app = typer.Typer(add_completion=False)
STILLS = ("emitter", "cornell", "hard-cases")
#: Overrides passed to the constructor instead of the preset (the filter takes them from the blur's).
CONSTRUCTOR = ("sigma_depth", "sigma_normal", "blend_factor")
GUARD = {"cornell": 34.0, "hard-cases": 34.0, "emitter": 30.0}

#: ``E[r^2] / var`` of :func:`residual_variance`'s residual on white noise: ``1 - 2/4 + 9/64``.
RESIDUAL_WHITE = 0.640625
#: name -> overrides of PRESETS["quality"] ({} is the preset as it stands).
SETTINGS: dict[str, dict] = {
    "preset": {},
    "sl 8": {"sigma_luminance": 8.0},
    "sl 10": {"sigma_luminance": 10.0},
    "3 passes": {"passes": 3},
    "5 passes (step 16)": {"passes": 5},
    "vks 5": {"variance_kernel_size": 5},
    "vks 7": {"variance_kernel_size": 7},
    "vks 5, sl 5": {"variance_kernel_size": 5, "sigma_luminance": 5.0},
    "5x5 sigma 1 (~B-spline)": {"kernel_size": 5, "sigma_spatial": 1.0},
    "5x5 sigma 1, sl 8": {"kernel_size": 5, "sigma_spatial": 1.0, "sigma_luminance": 8.0},
    "5x5 sigma 1.5": {"kernel_size": 5, "sigma_spatial": 1.5},
    "3x3 sigma 1": {"sigma_spatial": 1.0},
    "3x3 sigma 4": {"sigma_spatial": 4.0},
    "sigma_depth 0.15": {"sigma_depth": 0.15},
    "sigma_depth 0.15, sl 5": {"sigma_depth": 0.15, "sigma_luminance": 5.0},
    "sigma_normal 8": {"sigma_normal": 8.0},
    "firefly k 3": {"_firefly_k": 3.0},
    "firefly k 6": {"_firefly_k": 6.0},
    "preset torch": {"_proto": {}},
    "before: no options, sigma_depth 0.1, rim 3x3": {
        "sigma_depth_scale": 1.0,
        "depth_step_power": 0.0,
        "prefilter_luminance": False,
        "rim_kernel_size": 3,
        "rim_sigma_depth_scale": 1.0,
    },
    "rim 3x3": {"rim_kernel_size": 3},
    "rim sigma_depth x 0.3 (the filter's)": {"rim_sigma_depth_scale": 0.3},
    "rim sigma_depth x 0.15": {"rim_sigma_depth_scale": 0.15},
    "rim sigma_depth x 0.2": {"rim_sigma_depth_scale": 0.2},
    "rim 7x7": {"rim_kernel_size": 7},
    "no luminance prefilter": {"prefilter_luminance": False},
    "depth_step_power 0": {"depth_step_power": 0.0},
    "sl x 1, 1.5, 2, 2.5": {"_proto": {"sl_schedule": (1, 1.5, 2, 2.5, 3)}},
    "residual variance": {"_residual_variance": RESIDUAL_WHITE},
    "guide pass 0": {"_proto": {"guide_passes": (0,)}},
    "guide pass 0, sl 4": {"_proto": {"guide_passes": (0,)}, "sigma_luminance": 4.0},
    "guide all passes": {"_proto": {"guide_passes": (0, 1, 2, 3)}},
    "SVGF depth (slope), sigma_depth 1": {"_proto": {"depth_mode": "gradient"}, "sigma_depth": 1.0},
    "depth / step, sigma_depth 0.05": {"_proto": {"depth_step_power": 1.0}, "sigma_depth": 0.05},
    "depth / step, sigma_depth 0.05, sl 8": {
        "_proto": {"depth_step_power": 1.0},
        "sigma_depth": 0.05,
        "sigma_luminance": 8.0,
    },
    "depth / step^2, sigma_depth 0.03, sl 7": {
        "_proto": {"depth_step_power": 2.0},
        "sigma_depth": 0.03,
        "sigma_luminance": 7.0,
    },
    "depth / step, sigma_depth 0.05, guide 0": {
        "_proto": {"depth_step_power": 1.0, "guide_passes": (0,)},
        "sigma_depth": 0.05,
    },
    "depth / step^1.25, sigma_depth 0.05, guide 0": {
        "_proto": {"depth_step_power": 1.25, "guide_passes": (0,)},
        "sigma_depth": 0.05,
    },
    "depth / step, sigma_depth 0.05, guide 0, sl 6.5": {
        "_proto": {"depth_step_power": 1.0, "guide_passes": (0,)},
        "sigma_depth": 0.05,
        "sigma_luminance": 6.5,
    },
    "depth / step, sigma_depth 0.05, guide 0, residual variance": {
        "_proto": {"depth_step_power": 1.0, "guide_passes": (0,)},
        "sigma_depth": 0.05,
        "_residual_variance": RESIDUAL_WHITE,
    },
    "depth / step^1.5, sigma_depth 0.04, guide 0": {
        "_proto": {"depth_step_power": 1.5, "guide_passes": (0,)},
        "sigma_depth": 0.04,
    },
    "depth / step^2, sigma_depth 0.03, guide 0": {
        "_proto": {"depth_step_power": 2.0, "guide_passes": (0,)},
        "sigma_depth": 0.03,
    },
    "depth / step^2, sigma_depth 0.03, guide 0, sl 7": {
        "_proto": {"depth_step_power": 2.0, "guide_passes": (0,)},
        "sigma_depth": 0.03,
        "sigma_luminance": 7.0,
    },
    "depth / step^2, sigma_depth 0.03, guide 0-1": {
        "_proto": {"depth_step_power": 2.0, "guide_passes": (0, 1)},
        "sigma_depth": 0.03,
    },
    "depth / step, sigma_depth 0.05, bilateral guide 0": {
        "_proto": {"depth_step_power": 1.0, "guide_passes": (0,), "guide_mode": "bilateral"},
        "sigma_depth": 0.05,
    },
    "depth / step, sigma_depth 0.05, guide 0, 5 passes": {
        "_proto": {"depth_step_power": 1.0, "guide_passes": (0,)},
        "sigma_depth": 0.05,
        "passes": 5,
    },
}


@contextlib.contextmanager
def patched_preset(overrides: dict):
    """PRESETS["quality"] with ``overrides`` while the block runs (restored after, even on error)."""
    saved = dict(PRESETS["quality"])
    PRESETS["quality"].update(overrides)
    try:
        yield
    finally:
        PRESETS["quality"].clear()
        PRESETS["quality"].update(saved)


def _render(name, spp, frames, reference_spp):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LowReferenceWarning)
        return render_scene(builtin_scene(name), spp=spp, frames=frames, reference_spp=reference_spp)


def _psnr(out, clean, e):
    return float(kornia.metrics.psnr(display(out, e), display(clean, e), 1.0))


def metrics(out, f):
    """``(display, tonemap, linear)`` PSNR of ``out`` against ``f.clean`` (bench_real's spaces)."""
    e = exposure_for(f.clean, f.geometry)
    return _psnr(out, f.clean, e), _psnr(out, f.clean, 1.0), linear_psnr(out, f.clean)


def _denoiser(overrides, **kw):
    """A quality denoiser with ``overrides`` (keys starting with ``_``: the prototypes of the module
    docstring; ``sigma_depth``/``sigma_normal``/``blend_factor`` go to the constructor)."""
    preset = {k: v for k, v in overrides.items() if not k.startswith("_") and k not in CONSTRUCTOR}
    ctor = {k: v for k, v in overrides.items() if k in CONSTRUCTOR}
    with patched_preset(preset):
        den = SSGIDenoiser(preset="quality", **ctor, **kw)
    if "_firefly_k" in overrides:
        den.firefly = FireflyClamp(k_sigma=overrides["_firefly_k"])
    proto = overrides.get("_proto")
    if proto is not None:
        _use_proto(den, proto)
    c = overrides.get("_residual_variance")
    if c is not None:
        _use_residual_variance(den, c)
    return den


def residual_variance(x, depth, normal, exclude, c, kernel_size, sigma_spatial, sigma_depth, sigma_normal):
    """Prototype spatial estimate of the luminance noise variance that signal structure inflates less:
    ``r = l - g3(l)`` (``g3``: the gated ``[1, 2, 1]^2 / 16`` blur, excluded pixels left out), then the
    seed's bilateral mean of ``r^2`` over the window, divided by ``c`` (white noise: ``E[r^2] = 0.640625
    var``). A step edge of height ``h`` gives ~``0.065 h^2`` next to it where ``E[l^2] - E[l]^2`` gives
    ~``0.22 h^2``."""
    lum = luminance(x).float()
    gate = torch.isfinite(lum) & torch.isfinite(depth)
    if exclude is not None:
        gate &= ~exclude
    g = gate.float()
    lum = torch.where(gate, lum, 0.0)
    den = prefilter_variance(g)
    r2 = (lum - prefilter_variance(lum * g) / den.clamp_min(1e-12)).square() * g
    d = depth.masked_fill(~gate, float("nan"))
    var = bilateral_blur(
        r2,
        d,
        normal,
        kernel_size=kernel_size,
        sigma_spatial=sigma_spatial,
        sigma_depth=sigma_depth,
        sigma_normal=sigma_normal,
    )
    return var / c


def _use_proto(den, options):
    """``den``'s a-trous filter replaced by :func:`proto_atrous.proto_atrous` with ``options``."""
    f = den.atrous

    # The filter's own options unless the setting gives the prototype's.
    options = {
        "depth_step_power": f.depth_step_power,
        "guide_passes": (0,) if f.prefilter_luminance else (),
        **options,
    }

    def forward(x, depth, normal, variance=None, *, exclude=None, **temporal):
        return proto_atrous(
            x.float(),
            depth,
            normal,
            variance,
            exclude=exclude,
            passes=f.passes,
            kernel_size=f.kernel_size,
            sigma_spatial=f.sigma_spatial,
            sigma_depth=f.sigma_depth,
            sigma_normal=f.sigma_normal,
            sigma_luminance=f.sigma_luminance,
            variance_kernel_size=f.variance_kernel_size,
            **temporal,
            **options,
        ).to(x.dtype)

    f.forward = forward


def _use_residual_variance(den, c):
    f = den.atrous
    kw = dict(
        kernel_size=f.variance_kernel_size,
        sigma_spatial=f.sigma_spatial,
        sigma_depth=f.sigma_depth,
        sigma_normal=f.sigma_normal,
    )
    forward = f.forward

    def atrous_forward(x, depth, normal, variance=None, *, exclude=None, **temporal):
        if variance is None and not temporal:  # the temporal form keeps the filter's own estimate
            variance = residual_variance(x, depth, normal, exclude, c, **kw)
        return forward(x, depth, normal, variance, exclude=exclude, **temporal)

    f.forward = atrous_forward


def _guard_frames():
    out = {}
    for name in GUARD:
        scene = dataclasses.replace(builtin_scene(name), frames=1, width=128, height=96)
        f = simulate(scene)[0]
        e = exposure_for(f.clean, f.geometry)
        seed = SSGIDenoiser(enable_temporal=False)(f.clean, f.depth, f.normal)
        out[name] = (f, e, _psnr(seed, f.clean, e))
    return out


@dataclasses.dataclass
class Data:
    stills: dict
    moving: list
    oidn: dict
    seed_still: dict
    seed_moving: list
    seed_pipe: list
    guard: dict


def load(reference_spp=4096, moving_reference_spp=1024) -> Data:
    """The cached renders and everything that does not depend on the setting (seed, OIDN, guard)."""
    stills = {n: _render(n, 2, 1, reference_spp)[0] for n in STILLS}
    moving = _render("moving-camera", 4, 8, moving_reference_spp)
    seed = SSGIDenoiser(enable_temporal=False)
    pipe = SSGIDenoiser()
    with torch.no_grad():
        oidn = {
            n: metrics(oidn_denoise(f.noisy, f.albedo, f.normal, quality="high"), f)[0]
            for n, f in stills.items()
        }
        seed_still = {n: metrics(seed(f.noisy, f.depth, f.normal), f) for n, f in stills.items()}
        seed_moving = [metrics(seed(f.noisy, f.depth, f.normal), f)[0] for f in moving]
        seed_pipe = [metrics(pipe(f.noisy, f.depth, f.normal, f.motion), f)[0] for f in moving]
    return Data(stills, moving, oidn, seed_still, seed_moving, seed_pipe, _guard_frames())


def evaluate(data: Data, overrides: dict) -> dict:
    """The row of one setting (see the module docstring)."""
    row = {}
    with torch.no_grad():
        spatial = _denoiser(overrides, enable_temporal=False)
        gaps = []
        for n, f in data.stills.items():
            q = metrics(spatial(f.noisy, f.depth, f.normal, albedo=f.albedo), f)
            row[n] = [a - b for a, b in zip(q, data.seed_still[n], strict=True)]
            row[n + " abs"] = q[0]
            gaps.append(data.oidn[n] - q[0])
        row["oidn gap"] = statistics.mean(gaps)
        pipe = _denoiser(overrides)
        sp, mo = [], []
        for f in data.moving:
            sp.append(metrics(spatial(f.noisy, f.depth, f.normal, albedo=f.albedo), f)[0])
            mo.append(metrics(pipe(f.noisy, f.depth, f.normal, f.motion, albedo=f.albedo), f)[0])
        row["mov spatial-seed worst"] = min(a - b for a, b in zip(sp, data.seed_moving, strict=True))
        row["mov motion-spatial last"] = mo[-1] - sp[-1]
        row["mov motion-spatial worst"] = min(a - b for a, b in zip(mo, sp, strict=True))
        row["mov motion-seedpipe worst"] = min(a - b for a, b in zip(mo, data.seed_pipe, strict=True))
        row["mov last"] = mo[-1]
        guard = {}
        for n, (f, e, seed_db) in data.guard.items():
            q = _psnr(spatial(f.clean, f.depth, f.normal), f.clean, e)
            guard[n] = (q, q > GUARD[n] and q > seed_db)
        row["guard"] = guard
    return row


def format_row(name, r):
    e = r["emitter"]
    worst = min(r[n][0] for n in STILLS)
    worst_lin = min(r[n][2] for n in STILLS)
    g = r["guard"]
    gs = "/".join(f"{g[n][0]:.1f}" for n in GUARD) + ("" if all(v[1] for v in g.values()) else " FAIL")
    return (
        f"| {name} | {e[0]:+.2f} / {e[1]:+.2f} / {e[2]:+.2f} | {r['cornell'][0]:+.2f} | "
        f"{r['hard-cases'][0]:+.2f} | {worst:+.2f} / {worst_lin:+.2f} | {r['oidn gap']:.2f} | "
        f"{r['mov spatial-seed worst']:+.2f} | {r['mov motion-spatial last']:+.2f} / "
        f"{r['mov motion-spatial worst']:+.2f} | {r['mov motion-seedpipe worst']:+.2f} | {gs} |"
    )


HEADER = (
    "| setting | emitter vs seed: disp / tone / lin | cornell | hard-cases | worst still disp / lin | "
    "OIDN gap | moving spatial vs seed (worst) | motion vs spatial last / worst | motion vs seed pipe "
    "(worst) | guard c/h/e |\n|---|---|---|---|---|---|---|---|---|---|"
)


def time_1080(data: Data, names, settings, repeats=3):
    """ms of the spatial filter at 1920x1080 (the emitter frame scaled up, nearest), round-robin."""
    f = data.stills["emitter"]

    def up(t):
        return F.interpolate(t.float(), size=(1080, 1920), mode="nearest")

    x, d, n, a = (up(t) for t in (f.noisy, f.depth, f.normal, f.albedo))
    fns = {}
    for name in names:
        den = _denoiser(settings[name], enable_temporal=False)
        fns[name] = lambda den=den: den(x, d, n, albedo=a)
    with torch.no_grad():
        rounds = interleaved_rounds(fns, repeats)
    return {k: statistics.median([t for r in v for t in r]) for k, v in rounds.items()}


def parse_setting(text: str) -> dict:
    """``"passes=5,sigma_luminance=8"`` -> ``{"passes": 5, "sigma_luminance": 8}`` (values: Python
    literals; ``_sl_schedule=(1,1,2)`` works since commas inside brackets do not split)."""
    out, depth, part = {}, 0, ""
    for ch in text + ",":
        depth += 1 if ch in "([{" else -1 if ch in ")]}" else 0
        if ch == "," and depth == 0:
            key, _, value = part.partition("=")
            out[key.strip()] = ast.literal_eval(value.strip())
            part = ""
        else:
            part += ch
    return out


@app.command()
def main(
    names: Annotated[list[str] | None, typer.Argument(help="Setting names or key=value lists.")] = None,
    list_: bool = typer.Option(False, "--list"),
    time: bool = typer.Option(False, "--time"),
) -> None:
    if list_:
        for k, v in SETTINGS.items():
            print(f"{k}: {v}")
        return
    names = names or list(SETTINGS)
    settings = {**SETTINGS, **{n: parse_setting(n) for n in names if n not in SETTINGS and "=" in n}}
    unknown = [n for n in names if n not in settings]
    if unknown:
        raise typer.BadParameter(f"unknown setting(s) {unknown}; --list shows them", param_hint="NAMES")
    torch.manual_seed(0)
    data = load()
    print(HEADER, flush=True)
    for name in names:
        print(format_row(name, evaluate(data, settings[name])), flush=True)
    if time:
        base = ["preset"] + [n for n in names if n != "preset"]
        for k, v in time_1080(data, base, settings).items():
            print(f"1080p spatial filter, {k}: {v:.0f} ms")


if __name__ == "__main__":
    app()
