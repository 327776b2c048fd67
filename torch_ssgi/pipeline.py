"""The seed's pass order as one module: SSGI -> bilateral blur -> temporal accumulation -> (lighting).

Either pass can be switched off (``enable_blur`` / ``enable_temporal``); with both off the denoiser is the
identity. :meth:`SSGIDenoiser.for_scene` switches on only what a simulated scene needs:

==========================  ==========================  ====================================================
scene                       passes                      why
==========================  ==========================  ====================================================
no ``noise`` effect         none (identity)             nothing to denoise: the signal is the ground truth
static camera, noisy        blur + temporal (seed)      accumulation without reprojection is exact here
moving camera, noisy        blur + temporal (moving)    pass ``motion`` to ``forward``: the history is
                                                        reprojected with disocclusion tests, history length
                                                        and clamping (the seed blend would smear)
==========================  ==========================  ====================================================

Presets (``preset=``, :data:`PRESETS`): ``"seed"`` (the default) is exactly the seed's pipeline above.
``"quality"`` is SVGF's order, tuned on real path-traced frames (benchmarks/results/real_renders.md):

1. the signal: ``emission`` subtracted when given (a renderer's emission pass of the same samples), else the
   directly visible emitters found in the frame (:func:`torch_ssgi.emitters.find_emitters`), with the
   ``emitter_rim`` pixels around them that show sub-pixel coverage (their edge's other side), kept out of
   the filter (``exclude=``: they give no weight, so a light is never smeared onto the ceiling around it),
   then filtered among themselves only (:mod:`torch_ssgi.emitter_rim`: the coverage noise of a light's
   edge, ``0``, ``L/2`` or ``L`` at 2 spp, averaged along the edge, where it carried most of the linear HDR
   error); with ``albedo``, ``radiance / albedo`` where albedo > ``ALBEDO_EPS`` (elsewhere, e.g. emitters,
   the radiance itself), multiplied back at the end;
2. ``accumulate_first``: these raw samples are accumulated in the reprojected history (the moving mode of
   :class:`TemporalAccumulation`, zero motion for a static camera; history length, disocclusion tests, no
   clip box: ``accumulate_clamp`` False, since clipping the history to the neighbourhood of 2-4 raw samples
   undid most of the accumulation on real renders), so the spatial filter never feeds back into the history;
3. the variance-guided a-trous filter of :mod:`torch_ssgi.atrous` on the accumulated signal (4 passes of
   3x3 taps, steps 1, 2, 4, 8, ``sigma_luminance`` 6); its depth tolerance ``sigma_depth_scale`` (0.3) times
   the constructor's ``sigma_depth``, growing as ``step^2`` (``depth_step_power`` 2: the wide passes read
   across a slanted surface, the first stays tight at edges), and pass 0 compares the luminance guide
   (``prefilter_luminance``: one noisy sample no longer decides the closest taps); its variance: the
   temporal moments of the samples' luminance (accumulated in the same pass, never clipped) divided by the
   frames the mean holds, where the history holds ``MIN_TEMPORAL_FRAMES`` frames, else the filter's
   spatial estimate of what it filters. The emitters' segment is filtered among itself with 5x5 taps and
   the depth tolerance ``rim_sigma_depth_scale`` (0.175) times ``sigma_depth``: a light and the surface it
   sits in average along their shared edge, less across it.

``accumulate_first=False`` and ``emitters=False`` give the earlier quality pipeline (filter, then the
seed-mode or moving accumulation of the filtered frame). The firefly clamp (:mod:`torch_ssgi.firefly`) is
available (``firefly=True``) but off in the preset: it cost 0.6 dB on the emitter render and up to 1.2 dB on
the simulator's scenes. The blur settings (``kernel_size`` ...) configure ``blur``; the quality filter
takes the normal sigma from them, and its depth sigmas as the scales above of the blur's.

Per-pass cost: with ``time_passes=True`` every call records ``timings`` (milliseconds of the last call per
enabled pass; CUDA is synchronised around each pass so the numbers are real, which costs a little).
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

from ._checks import check_choice, check_image, check_same_layout
from .albedo import ALBEDO_EPS, albedo_factor, demodulate_with_factor, remodulate
from .atrous import ATrousFilter
from .bilateral import BilateralBlur, Strategy
from .emitter_rim import EMITTER_RIM, FilterAmong, find_segment
from .emitters import FindEmitters
from .firefly import FireflyClamp
from .strategy import AUTO, NATIVE
from .temporal import TEMPORAL_STRATEGIES, TemporalAccumulation
from .variance import MIN_TEMPORAL_FRAMES, luminance_moments, moments_variance

if TYPE_CHECKING:
    from .scenes import Scene

__all__ = ["SSGIDenoiser", "PASS_NAMES", "PRESETS", "ALBEDO_EPS", "albedo_factor"]

#: Names of the passes, in the order they run (with ``preset="quality"``, "blur" is the a-trous filter).
PASS_NAMES: tuple[str, ...] = ("blur", "temporal")

#: The presets' spatial filter settings (``"seed"``: the bilateral blur, configured by the constructor).
PRESETS: dict[str, dict] = {
    "seed": {},
    "quality": {
        "passes": 4,
        "kernel_size": 3,
        "sigma_spatial": 2.0,
        "sigma_luminance": 6.0,
        "variance_kernel_size": 3,
        "sigma_depth_scale": 0.3,
        "depth_step_power": 2.0,
        "prefilter_luminance": True,
        "rim_kernel_size": 5,
        "rim_sigma_depth_scale": 0.175,
        "temporal_variance": True,
        "firefly": False,
        "emitters": True,
        "emitter_rim": EMITTER_RIM,
        "accumulate_first": True,
        "accumulate_clamp": False,
    },
}


def temporal_strategy(strategy: str) -> str:
    """The temporal stages' strategy for the denoiser's ``strategy``: the same name where the temporal
    module has it (``"auto"``, ``"compiled"``, ``"native"``), else its torch path ``"eager"``."""
    return strategy if strategy in TEMPORAL_STRATEGIES else "eager"


def spatial_strategies(strategy: str) -> tuple[str, str]:
    """The quality preset's a-trous filter's (and emitter segment's) and emitter search's strategies for the
    denoiser's ``strategy``: ``"auto"`` and ``"native"`` as they are, any other (a torch path of the blur:
    ``"fused"``, ``"unfold"``, ``"compiled"``) their torch paths ``"fused"`` and ``"torch"``.

    Example:
        >>> spatial_strategies("auto"), spatial_strategies("compiled")
        (('auto', 'auto'), ('fused', 'torch'))
    """
    if strategy in (AUTO, NATIVE):
        return strategy, strategy
    return "fused", "torch"


def _check_flag(name: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise TypeError(f"{name}: expected a bool, got {value!r} ({type(value).__name__})")
    return value


class SSGIDenoiser(nn.Module):
    """Bilateral blur followed by temporal accumulation; its output replaces the SSGI texture for lighting.

    Args:
        kernel_size, sigma_spatial, sigma_depth, sigma_normal, strategy: see :class:`BilateralBlur`.
            With ``preset="quality"`` the a-trous filter and the emitter segment take ``sigma_depth``
            times the preset's ``sigma_depth_scale`` / ``rim_sigma_depth_scale`` (0.3 / 0.175: set
            ``sigma_depth`` for the scene's depth unit, and both follow).
            The temporal stages take the same strategy where they have it (``"auto"``, the default,
            ``"compiled"``, ``"native"``), else their torch path (:func:`temporal_strategy`); the quality
            preset's a-trous filter and emitter stages ``"auto"`` or ``"native"`` as given, else their
            torch paths (:func:`spatial_strategies`).
        blend_factor: see :class:`TemporalAccumulation`.
        enable_blur: run the bilateral blur (default True).
        enable_temporal: run the temporal accumulation (default True).
        time_passes: record :attr:`timings` on every call (default False: no synchronisation overhead).
        preset: ``"seed"`` (default, exactly the seed's pipeline) or ``"quality"`` (see the module docstring).
        firefly: override the preset's firefly clamp (None: the preset's choice, off in both).
        emitters: override the preset's emitter search (None: the preset's choice, on in ``"quality"``):
            without an ``emission`` input, directly visible emitters are found and kept out of the filter.
        accumulate_first: override the preset's order (None: the preset's; True in ``"quality"``, which
            it needs): accumulate the raw samples, then filter the accumulated signal.
        emitter_rim: override the preset's emitter segment (None: the preset's, ``EMITTER_RIM`` in
            ``"quality"``; False: found emitters keep their own values; an int >= 0: the found emitters
            and the pixels within that many of them that show sub-pixel coverage are filtered among
            themselves, see :mod:`torch_ssgi.emitter_rim`).

    Attributes:
        blur: the :class:`BilateralBlur` stage (kept even when disabled, so its settings stay visible).
        temporal: the :class:`TemporalAccumulation` stage (holds the history).
        enable_blur, enable_temporal, time_passes: as above; may be changed between calls.
        timings: ``{pass name: milliseconds}`` of the last call, enabled passes only (with ``time_passes``).
        paths: ``{pass name: strategy}`` the last call's passes ran (``"auto"`` resolved, e.g.
            ``"native"``), recorded with :attr:`timings` (with ``time_passes``).

    Shape:
        - radiance: ``(B, C, H, W)``; depth: ``(B, 1, H, W)``; normal: ``(B, 3, H, W)``
        - output: ``(B, C, H, W)``, dtype of radiance (with every pass disabled, ``radiance`` itself)

    Example:
        >>> import torch
        >>> denoiser = SSGIDenoiser()
        >>> x, d = torch.rand(1, 3, 24, 40), torch.ones(1, 1, 24, 40)
        >>> n = torch.zeros(1, 3, 24, 40); n[:, 2] = 1
        >>> for _ in range(3):
        ...     out = denoiser(x, d, n)
        >>> out.shape, denoiser.temporal.frames_accumulated
        (torch.Size([1, 3, 24, 40]), 3)
        >>> blur_only = SSGIDenoiser(enable_temporal=False, time_passes=True)
        >>> _ = blur_only(x, d, n)
        >>> blur_only.passes, sorted(blur_only.timings)
        (('blur',), ['blur'])
    """

    def __init__(
        self,
        kernel_size: int = 5,
        sigma_spatial: float = 2.0,
        sigma_depth: float = 0.1,
        sigma_normal: float = 16.0,
        blend_factor: float = 0.1,
        *,
        strategy: Strategy = "auto",
        enable_blur: bool = True,
        enable_temporal: bool = True,
        time_passes: bool = False,
        preset: str = "seed",
        firefly: bool | None = None,
        emitters: bool | None = None,
        accumulate_first: bool | None = None,
        emitter_rim: int | bool | None = None,
    ) -> None:
        super().__init__()
        self.preset = check_choice("preset", preset, tuple(PRESETS))
        self.blur = BilateralBlur(kernel_size, sigma_spatial, sigma_depth, sigma_normal, strategy=strategy)
        cfg = PRESETS[preset]
        self.atrous = self.moments = self.firefly = None
        self.temporal_variance = False
        if preset == "quality":
            self.atrous = ATrousFilter(
                cfg["passes"],
                cfg["kernel_size"],
                cfg["sigma_spatial"],
                sigma_depth * cfg["sigma_depth_scale"],
                sigma_normal,
                cfg["sigma_luminance"],
                cfg["variance_kernel_size"],
                depth_step_power=cfg["depth_step_power"],
                prefilter_luminance=cfg["prefilter_luminance"],
                strategy=spatial_strategies(strategy)[0],
            )
            self.temporal_variance = cfg["temporal_variance"]
            self.moments = TemporalAccumulation(blend_factor, strategy=temporal_strategy(strategy))
        use_firefly = cfg.get("firefly", False) if firefly is None else _check_flag("firefly", firefly)
        if use_firefly:
            self.firefly = FireflyClamp(strategy=spatial_strategies(strategy)[1])
        use_emitters = cfg.get("emitters", False) if emitters is None else _check_flag("emitters", emitters)
        self.emitters = FindEmitters(strategy=spatial_strategies(strategy)[1]) if use_emitters else None
        # The preset's rim goes with its emitters; an explicit one needs them.
        rim = (cfg.get("emitter_rim") if use_emitters else None) if emitter_rim is None else emitter_rim
        if rim is True:
            rim = EMITTER_RIM
        self.emitter_rim = None
        if rim is not None and rim is not False:
            if self.atrous is None or self.emitters is None:
                raise ValueError(
                    f"emitter_rim: needs the quality preset's a-trous filter and emitters, got "
                    f"preset={preset!r}, emitters={use_emitters}"
                )
            self.emitter_rim = FilterAmong(
                rim,
                cfg["rim_kernel_size"],
                cfg["sigma_spatial"],
                sigma_depth * cfg["rim_sigma_depth_scale"],
                sigma_normal,
                strategy=spatial_strategies(strategy)[0],
            )
        first = cfg.get("accumulate_first", False)
        self.accumulate_first = (
            first if accumulate_first is None else _check_flag("accumulate_first", accumulate_first)
        )
        if self.accumulate_first and self.atrous is None:
            raise ValueError(
                f"accumulate_first: needs the quality preset's a-trous filter, got preset={preset!r}"
            )
        # The raw samples' history is not clipped to the current neighbourhood (accumulate_clamp False, as
        # SVGF): on real 4-spp noise the clip box of the noisy samples undid most of the accumulation.
        clamp = cfg.get("accumulate_clamp", True) if self.accumulate_first else True
        # SVGF's order accumulates the luminance moments of the same samples in the radiance's pass (same
        # taps, weights and history length; never clipped); the old order keeps its own moments module.
        fused = self.accumulate_first and self.temporal_variance
        self.temporal = TemporalAccumulation(
            blend_factor, clamp=clamp, strategy=temporal_strategy(strategy), moments=fused
        )
        if fused:
            self.moments = None
        self.enable_blur = _check_flag("enable_blur", enable_blur)
        self.enable_temporal = _check_flag("enable_temporal", enable_temporal)
        self.time_passes = _check_flag("time_passes", time_passes)
        self.timings: dict[str, float] = {}
        self.paths: dict[str, str] = {}

    @classmethod
    def for_scene(cls, scene: Scene, **kwargs) -> SSGIDenoiser:
        """A denoiser with only the passes ``scene`` needs (see the module docstring's table).

        Args:
            scene: a :class:`torch_ssgi.scenes.Scene`.
            **kwargs: any other constructor argument (sigmas, ``blend_factor``, ``strategy``, ``preset``,
                ``time_passes``); ``enable_blur`` / ``enable_temporal`` are decided by the scene.

        Example:
            >>> from torch_ssgi.scenes import builtin_scene
            >>> SSGIDenoiser.for_scene(builtin_scene("cornell")).passes
            ('blur', 'temporal')
            >>> SSGIDenoiser.for_scene(builtin_scene("moving-camera")).passes
            ('blur', 'temporal')
        """
        for key in ("enable_blur", "enable_temporal"):
            if key in kwargs:
                raise TypeError(f"for_scene: {key} is decided by the scene; construct SSGIDenoiser directly")
        effects = getattr(scene, "effects", None)
        if effects is None or not hasattr(scene, "is_moving"):
            raise TypeError(f"scene: expected a torch_ssgi.scenes.Scene, got {type(scene).__name__}")
        noisy = effects.noise is not None
        return cls(**kwargs, enable_blur=noisy, enable_temporal=noisy)

    @property
    def passes(self) -> tuple[str, ...]:
        """Names of the enabled passes, in the order they run (empty: the identity)."""
        enabled = {"blur": self.enable_blur, "temporal": self.enable_temporal}
        order = PASS_NAMES[::-1] if self.accumulate_first else PASS_NAMES
        return tuple(name for name in order if enabled[name])

    def _timed(self, name: str, fn, *args, **kwargs) -> Tensor:
        if not self.time_passes:
            return fn(*args, **kwargs)
        sync = args[0].device.type == "cuda"
        if sync:
            torch.cuda.synchronize(args[0].device)
        start = time.perf_counter()
        out = fn(*args, **kwargs)
        if sync:
            torch.cuda.synchronize(args[0].device)
        self.timings[name] = (time.perf_counter() - start) * 1e3
        self.paths[name] = self._path(name)
        return out

    def _path(self, name: str) -> str:
        """The strategy pass ``name`` ran last: its main stage's ``last_path``, else ``"torch"``."""
        stage = self.temporal if name == "temporal" else (self.atrous or self.blur)
        return getattr(stage, "last_path", None) or "torch"

    def forward(
        self,
        radiance: Tensor,
        depth: Tensor,
        normal: Tensor,
        motion: Tensor | None = None,
        *,
        albedo: Tensor | None = None,
        emission: Tensor | None = None,
    ) -> Tensor:
        """Denoises one frame.

        Args:
            radiance: noisy SSGI ``(B, C, H, W)``; depth ``(B, 1, H, W)``; normal ``(B, 3, H, W)``.
            motion: optional backward motion in pixels ``(B, 2, H, W)``: the temporal pass then runs its
                moving mode (reprojection, disocclusion, history length, clamping); without it, the seed's
                (with ``accumulate_first``, the moving mode with zero motion).
            albedo: optional diffuse albedo ``(B, C, H, W)``, same layout as radiance: the spatial filter
                then runs on the demodulated signal (see the module docstring).
            emission: optional emitted radiance ``(B, C, H, W)`` seen by the camera, same layout as
                radiance, accumulated from the same samples (a renderer's emission pass): it is
                subtracted before the passes and added back after, so it is never filtered. Without
                it, presets with ``emitters`` find the visible emitters in the frame and keep them out.

        Returns:
            The denoised frame ``(B, C, H, W)`` in the dtype of ``radiance``.
        """
        self.timings, self.paths = {}, {}
        if not self.enable_blur:  # the blur checks its own inputs; keep the same contract without it
            check_image("radiance", radiance)
            check_image("depth", depth, channels=1)
            check_image("normal", normal, channels=3)
            check_same_layout("depth", depth, "radiance", radiance, channels=1)
            check_same_layout("normal", normal, "radiance", radiance, channels=3)
        for name, t in (("albedo", albedo), ("emission", emission)):
            if t is not None:
                check_image(name, t)
                check_same_layout(name, t, "radiance", radiance, channels=radiance.shape[1])
        if self.accumulate_first:
            return self._accumulate_first(radiance, depth, normal, motion, albedo, emission)
        out = radiance
        if self.enable_blur:
            plain = self.atrous is None and self.firefly is None and self.emitters is None
            if plain and albedo is None and emission is None:
                out = self._timed("blur", self.blur, out, depth, normal)
            else:
                out = self._timed("blur", self._spatial, out, depth, normal, motion, albedo, emission)
        if self.enable_temporal:
            if motion is None:
                out = self._timed("temporal", self.temporal, out)
            else:
                out = self._timed("temporal", self._moving_temporal, out, depth, normal, motion)
        return out

    def _demodulate(self, x: Tensor, depth: Tensor, normal: Tensor, albedo, emission):
        """``(signal, exclude, box, restore)``: the signal the passes filter (emission subtracted, albedo
        divided out, fireflies clamped), the emitter mask to keep out of the filter (None: nothing to keep
        out), the bounding box of the emitters' segment (None: unknown or no segment), and the function
        that turns a filtered signal back into radiance."""
        exclude = box = None
        if emission is not None:
            x = x - emission
        elif self.emitters is not None:
            # The emitters and their segment (without a rim: the mask itself) in one pass; an empty one
            # excludes nothing (the same output as an all-False mask, without its full-frame work).
            if self.emitter_rim is not None:
                found = self.emitter_rim.find(x, depth, normal, self.emitters)
            else:
                e = self.emitters
                found = find_segment(
                    x,
                    depth,
                    normal,
                    rim=0,
                    reach=0,
                    ratio=e.ratio,
                    min_neighbours=e.min_neighbours,
                    tolerance=e.tolerance,
                    strategy=e.strategy,
                )
            if found.box is not None:
                exclude, box = found.segment, found.box
        demod = spatial_strategies(self.blur.strategy)[1]  # "auto", "native" or "torch"
        factor = None  # the torch path's albedo factor, multiplied by again in restore
        if albedo is not None:
            x, factor = demodulate_with_factor(x, albedo, demod)
        if self.firefly is not None:
            x = self.firefly(x, depth, normal)

        def restore(out: Tensor, owned: bool = False) -> Tensor:
            # owned: out is a fresh filter output (never a history buffer), written in place when no
            # graph is recorded (one frame-sized allocation less).
            inplace = owned and not (torch.is_grad_enabled() and out.requires_grad)
            if albedo is not None:
                out = remodulate(out, albedo, demod, inplace=inplace, factor=factor)
            if emission is None:
                return out
            return out.add_(emission) if inplace else out + emission

        return x, exclude, box, restore

    # Under torch.compile the spatial stages run as they do eagerly: their filters are opaque calls anyway,
    # and inductor's reordering of the variance glue (E[l^2] - E[l]^2 cancels) moved outputs by 5e-5 relative.
    @torch.compiler.disable
    def _spatial(self, x: Tensor, depth: Tensor, normal: Tensor, motion, albedo, emission=None) -> Tensor:
        """The spatial stage beyond the seed: demodulation, emitters, firefly clamp, variance, a-trous."""
        x, exclude, box, restore = self._demodulate(x, depth, normal, albedo, emission)
        if self.atrous is None:
            # The seed blur has no exclusion input: the emitters keep their own values after it.
            out = self.blur(x, depth, normal)
            if exclude is not None:
                out = torch.where(exclude, x, out)
        else:
            variance = self._variance(x, depth, normal, motion)
            out = self.atrous(x, depth, normal, exclude=exclude, **variance)
            out = self._among(out, depth, normal, exclude, box)
        return restore(out, owned=out is not x)

    @torch.compiler.disable  # as _spatial: the SVGF order's stages stay eager under compile
    def _accumulate_first(self, radiance, depth, normal, motion, albedo, emission) -> Tensor:
        """SVGF's order: the demodulated samples are accumulated in the reprojected history, then filtered.

        The history holds the raw signal, so the spatial filter never feeds back into it. The filter's
        variance is that of the accumulated signal: the temporal moments' variance divided by the number
        of frames the pixel's mean holds (``min(history length, (2 - b) / b)`` for blend ``b``: the
        exponential average's steady state) where the history holds at least ``MIN_TEMPORAL_FRAMES``
        frames, and the filter's own spatial estimate of the accumulated signal elsewhere: the filter
        makes that choice itself from the moments and the history length (``moments=``,
        ``history_length=``, ``max_frames=``), with no frame-sized temporaries here.
        """
        x, exclude, box, restore = self._demodulate(radiance, depth, normal, albedo, emission)
        variance = {}
        if self.enable_temporal:
            if motion is None:
                motion = torch.zeros_like(depth, dtype=torch.float32).expand(-1, 2, -1, -1)
            x = self._timed("temporal", self._moving_temporal, x, depth, normal, motion)
            m = self.temporal.moments  # the samples' luminance moments, accumulated in the same pass
            if m is not None and self.enable_blur:
                # The filter reads the variance off them (trusted pixels) or estimates it (the others).
                b = self.temporal.blend_factor
                frames = (2.0 - b) / b if b > 0 else math.inf
                length = self.temporal.history_length
                variance = {"moments": m, "history_length": length, "max_frames": frames}
        if not self.enable_blur:
            return restore(x)
        out = self._timed("blur", self.atrous, x, depth, normal, exclude=exclude, **variance)
        return restore(self._among(out, depth, normal, exclude, box), owned=True)

    def _among(self, out: Tensor, depth: Tensor, normal: Tensor, segment, box) -> Tensor:
        """The emitters' segment filtered among itself (``emitter_rim``; the a-trous filter kept it out);
        ``box``: its bounding box, from :meth:`_demodulate`."""
        if self.emitter_rim is None or segment is None:
            return out
        # out: the filter's fresh output, written in place
        return self.emitter_rim(out, depth, normal, segment, inplace=True, box=box)

    def _variance(self, x: Tensor, depth: Tensor, normal: Tensor, motion) -> dict[str, object]:
        """The a-trous filter's variance arguments: the temporal moments where the history is long enough.

        Empty where every pixel takes the spatial estimate: the filter then computes it on its own prepared
        guides. With motion, the moments and their history length: the filter takes the moments' variance
        where the history holds ``MIN_TEMPORAL_FRAMES`` frames, its own spatial estimate elsewhere.
        """
        if not (self.temporal_variance and self.enable_temporal):
            return {}
        moments = luminance_moments(x).detach()
        if motion is None:
            m = self.moments(moments)
            if self.moments.frames_accumulated >= MIN_TEMPORAL_FRAMES:
                return {"variance": moments_variance(m)}
            return {}
        m = self.moments(moments, motion=motion, depth=depth, normal=normal)
        # The variance of the moments themselves (max_frames 1: not divided by the frames they hold).
        return {"moments": m, "history_length": self.moments.history_length, "max_frames": 1.0}

    def _moving_temporal(self, current: Tensor, depth: Tensor, normal: Tensor, motion: Tensor) -> Tensor:
        return self.temporal(current, motion=motion, depth=depth, normal=normal)

    def reset(self) -> None:
        """Forgets the temporal history (the next frame is a first frame)."""
        self.temporal.reset()
        if self.moments is not None:
            self.moments.reset()

    def extra_repr(self) -> str:
        return (
            f"preset={self.preset!r}, strategy={self.blur.strategy!r}, passes={self.passes}, "
            f"time_passes={self.time_passes}"
        )
