"""The options of ``torch-ssgi denoise``, reusable by any command that denoises sequences.

Each option is a typer ``Annotated`` alias (``PresetOption``, ``StrategyOption`` ...). :func:`denoise_options`
adds all of them to a command and hands it one :class:`~torch_ssgi.sequence.DenoiseSettings`::

    @app.command("denoise-many")
    @denoise_options
    def denoise_many(manifest: Path, out: Path, settings: DenoiseSettings) -> None: ...

:func:`settings_from_options` turns the option values into settings; a bad value gets one line
``torch-ssgi: error: --option: ...`` and exit status 2 (:func:`fail`). :func:`option_name` gives the option
of a :class:`~torch_ssgi.sequence.SettingsError` field.
"""

from __future__ import annotations

import functools
import inspect
import sys
import typing
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from .bilateral import STRATEGIES
from .pipeline import PRESETS
from .sequence import LAYER_ROLES, DenoiseSettings, SettingsError

__all__ = [
    "EXIT_USER_ERROR",
    "OPTION_NAMES",
    "AlbedoOption",
    "BlendFactorOption",
    "BlurOption",
    "CutsOption",
    "DeviceOption",
    "FovOption",
    "HalfOption",
    "KernelSizeOption",
    "MapOption",
    "PresetOption",
    "SigmaDepthOption",
    "SigmaNormalOption",
    "SigmaSpatialOption",
    "StrategyOption",
    "TemporalOption",
    "denoise_options",
    "fail",
    "frame_progress",
    "option_name",
    "settings_from_options",
]

EXIT_USER_ERROR = 2

PresetOption = Annotated[
    str,
    typer.Option(
        "--preset",
        help=f"Denoiser preset: {', '.join(PRESETS)} (seed: bilateral blur + temporal; quality: "
        "variance-guided a-trous + temporal).",
    ),
]
StrategyOption = Annotated[str, typer.Option("--strategy", help=f"Blur strategy: {', '.join(STRATEGIES)}.")]
DeviceOption = Annotated[str, typer.Option("--device", help="torch device: cpu, cuda, cuda:1, ...")]
BlurOption = Annotated[bool, typer.Option("--blur/--no-blur", help="Run the spatial filter.")]
TemporalOption = Annotated[
    bool,
    typer.Option(
        "--temporal/--no-temporal",
        help="Run temporal accumulation (with motion vectors in the input: the reprojecting mode).",
    ),
]
KernelSizeOption = Annotated[int, typer.Option("--kernel-size", help="Odd blur window size.")]
SigmaSpatialOption = Annotated[float, typer.Option("--sigma-spatial", help="Spatial sigma in pixels.")]
SigmaDepthOption = Annotated[float, typer.Option("--sigma-depth", help="Depth sigma (scene units).")]
SigmaNormalOption = Annotated[float, typer.Option("--sigma-normal", help="Normal exponent.")]
BlendFactorOption = Annotated[
    float, typer.Option("--blend-factor", help="Weight of the current frame in temporal blending.")
]
AlbedoOption = Annotated[
    str | None,
    typer.Option(
        "--albedo",
        help="Demodulate with this albedo layer (EXR, e.g. DiffCol) or key (.npz, e.g. albedo): the spatial "
        "filter runs on radiance / albedo.",
        show_default=False,
    ),
]
HalfOption = Annotated[
    bool, typer.Option("--half/--no-half", help="EXR output: store the denoised channels as float16.")
]
CutsOption = Annotated[
    str | None,
    typer.Option(
        "--cuts",
        help="Frame numbers where the history restarts (camera cuts), comma-separated, e.g. 12,40. "
        "Gaps in the frame numbers restart it too.",
        show_default=False,
    ),
]
MapOption = Annotated[
    list[str] | None,
    typer.Option(
        "--map",
        help=f"EXR layer for a role, ROLE=LAYER (roles: {', '.join(LAYER_ROLES)}), e.g. "
        "radiance=ViewLayer.DiffInd; repeatable.",
        show_default=False,
    ),
]

FovOption = Annotated[
    float | None,
    typer.Option(
        "--fov",
        help="EXR input: the camera's horizontal field of view in degrees, to convert a depth that is a "
        "distance along the ray (Mitsuba's depth AOV) to view depth.",
        show_default=False,
    ),
]

_DEFAULTS = DenoiseSettings()

#: The option parameters :func:`denoise_options` adds, in ``--help`` order: (name, alias, default).
_PARAMETERS = (
    ("preset", PresetOption, _DEFAULTS.preset),
    ("strategy", StrategyOption, _DEFAULTS.strategy),
    ("device", DeviceOption, _DEFAULTS.device),
    ("blur", BlurOption, _DEFAULTS.blur),
    ("temporal", TemporalOption, _DEFAULTS.temporal),
    ("kernel_size", KernelSizeOption, _DEFAULTS.kernel_size),
    ("sigma_spatial", SigmaSpatialOption, _DEFAULTS.sigma_spatial),
    ("sigma_depth", SigmaDepthOption, _DEFAULTS.sigma_depth),
    ("sigma_normal", SigmaNormalOption, _DEFAULTS.sigma_normal),
    ("blend_factor", BlendFactorOption, _DEFAULTS.blend_factor),
    ("albedo", AlbedoOption, None),
    ("half", HalfOption, False),
    ("cuts", CutsOption, None),
    ("map", MapOption, None),
    ("fov", FovOption, None),
)
#: The keyword names of the options, as :func:`settings_from_options` takes them.
OPTION_NAMES: tuple[str, ...] = tuple(name for name, _, _ in _PARAMETERS)

_FLAGS = {"layer_map": "--map", "blur": "--blur/--no-blur", "temporal": "--temporal/--no-temporal"}


def option_name(field: str) -> str:
    """The command-line option of a :class:`DenoiseSettings` field: ``kernel_size`` -> ``--kernel-size``."""
    return _FLAGS.get(field, "--" + field.replace("_", "-"))


def frame_progress(console: Console) -> Progress:
    """A progress bar for streaming commands: frames done, the last frame's time (``frame_ms`` field), ETA.

    Example:
        >>> import io
        >>> with frame_progress(Console(file=io.StringIO())) as progress:
        ...     task = progress.add_task("denoise", total=2, frame_ms="")
        ...     progress.update(task, completed=1, frame_ms="12 ms/frame")
    """
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[frame_ms]}"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
        transient=False,
    )


def fail(message: str) -> None:
    """Writes ``torch-ssgi: error: MESSAGE`` as one line on stderr and exits with status 2."""
    sys.stderr.write(f"torch-ssgi: error: {' '.join(message.split())}\n")
    raise typer.Exit(EXIT_USER_ERROR)


def _parse_cuts(text: str | None) -> tuple[int, ...]:
    if text is None or not text.strip():
        return ()
    try:
        return tuple(int(part) for part in text.replace(" ", "").split(",") if part)
    except ValueError:
        raise SettingsError(
            "cuts", f"expected comma-separated frame numbers such as 12,40, got {text!r}"
        ) from None


def _parse_map(entries: list[str] | None) -> tuple[tuple[str, str], ...]:
    pairs = []
    for entry in entries or ():
        role, sep, layer = entry.partition("=")
        if not sep:
            raise SettingsError(
                "layer_map", f"expected ROLE=LAYER such as radiance=ViewLayer.Combined, got {entry!r}"
            )
        pairs.append((role.strip(), layer.strip()))
    return tuple(pairs)


def settings_from_options(
    *,
    preset: str = _DEFAULTS.preset,
    strategy: str = _DEFAULTS.strategy,
    device: str = _DEFAULTS.device,
    blur: bool = _DEFAULTS.blur,
    temporal: bool = _DEFAULTS.temporal,
    kernel_size: int = _DEFAULTS.kernel_size,
    sigma_spatial: float = _DEFAULTS.sigma_spatial,
    sigma_depth: float = _DEFAULTS.sigma_depth,
    sigma_normal: float = _DEFAULTS.sigma_normal,
    blend_factor: float = _DEFAULTS.blend_factor,
    albedo: str | None = None,
    half: bool = False,
    cuts: str | None = None,
    map: list[str] | None = None,  # noqa: A002 - the option's name
    fov: float | None = None,
) -> DenoiseSettings:
    """The :class:`DenoiseSettings` of the option values (``cuts``: ``"12,40"``; ``map``: ``["ROLE=LAYER"]``).

    Raises:
        SettingsError: a bad value, naming the field (:func:`option_name` gives its option).

    Example:
        >>> settings_from_options(preset="quality", cuts="40,12", map=["radiance=ViewLayer.DiffInd"]).cuts
        (12, 40)
    """
    return DenoiseSettings(
        preset=preset,
        strategy=strategy,
        device=device,
        blur=blur,
        temporal=temporal,
        kernel_size=kernel_size,
        sigma_spatial=sigma_spatial,
        sigma_depth=sigma_depth,
        sigma_normal=sigma_normal,
        blend_factor=blend_factor,
        albedo=albedo,
        half=half,
        cuts=_parse_cuts(cuts),
        layer_map=_parse_map(map),
        fov=fov,
    )


def denoise_options(command):
    """Adds denoise's options to a typer command; the command receives them as ``settings``.

    The command must take a ``settings`` parameter; the options are appended after its own parameters.
    A bad option value ends the command with :func:`fail` before it runs.
    """
    signature = inspect.signature(command)
    if "settings" not in signature.parameters:
        raise TypeError(f"{command.__name__}: expected a 'settings' parameter to receive DenoiseSettings")
    hints = typing.get_type_hints(command, include_extras=True)  # resolves string annotations
    own = [
        p.replace(annotation=hints.get(p.name, p.annotation))
        for p in signature.parameters.values()
        if p.name != "settings"
    ]
    added = [
        inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=alias)
        for name, alias, default in _PARAMETERS
    ]

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        values = {name: kwargs.pop(name) for name in OPTION_NAMES if name in kwargs}
        try:
            settings = settings_from_options(**values)
        except SettingsError as err:
            fail(f"{option_name(err.field)}: {err.detail}")
        return command(*args, settings=settings, **kwargs)

    parameters = own + added
    wrapper.__signature__ = signature.replace(parameters=parameters, return_annotation=None)
    wrapper.__annotations__ = {p.name: p.annotation for p in parameters}
    return wrapper
