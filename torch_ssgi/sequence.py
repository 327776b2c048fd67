"""Denoise one sequence of frames from disk to disk, one frame at a time: what ``torch-ssgi denoise`` runs.

:func:`denoise_sequence` reads a sequence (an ``.npz`` file or EXR frames, see :mod:`torch_ssgi.io.frames`),
denoises it in frame order with one :class:`~torch_ssgi.SSGIDenoiser` configured by a
:class:`DenoiseSettings`, and writes each output as soon as its frame is done:

* memory stays flat in the sequence length: one input frame, one output frame and the temporal history are
  held at a time (an ``.npz`` input is loaded whole, its output streamed into ``OUT/denoised.npz``);
* the temporal history is reset at a gap in the frame numbers (``frame_0007`` after ``frame_0005``) and at
  every frame number in ``settings.cuts`` (camera cuts): that frame is denoised as a first frame;
* every output (each EXR frame, ``denoised.npz``, ``preview.png``) is written under a temporary name in its
  folder and renamed when complete, so a crash or a bad frame never leaves a half-written file;
* every input frame is checked before any output is written where the format allows it (EXR: all headers).

:class:`DenoiseSettings` is frozen and JSON-safe (:meth:`~DenoiseSettings.to_dict` /
:meth:`~DenoiseSettings.from_dict`), so a batch runner can record the settings a sequence was made with.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import Tensor

from .io.atomic import write_atomic
from .io.frames import InputFrame, open_frames

__all__ = [
    "LAYER_ROLES",
    "DenoiseSettings",
    "FrameProgress",
    "SequenceResult",
    "SettingsError",
    "denoise_sequence",
]

#: The roles a ``layer_map`` entry may name (EXR input).
LAYER_ROLES: tuple[str, ...] = ("radiance", "depth", "normal", "motion", "albedo")


class SettingsError(ValueError):
    """A bad setting; ``field`` names it (the ``torch-ssgi denoise`` option is ``--`` + field, dashed)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.detail = message


def _denoiser_error(err: Exception) -> SettingsError:
    """Maps an :class:`SSGIDenoiser` argument error ("kernel_size: expected ...") to its settings field."""
    text = str(err)
    name, _, detail = text.partition(":")
    name = {"enable_blur": "blur", "enable_temporal": "temporal"}.get(name.strip(), name.strip())
    fields = {f.name for f in dataclasses.fields(DenoiseSettings)}
    if name in fields and detail:
        return SettingsError(name, detail.strip())
    return SettingsError("settings", text)


@dataclass(frozen=True)
class DenoiseSettings:
    """Everything that decides a sequence's output, as plain JSON-safe values.

    Args:
        preset: ``"seed"`` or ``"quality"`` (:data:`torch_ssgi.pipeline.PRESETS`).
        strategy: the blur strategy (:data:`torch_ssgi.bilateral.STRATEGIES`).
        device: a torch device name (checked when a sequence runs: ``cuda`` must exist there).
        blur, temporal: run the spatial filter / the temporal accumulation.
        kernel_size, sigma_spatial, sigma_depth, sigma_normal, blend_factor: see :class:`SSGIDenoiser`.
        albedo: the albedo layer (EXR, e.g. ``"DiffCol"``) or key (``.npz``) to demodulate with; None: none.
        half: EXR output: store the denoised channels as float16 (others keep their type).
        cuts: frame numbers where the history restarts (camera cuts), sorted, unique.
        layer_map: EXR input: ``(role, layer)`` pairs overriding the renderer naming (roles:
            :data:`LAYER_ROLES`), e.g. ``(("radiance", "ViewLayer.DiffInd"),)``; sorted by role.
        fov: EXR input: the camera's horizontal field of view in degrees, to convert a depth that is a
            distance along the camera ray (Mitsuba's depth AOV) to view depth; None: not known.

    Raises:
        SettingsError: a value of the wrong type or outside its range, naming the field.

    Example:
        >>> s = DenoiseSettings(preset="quality", cuts=(40, 12), layer_map={"radiance": "ViewLayer.DiffInd"})
        >>> s.cuts, s.layer_map
        ((12, 40), (('radiance', 'ViewLayer.DiffInd'),))
        >>> DenoiseSettings.from_dict(s.to_dict()) == s
        True
    """

    preset: str = "seed"
    strategy: str = "fused"
    device: str = "cpu"
    blur: bool = True
    temporal: bool = True
    kernel_size: int = 5
    sigma_spatial: float = 2.0
    sigma_depth: float = 0.1
    sigma_normal: float = 16.0
    blend_factor: float = 0.1
    albedo: str | None = None
    half: bool = False
    cuts: tuple[int, ...] = ()
    layer_map: tuple[tuple[str, str], ...] = field(default=())
    fov: float | None = None

    def __post_init__(self) -> None:
        for name in ("blur", "temporal", "half"):
            if not isinstance(getattr(self, name), bool):
                raise SettingsError(name, f"expected a bool, got {getattr(self, name)!r}")
        for name in ("preset", "strategy", "device"):
            if not isinstance(getattr(self, name), str):
                raise SettingsError(name, f"expected a string, got {getattr(self, name)!r}")
        if self.albedo is not None and (not isinstance(self.albedo, str) or not self.albedo):
            raise SettingsError("albedo", f"expected a layer name or None, got {self.albedo!r}")
        if self.fov is not None:
            if isinstance(self.fov, bool) or not isinstance(self.fov, (int, float)) or not 0 < self.fov < 180:
                raise SettingsError("fov", f"expected degrees in (0, 180), got {self.fov!r}")
            object.__setattr__(self, "fov", float(self.fov))
        object.__setattr__(self, "cuts", _cuts(self.cuts))
        object.__setattr__(self, "layer_map", _layer_map(self.layer_map))
        self.denoiser()  # the denoiser's own checks (sigmas, kernel size, preset, strategy)

    def denoiser(self, *, time_passes: bool = False):
        """A fresh :class:`~torch_ssgi.SSGIDenoiser` with these settings."""
        from .pipeline import SSGIDenoiser

        try:
            return SSGIDenoiser(
                self.kernel_size,
                self.sigma_spatial,
                self.sigma_depth,
                self.sigma_normal,
                self.blend_factor,
                strategy=self.strategy,
                enable_blur=self.blur,
                enable_temporal=self.temporal,
                time_passes=time_passes,
                preset=self.preset,
            )
        except (ValueError, TypeError) as err:
            raise _denoiser_error(err) from None

    def to_dict(self) -> dict:
        """JSON-safe: tuples become lists, ``layer_map`` a ``{role: layer}`` dict."""
        out = dataclasses.asdict(self)
        out["cuts"] = list(self.cuts)
        out["layer_map"] = dict(self.layer_map)
        return out

    @classmethod
    def from_dict(cls, data: Mapping) -> DenoiseSettings:
        """The inverse of :meth:`to_dict`; unknown keys are an error (settings from another version)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SettingsError(unknown[0], f"unknown setting; expected one of {', '.join(sorted(known))}")
        values = dict(data)
        if "cuts" in values:
            values["cuts"] = tuple(values["cuts"])
        return cls(**values)


def _cuts(value) -> tuple[int, ...]:
    try:
        items = list(value)
    except TypeError:
        raise SettingsError("cuts", f"expected frame numbers, got {value!r}") from None
    for v in items:
        if isinstance(v, bool) or not isinstance(v, int):
            raise SettingsError("cuts", f"expected integer frame numbers, got {v!r}")
    return tuple(sorted(set(items)))


def _layer_map(value) -> tuple[tuple[str, str], ...]:
    pairs = list(value.items()) if isinstance(value, Mapping) else [tuple(p) for p in value]
    seen: dict[str, str] = {}
    for pair in pairs:
        if len(pair) != 2 or not all(isinstance(v, str) for v in pair):
            raise SettingsError("layer_map", f"expected (role, layer) string pairs, got {pair!r}")
        role, layer = pair
        if role not in LAYER_ROLES:
            raise SettingsError(
                "layer_map", f"unknown role {role!r}; expected one of {', '.join(LAYER_ROLES)}"
            )
        if not layer:
            raise SettingsError("layer_map", f"{role}: expected a layer name, got an empty string")
        if role in seen and seen[role] != layer:
            raise SettingsError("layer_map", f"{role} given twice ({seen[role]!r} and {layer!r})")
        seen[role] = layer
    return tuple(sorted(seen.items()))


@dataclass(frozen=True)
class FrameProgress:
    """Passed to ``on_frame`` after each frame: ``index`` (0-based) of ``total``, its frame ``number``,
    the seconds that frame took (read, denoise, write) and the seconds since the sequence started."""

    index: int
    total: int
    number: int
    seconds: float
    elapsed: float


@dataclass(frozen=True)
class SequenceResult:
    """What :func:`denoise_sequence` did: ``frames`` denoised in ``seconds`` (wall clock, reading and
    writing included), the ``outputs`` written (frame files in order, or ``denoised.npz``), the
    ``preview`` PNG, the frame numbers where the history was ``resets`` (gaps and cuts; not the first
    frame) and the mean milliseconds per pass (``ms_per_pass``, first frame left out when there are more)."""

    frames: int
    seconds: float
    outputs: tuple[Path, ...]
    preview: Path
    resets: tuple[int, ...]
    ms_per_pass: dict[str, float]
    shape: tuple[int, int, int]


def _device(name: str) -> torch.device:
    try:
        device = torch.device(name)
    except (RuntimeError, ValueError):
        raise SettingsError("device", f"expected a torch device such as cpu or cuda, got {name!r}") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise SettingsError("device", "CUDA was asked for but is not available; use --device cpu")
    return device


def _mean_ms(samples: dict[str, list[float]]) -> dict[str, float]:
    out = {}
    for name, values in samples.items():
        if values:
            kept = values[1:] if len(values) > 1 else values
            out[name] = sum(kept) / len(kept)
    return out


def _write_preview(path: Path, frame: InputFrame, denoised: Tensor) -> Path:
    from .scenes.metrics import exposure_for
    from .scenes.preview import depth_panel, normal_panel, radiance_panel, save_grid

    def rgb(x: Tensor) -> Tensor:
        return x[:, :3] if x.shape[1] >= 3 else x[:, :1].expand(-1, 3, -1, -1)

    exposure = exposure_for(frame.radiance)
    if not math.isfinite(exposure):
        exposure = 1.0
    panels = [
        ("input", radiance_panel(rgb(frame.radiance), exposure)),
        ("denoised", radiance_panel(rgb(denoised), exposure)),
        ("depth", depth_panel(frame.depth)),
        ("normals", normal_panel(frame.normal)),
    ]
    return write_atomic(path, lambda tmp: save_grid(panels, tmp))


def denoise_sequence(
    input: str | Path,
    out: str | Path,
    settings: DenoiseSettings | None = None,
    *,
    on_frame: Callable[[FrameProgress], None] | None = None,
) -> SequenceResult:
    """Denoises the sequence at ``input`` frame by frame into the folder ``out``.

    Args:
        input: an ``.npz`` file, an ``.exr`` file, a ``frame_####.exr`` pattern or a folder of EXR files.
        out: the output folder (created). ``.npz`` input: ``OUT/denoised.npz`` (key ``denoised``, the
            layout of ``radiance``, float32). EXR input: one EXR per input frame under the input file's
            name, the radiance layer's R, G, B replaced by the denoised colour. Both: ``OUT/preview.png``
            (last frame: input / denoised / depth / normals).
        settings: the :class:`DenoiseSettings` (default: all defaults).
        on_frame: called with a :class:`FrameProgress` after each frame is written.

    Returns:
        A :class:`SequenceResult`.

    Raises:
        FramesError: unreadable or inconsistent input, naming the file and the layer.
        SettingsError: a setting that cannot run here (e.g. ``device="cuda"`` without CUDA).

    Example:
        >>> import tempfile, os, numpy as np
        >>> folder = tempfile.mkdtemp()
        >>> n = np.zeros((3, 3, 8, 10)); n[:, 2] = 1
        >>> np.savez(os.path.join(folder, "f.npz"), radiance=np.random.rand(3, 3, 8, 10),
        ...          depth=np.ones((3, 8, 10)), normal=n)
        >>> result = denoise_sequence(os.path.join(folder, "f.npz"), os.path.join(folder, "out"),
        ...                           DenoiseSettings(cuts=(2,)))
        >>> result.frames, [p.name for p in result.outputs], result.resets
        (3, ['denoised.npz'], (2,))
    """
    settings = DenoiseSettings() if settings is None else settings
    if not isinstance(settings, DenoiseSettings):
        raise TypeError(f"settings: expected a DenoiseSettings, got {type(settings).__name__}")
    device = _device(settings.device)
    out = Path(out)
    start = time.perf_counter()
    source = open_frames(input, albedo=settings.albedo, layer_map=dict(settings.layer_map), fov=settings.fov)
    denoiser = settings.denoiser(time_passes=True)
    cuts = set(settings.cuts)
    samples: dict[str, list[float]] = {name: [] for name in denoiser.passes}
    resets: list[int] = []
    last: tuple[InputFrame, Tensor] | None = None
    previous: int | None = None
    writer = source.writer(out, half=settings.half)  # checks the output before anything is written
    out.mkdir(parents=True, exist_ok=True)
    try:
        with torch.inference_mode():
            frame_start = time.perf_counter()
            for frame in source:
                if previous is not None and (frame.number != previous + 1 or frame.number in cuts):
                    denoiser.reset()
                    resets.append(frame.number)
                previous = frame.number
                parts = [frame.radiance, frame.depth, frame.normal, frame.motion, frame.albedo]
                x, d, n, m, a = (None if p is None else p.to(device) for p in parts)
                denoised = denoiser(x, d, n, m, albedo=a).cpu()
                for name, ms in denoiser.timings.items():
                    samples[name].append(ms)
                writer.write(frame, denoised)
                last = (frame, denoised)
                now = time.perf_counter()
                if on_frame is not None:
                    on_frame(
                        FrameProgress(
                            frame.index, source.frames, frame.number, now - frame_start, now - start
                        )
                    )
                frame_start = now
        outputs = writer.close()
    except BaseException:
        writer.abort()
        raise
    preview = _write_preview(out / "preview.png", *last)
    frame = last[0]
    return SequenceResult(
        frames=source.frames,
        seconds=time.perf_counter() - start,
        outputs=tuple(outputs),
        preview=preview,
        resets=tuple(resets),
        ms_per_pass=_mean_ms(samples),
        shape=tuple(frame.radiance.shape[1:]),
    )
