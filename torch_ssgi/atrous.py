"""Variance-guided edge-aware a-trous filter (SVGF-style): the seed's weight times a luminance term.

Pass ``i`` (``i = 0 .. passes - 1``, step ``s = 2^i``) filters the previous pass's output ``x`` with the
taps ``q = p + s * o`` for every offset ``o`` of the ``k x k`` window (coordinates clamped to the image):

    w(p, q) = exp(-|o|^2 / (2 sigma_spatial^2))                       # the seed's Gaussian, in taps
            * exp(-|d(q) - d(p)| / sigma_depth)                       # the seed's depth term
            * max(dot(n(p), n(q)), 0) ^ sigma_normal                  # the seed's normal term
            * exp(-|l(q) - l(p)| / (sigma_luminance * sqrt(g3(var)(p)) + LUMINANCE_EPS))
    out(p)  = sum_q w(p, q) x(q) / sum_q w(p, q)
    var'(p) = sum_q w(p, q)^2 var(q) / (sum_q w(p, q))^2               # the variance of out, for pass i+1

``l`` is the luminance of ``x`` (:func:`torch_ssgi.variance.luminance`), ``var`` the variance of ``l``
going into the pass (pass 0: the given estimate, by default :func:`torch_ssgi.variance.spatial_variance`
of the input; later passes: ``var'`` of the previous pass, as SVGF propagates it) and ``g3`` a 3x3
``[1, 2, 1]^2 / 16`` blur of it (clamped coordinates), which steadies the estimate as SVGF does. With
``sigma_luminance=None`` the luminance term is 1 and one pass is the seed's :func:`bilateral_blur`.

Pass 0's variance, per pixel (with temporal moments: SVGF's rule):

* ``variance`` given: that value;
* ``moments`` ``(m1, m2)`` and ``history_length`` given (e.g. :attr:`torch_ssgi.TemporalAccumulation.moments`
  and ``.history_length``): ``max(m2 - m1^2, 0) / min(max(history_length, 1), max_frames)`` where
  ``history_length >= MIN_TEMPORAL_FRAMES`` (:data:`torch_ssgi.variance.MIN_TEMPORAL_FRAMES`: the moments
  are trusted; the division turns the variance of the samples into that of their mean), the spatial
  estimate elsewhere (a short or NaN history);
* neither: the spatial estimate everywhere.

Non-finite or negative values count as 0. The spatial estimate is :func:`torch_ssgi.variance.spatial_variance`
of the input with ``variance_kernel_size``, computed inside the filter on its own prepared guides (so the
pixels kept out by ``exclude`` give it no weight either); with moments the native kernel runs it only
around the pixels whose history is too short (per row, from the first such block to the last). Choosing
inside the filter saves the caller the frame-sized temporaries of the variance, the division and the
selection.

The luminance term depends on ``var(p)``, so ``w`` is not symmetric in ``(p, q)``; its parts that are
(depth, normal, spatial weight, ``|l(q) - l(p)|``) are computed once per pair of offsets ``+o``, ``-o``
(shifted accumulation in row tiles, like the seed's fused path), and each tap adds one exp.

Hard cases: the policy of :mod:`torch_ssgi.bilateral` holds in every pass (its helpers are reused):
zero-length normals take and give no weight, a pixel without geometry keeps its own value, non-finite
radiance never spreads and is healed from its neighbours, a weight sum that underflows falls back to the
centre value, float16/bfloat16 are accumulated (and carried between passes) in float32. The luminance
term is 1 at the centre (``l(q) = l(p)``), so a pixel with geometry and a finite value always keeps at
least its own weight. Zero variance (a flat, noise-free region) makes the denominator ``LUMINANCE_EPS``:
neighbours with the same luminance keep full weight, any other luminance takes ~none, so a flat
noise-free image passes through unchanged.

Strategies (``strategy=``, :data:`torch_ssgi.atrous_strategy.ATROUS_STRATEGIES`; they agree within float32
rounding, cross-checked in tests on every hard case): ``"fused"``, the torch path below (row tiles, shifted
accumulation, differentiable; where no graph is recorded it runs in place and in inference mode, and still
returns ordinary tensors);
``"native"``, the C++ kernel ``native/atrous.cpp`` (CPU; float16/bfloat16/float32 with float32 accumulation,
``C <= 4``, ``sigma_normal`` 0 or a power of two up to 1024, up to 12 passes; other calls raise a
``ValueError`` naming the argument): the variance estimate and every pass in one call, rows streaming
through a chain of rings (no pass writes a frame; per thread ``O(2^passes * k * W)`` floats), each symmetric
pair of taps' depth, normal and luminance differences computed once; gradients flow through the torch path.
``"auto"`` (default) takes ``"native"`` for CPU calls that need no gradient when the kernel supports them and
builds (the first call of a process with an empty cache compiles it, a few seconds, cached), else
``"fused"`` (see :mod:`torch_ssgi.strategy`). Timings: ``benchmarks/results/atrous_cpu.md``.

Parameters (the quality preset's choice is in :data:`torch_ssgi.pipeline.PRESETS`: 4 passes of 3x3):
``passes`` (default 2: steps 1, 2), ``kernel_size`` (5), the seed's sigmas, ``sigma_luminance`` (4.0, SVGF's
value: ``|dl|`` of 4 standard deviations costs a factor ``e``), ``variance_kernel_size`` (3: the window of
the spatial estimate when no variance is given).
"""

from __future__ import annotations

import functools
import inspect
import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ._checks import check_choice, check_non_negative, check_odd_size, check_positive
from ._finite import finite_weight, known_finite
from .atrous_prefilter import _guide_of, _sum121, depth_scales, luminance_guide, prefilter_variance
from .atrous_strategy import ATROUS_STRATEGIES, NATIVE, atrous_path, core_native
from .atrous_taps import symmetric_taps_, taps_out_of_place
from .atrous_variance import check_variance_inputs, given_variance
from .bilateral import (
    _dot3,
    _needs_grad,
    _normal_term,
    _padded_rows,
    _prepare_guides,
    _prepare_radiance,
    _selection,
    accumulation_dtype,
    check_blur_inputs,
    check_blur_params,
    gaussian_weights,
)
from .emitters import check_mask
from .strategy import AUTO
from .variance import MIN_TEMPORAL_FRAMES, luminance, moments_variance

__all__ = [
    "ATROUS_STRATEGIES",
    "ATrousFilter",
    "LUMINANCE_EPS",
    "atrous_filter",
    "depth_scales",
    "luminance_guide",
    "prefilter_variance",
]

#: Pixels per row tile of a pass: four times the seed blur's tiles. A pass runs ~20 small ops per tap, and
#: at 2 threads their per-op overhead outweighs the cache misses of larger tiles (at 1920x1080: 256k-pixel
#: tiles 4% faster than 128k, 2% faster than 512k).
ATROUS_TILE_PIXELS = 1 << 18
#: Added to ``sigma_luminance * std`` so that zero variance never divides by zero.
LUMINANCE_EPS = 1e-6


def _check_params(
    passes,
    kernel_size,
    sigma_spatial,
    sigma_depth,
    sigma_normal,
    sigma_luminance,
    vks,
    depth_step_power=0.0,
    prefilter_luminance=False,
) -> tuple[float, bool]:
    """Raises ``ValueError`` naming the bad argument; returns ``(depth_step_power, prefilter_luminance)``
    as a float and a bool."""
    if isinstance(passes, bool) or not isinstance(passes, int) or passes < 1:
        raise ValueError(f"passes: expected an int >= 1, got {passes!r}")
    check_blur_params(kernel_size, sigma_spatial, sigma_depth, sigma_normal)
    if sigma_luminance is not None:
        check_positive("sigma_luminance", sigma_luminance)
    check_odd_size("variance_kernel_size", vks)
    power = check_non_negative("depth_step_power", depth_step_power)
    if not isinstance(prefilter_luminance, bool):
        raise ValueError(f"prefilter_luminance: expected a bool, got {prefilter_luminance!r}")
    if prefilter_luminance and sigma_luminance is None:
        raise ValueError("prefilter_luminance: True needs the luminance term, got sigma_luminance=None")
    return power, prefilter_luminance


def _pass(
    x,
    guides,
    var,
    step,
    spatial,
    kernel_size,
    sigma_normal,
    sigma_luminance,
    propagate=True,
    pairs=None,
    finite=False,
    depth_scale=1.0,
    guide=None,
    pad_in=0,
    pad_out=0,
    into=None,
):
    """One a-trous pass in the accumulation dtype. Returns ``(out, var_out)`` (``var_out`` None if unused,
    or when ``propagate`` is False: the last pass's variance is only needed with ``return_variance``).

    ``guides`` is ``(d, n, geom, P, self_n)``: :func:`_prepare_guides` of the whole frame (``geom`` as
    0/1 floats) replicate-padded by ``P`` pixels, prepared and padded once for all passes, and the
    unpadded centre-tap normal term (or None). Replicate padding commutes with that per-pixel
    preparation, and the centre ``R <= P`` border of a ``P`` replicate padding is the ``R`` replicate
    padding, so each tile is a view.

    ``pairs``: ``{tile row: {offset: seed pair weight}}`` shared by the variance pass and pass 0 when they
    run on the same grid (see :func:`torch_ssgi.atrous_taps.symmetric_taps_`). ``finite``: ``x`` is known
    to be finite
    everywhere (the output of an earlier pass, checked), so its tiles skip the non-finite sanitising and
    the gate is ``geom`` itself. ``depth_scale``: the factor of the pass's depth differences
    (:func:`depth_scales`). ``guide``: the luminance the luminance term compares, padded like the guides
    (:func:`luminance_guide` of the frame), or None for the luminance of ``x``.

    ``pad_in``: ``x`` and ``var`` are stored replicate-padded by that many pixels per side (>= the pass's
    reach, see :func:`_padded_frame`), so their tiles are views; 0: plain frames. ``pad_out``: the
    outputs are returned padded so (only without a graph; the next pass's reach), else plain. ``into``:
    ``(out, var)`` frames to write the plain outputs into (without a graph; ``var`` may be None).
    """
    depth, normal, geom_full, P, self_n = guides
    B, C = x.shape[:2]
    H, W = x.shape[2] - 2 * pad_in, x.shape[3] - 2 * pad_in
    acc = accumulation_dtype(x.dtype)
    k, r = kernel_size, kernel_size // 2
    R = r * step
    rows_per_tile = max(1, ATROUS_TILE_PIXELS // (W * B))
    use_lum = sigma_luminance is not None
    var_in, var = var, (var if propagate else None)  # var_in feeds the luminance term
    # In place, with shared pair work, when no graph is recorded (about 1.5x faster on CPU).
    inplace = not (
        torch.is_grad_enabled()
        and any(t.requires_grad for t in (x, depth, normal, geom_full, var_in) if t is not None)
    )
    if use_lum:
        if inplace:
            # sqrt(sum / 16) * sigma = sqrt(sum) * (sigma / 4), both exact scalings by powers of two; a
            # padded variance is summed in place of a padded copy.
            g = _sum121(var_in, pad_in)  # >= 0: var is sanitised in _core, the blur's weights are > 0
            inv_scale = g.sqrt_().mul_(0.25 * sigma_luminance).add_(LUMINANCE_EPS).reciprocal_()
        else:  # sqrt's derivative is infinite at 0: select 0 there
            g = prefilter_variance(_interior(var_in, pad_in))
            std = torch.where(g > 0, g.clamp_min(torch.finfo(g.dtype).tiny).sqrt(), 0.0)
            inv_scale = torch.reciprocal(sigma_luminance * std + LUMINANCE_EPS)
    taps = symmetric_taps_ if inplace else taps_out_of_place
    pad_out = pad_out if inplace else 0
    Hp, Wp = H + 2 * pad_out, W + 2 * pad_out
    if into is not None and inplace and not pad_out:
        out_p, var_out_p = into[0], (into[1] if var is not None else None)
    else:
        out_p = x.new_empty((B, C, Hp, Wp), dtype=acc)
        var_out_p = var.new_empty((B, 1, Hp, Wp), dtype=acc) if var is not None else None
    out = _interior(out_p, pad_out)
    var_out = _interior(var_out_p, pad_out) if var is not None else None
    for y0 in range(0, H, rows_per_tile):
        y1 = min(H, y0 + rows_per_tile)
        h = y1 - y0
        d, n, geom = (t[:, :, P + y0 - R : P + y1 + R, P - R : P + W + R] for t in (depth, normal, geom_full))
        xt = _rows(x, pad_in, y0, y1, R, acc)
        xa, x0 = _prepared_tile_(xt, geom, finite) if inplace else _prepare_radiance(xt, geom, finite=finite)
        centre = (slice(None), slice(None), slice(R, R + h), slice(R, R + W))
        if guide is not None:
            lum = guide[:, :, P + y0 - R : P + y1 + R, P - R : P + W + R]
        else:
            lum = luminance(x0) if use_lum else None
        inv = inv_scale[:, :, y0:y1] if use_lum else None
        va = _rows(var, pad_in, y0, y1, R, acc) * xa[:, C : C + 1] if var is not None else None
        tile_pairs = None
        if pairs is not None:
            tile_pairs = pairs.setdefault(y0, {}) if not use_lum else pairs.pop(y0, None)
        sn = self_n[:, :, y0:y1] if self_n is not None else None
        total, vacc = taps(
            xa, d, n, lum, inv, va, spatial, k, step, sigma_normal, h, W, sn, tile_pairs, depth_scale
        )
        # bilateral._finish, with its selection shared by the variance.
        ok, den = _selection(total[:, C:], geom_full[:, :, P + y0 : P + y1, P : P + W])
        if inplace:  # lerp(out=) straight into the frame, no copy
            torch.lerp(x0[centre], total[:, :C].div_(den), ok, out=out[:, :, y0:y1])
        else:
            out[:, :, y0:y1] = torch.lerp(x0[centre], total[:, :C] / den, ok)
        if var is not None:
            # Two divisions, not one by den^2: den^2 underflows to 0 for den < 1e-19 (a non-finite pixel
            # among distant neighbours), which gave 0/0. vacc / den <= max(var) * den, so both are finite.
            var_rows = _rows(var, pad_in, y0, y1, 0, acc)
            if inplace:
                torch.lerp(var_rows, vacc.div_(den).div_(den), ok, out=var_out[:, :, y0:y1])
            else:
                var_out[:, :, y0:y1] = torch.lerp(var_rows, vacc / den / den, ok)
    if pad_out:
        _replicate_border_(out_p, pad_out)
        if var_out_p is not None:
            _replicate_border_(var_out_p, pad_out)
        return out_p, var_out_p
    return out, var_out


def _interior(t: Tensor, pad: int) -> Tensor:
    """The frame inside a ``pad``-pixel border of ``t`` ``(B, C, H + 2 pad, W + 2 pad)`` (a view)."""
    return t[:, :, pad : t.shape[2] - pad, pad : t.shape[3] - pad] if pad else t


def _rows(t: Tensor, pad: int, y0: int, y1: int, r: int, dtype: torch.dtype) -> Tensor:
    """:func:`torch_ssgi.bilateral._padded_rows` of the frame that ``t`` stores replicate-padded by ``pad``
    pixels per side (``pad >= r``: a view, no copy; the ``r`` rows of the ``pad`` border are the ``r``
    replicate padding); ``pad`` 0: of the plain frame ``t``."""
    if not pad:
        return _padded_rows(t, y0, y1, r, dtype)
    return t[:, :, pad + y0 - r : pad + y1 + r, pad - r : t.shape[3] - pad + r].to(dtype)


def _replicate_border_(t: Tensor, pad: int) -> None:
    """Fills the ``pad``-pixel border of ``t`` from its interior, as ``F.pad(mode="replicate")`` would:
    the edge rows up and down, then the edge columns (corners included) left and right."""
    H, W = t.shape[2] - 2 * pad, t.shape[3] - 2 * pad
    cols = slice(pad, pad + W)
    t[:, :, :pad, cols] = t[:, :, pad : pad + 1, cols]
    t[:, :, pad + H :, cols] = t[:, :, pad + H - 1 : pad + H, cols]
    t[:, :, :, :pad] = t[:, :, :, pad : pad + 1]
    t[:, :, :, pad + W :] = t[:, :, :, pad + W - 1 : pad + W]


def _prepared_tile_(tile: Tensor, geom: Tensor, finite: bool) -> tuple[Tensor, Tensor]:
    """:func:`torch_ssgi.bilateral._prepare_radiance` of a tile (``geom`` as 0/1 floats) without a graph:
    the same ``(xa, x0)``, the products written into ``xa`` (no concatenated copy)."""
    B, C, h, w = tile.shape
    xa = tile.new_empty((B, C + 1, h, w))
    if finite:
        x0, gate = tile, geom
    else:
        ok = finite_weight(tile)
        # as _prepare_radiance: x * ok zeroes the finite channels of a non-finite pixel, nan_to_num the rest
        x0 = torch.nan_to_num(tile * ok, nan=0.0, posinf=0.0, neginf=0.0)
        gate = ok.mul_(geom)
    torch.mul(x0, gate, out=xa[:, :C])
    xa[:, C:].copy_(gate)
    return xa, x0


def _inference_mode_without_graph(filter_passes):
    """:func:`_core` from the passes function: where no graph is recorded, the passes run in inference mode
    (no autograd bookkeeping for their ~10^4 ops and views), the last one writing into frames allocated
    outside it (``into=``), so that the caller gets ordinary tensors (an inference tensor could not take
    part in a graph later). Elsewhere (a graph, the caller's own inference mode, ``torch.compile``) the
    passes run as they are. Either way the output is returned in the radiance's dtype."""
    signature = inspect.signature(filter_passes)
    tensor_names = ("radiance", "depth", "normal", "variance", "moments", "history")

    @functools.wraps(filter_passes)
    def core(*args, **kwargs):
        if torch.compiler.is_compiling() or torch.is_inference_mode_enabled():
            x, var = filter_passes(*args, **kwargs)
            return x.to(args[0].dtype), var
        given = signature.bind(*args, **kwargs)
        given.apply_defaults()
        a = given.arguments
        radiance = a["radiance"]
        if _needs_grad(*(a[k] for k in tensor_names if a[k] is not None)):
            x, var = filter_passes(*args, **kwargs)
            return x, var
        acc = accumulation_dtype(radiance.dtype)
        B, C, H, W = radiance.shape
        out = torch.empty((B, C, H, W), dtype=acc, device=radiance.device)
        keep_var = a["return_variance"] and a["sigma_luminance"] is not None
        var_out = torch.empty((B, 1, H, W), dtype=acc, device=radiance.device) if keep_var else None
        with torch.inference_mode():
            filter_passes(*args, **kwargs, into=(out, var_out))
        return out.to(radiance.dtype), var_out

    return core


@_inference_mode_without_graph
def _core(
    radiance,
    depth,
    normal,
    variance,
    moments,
    history,
    max_frames,
    passes,
    kernel_size,
    sigma_spatial,
    sigma_depth,
    sigma_normal,
    sigma_luminance,
    variance_kernel_size,
    return_variance=True,
    exclude=None,
    depth_step_power=0.0,
    prefilter_luminance=False,
    into=None,
):
    """The filter's passes: ``(out, var)``, ``out`` in the accumulation dtype (the decorator returns it in
    the radiance's). ``into``: ``(out, var)`` frames the last pass writes (``var`` None where no variance
    is returned) instead of allocating its own."""
    acc = accumulation_dtype(radiance.dtype)
    spatial = gaussian_weights(kernel_size, sigma_spatial)
    d, n, geom = _prepare_guides(depth.to(acc), normal.to(acc), sigma_depth)
    if exclude is not None:  # excluded pixels join the "no geometry" ones: kept, and give no weight
        geom = geom & ~exclude
    P = max((kernel_size // 2) << (passes - 1), variance_kernel_size // 2)  # the widest reach
    self_n = _normal_term(_dot3(n, n), sigma_normal) if sigma_normal > 0 else None
    guides = (*(F.pad(t, (P, P, P, P), mode="replicate") for t in (d, n, geom.to(acc))), P, self_n)
    var = estimate = None
    if sigma_luminance is not None:
        var = given_variance(variance, moments, history, max_frames, acc)
        if moments is not None:  # a history too short to trust (NaN too) takes the spatial estimate
            estimate = ~(history >= MIN_TEMPORAL_FRAMES)
    # The spatial estimate where no variance is given or the moments' history is too short.
    own = sigma_luminance is not None and (var is None or estimate is not None)
    # The variance pass and pass 0 share their pair weights when they run on the same grid.
    vks = variance_kernel_size
    pairs = None
    if own and vks == kernel_size:
        pairs = {} if not _needs_grad(radiance, depth, normal) else None
    # A finite input (the common case, one sum to know) needs no sanitising: the same values, cheaper.
    finite = known_finite(radiance)
    prefilter = prefilter_luminance and sigma_luminance is not None
    # The luminance of the input, for the variance's moments and the guide (computed once).
    lum = luminance(radiance.to(acc)) if own or prefilter else None
    if own:
        # spatial_variance on the guides prepared above: its moments blur is the seed's bilateral
        # blur, i.e. a pass without the luminance term (a third cheaper than preparing them again).
        m = torch.cat([lum, lum * lum], dim=1)  # luminance_moments(radiance)
        blurred, _ = _pass(
            m,
            guides,
            None,
            1,
            gaussian_weights(vks, sigma_spatial),
            vks,
            sigma_normal,
            None,
            pairs=pairs,
            finite=finite and known_finite(m),  # l^2 may overflow
        )
        own_var = moments_variance(blurred).to(acc)
        var = own_var if var is None else torch.where(estimate, own_var, var)
    guide = None
    if prefilter:
        guide = F.pad(_guide_of(radiance.to(acc), geom, finite, lum), (P, P, P, P), mode="replicate")
    scales = depth_scales(passes, depth_step_power)
    x = radiance
    pad = 0  # x and var are stored padded by this (the previous pass's pad_out)
    for i in range(passes):
        propagate = return_variance or i + 1 < passes
        # Each pass's outputs come padded by the next pass's reach (without a graph), so its tiles are
        # views of them instead of padded copies.
        pad_out = (kernel_size // 2) << (i + 1) if i + 1 < passes else 0
        x, var = _pass(
            x,
            guides,
            var,
            1 << i,
            spatial,
            kernel_size,
            sigma_normal,
            sigma_luminance,
            propagate,
            pairs if i == 0 else None,
            finite,
            scales[i],
            guide if i == 0 else None,
            pad_in=pad,
            pad_out=pad_out,
            into=into if i + 1 == passes else None,
        )
        pad = pad_out if x.shape[2] != radiance.shape[2] else 0
        # A pass's output is finite unless a weighted sum overflowed (|x| > ~1e37): one sum says which
        # (any inf or NaN makes it non-finite), and the next pass skips the sanitising. Not on other
        # devices, where the check would be a sync and the sanitising is cheap; nor where a graph is recorded
        # (a data-dependent branch that traced backward graphs cannot take; skipping it only saves time).
        finite = i + 1 < passes and x.device.type == "cpu" and not x.requires_grad
        finite = finite and bool(torch.isfinite(_interior(x, pad).sum()))
    return x, var


def atrous_filter(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    variance: Tensor | None = None,
    *,
    moments: Tensor | None = None,
    history_length: Tensor | None = None,
    max_frames: float = math.inf,
    passes: int = 2,
    kernel_size: int = 5,
    sigma_spatial: float = 2.0,
    sigma_depth: float = 0.1,
    sigma_normal: float = 16.0,
    sigma_luminance: float | None = 4.0,
    variance_kernel_size: int = 3,
    depth_step_power: float = 0.0,
    prefilter_luminance: bool = False,
    return_variance: bool = False,
    exclude: Tensor | None = None,
    strategy: str = AUTO,
) -> Tensor | tuple[Tensor, Tensor | None]:
    """Variance-guided edge-aware a-trous filter (see the module docstring for the formula and policy).

    Args:
        radiance: noisy SSGI ``(B, C, H, W)``, any ``C >= 1``, float16/bfloat16/float32/float64.
        depth: linear view depth ``(B, 1, H, W)``, same dtype and device.
        normal: normals ``(B, 3, H, W)`` (normalised internally), same dtype and device.
        variance: the luminance variance of ``radiance`` ``(B, 1, H, W)`` (any float dtype, same device;
            non-finite or negative values count as 0); default: the spatial estimate
            :func:`torch_ssgi.variance.spatial_variance` with ``variance_kernel_size``, computed on the
            filter's own prepared guides (equal to it to float rounding, and cheaper than passing it in).
        moments: instead of ``variance``, temporal luminance moments ``(m1, m2)`` ``(B, 2, H, W)`` of the
            samples that ``radiance``'s pixels average (any float dtype, same device), with
            ``history_length``: the filter takes their variance where the history is long enough and its
            spatial estimate elsewhere (see the module docstring).
        history_length: the frames each pixel's moments hold ``(B, 1, H, W)`` (any float dtype, same
            device; NaN counts as too short); only with ``moments``.
        max_frames: the most frames a pixel's mean holds, >= 1 (default ``inf``: ``history_length``
            itself): an exponential average of blend ``b`` holds ``(2 - b) / b`` in its steady state;
            ``1`` takes the moments' variance undivided.
        passes: number of passes, >= 1 (steps 1, 2, 4, ...).
        kernel_size: odd taps per axis of each pass, >= 1.
        sigma_spatial: Gaussian of the tap offset (in taps, not pixels), > 0.
        sigma_depth: depth scale, > 0.
        sigma_normal: normal exponent, >= 0.
        sigma_luminance: luminance scale in standard deviations, > 0; None switches the term off.
        variance_kernel_size: odd window of the default spatial variance estimate.
        depth_step_power: ``p >= 0``: pass ``i`` divides its depth differences by ``sigma_depth * step^p``
            (the tolerance grows with the tap distance, as SVGF's depth term does); 0 (default): every pass
            uses ``sigma_depth``. The spatial variance estimate keeps ``sigma_depth``.
        prefilter_luminance: pass 0's luminance term compares :func:`luminance_guide` (the gated 3x3
            ``[1, 2, 1]^2`` blur of the luminance) instead of the luminance itself, at the centre and every
            tap; later passes compare their input's luminance. Needs ``sigma_luminance``.
        return_variance: also return the variance of the output (propagated through the passes).
        exclude: optional bool mask ``(B, 1, H, W)``, same device: True marks pixels kept out of the
            filter (e.g. directly visible emitters, :func:`torch_ssgi.emitters.find_emitters`). They are
            treated as pixels without geometry: each keeps its own value (and variance) and gives no
            weight to its neighbours, so an emitter's light never spreads onto the surfaces around it.
        strategy: ``"auto"`` (default), ``"fused"`` or ``"native"``, see :data:`ATROUS_STRATEGIES`.
            ``"native"`` (CPU, float16/bfloat16/float32, ``C <= 4``, ``sigma_normal`` 0 or a power of two
            up to 1024) runs the whole filter in one C++ call (rows streaming through rings, each
            symmetric pair of taps computed once); it raises ``ValueError`` naming the argument it does
            not support, where ``"auto"`` takes the torch path. Gradients flow through the torch path.

    Returns:
        The filtered radiance ``(B, C, H, W)`` in the dtype of ``radiance``; with ``return_variance``, the
        pair ``(filtered, variance)`` where ``variance`` is ``(B, 1, H, W)`` float32 (float64 for float64
        input), or None when ``sigma_luminance`` is None.

    Example:
        >>> import torch
        >>> x = torch.rand(1, 3, 32, 48)
        >>> d = torch.ones(1, 1, 32, 48)
        >>> n = torch.zeros(1, 3, 32, 48); n[:, 2] = 1
        >>> atrous_filter(x, d, n).shape
        torch.Size([1, 3, 32, 48])
        >>> out, var = atrous_filter(x, d, n, passes=3, return_variance=True)
        >>> var.shape
        torch.Size([1, 1, 32, 48])
        >>> m = torch.stack([x.mean(1), x.square().mean(1)], dim=1)  # e.g. temporal moments
        >>> h = torch.full((1, 1, 32, 48), 6.0); h[..., :8, :] = 1  # the top rows: too short a history
        >>> atrous_filter(x, d, n, moments=m, history_length=h, max_frames=19.0).shape
        torch.Size([1, 3, 32, 48])
    """
    check_blur_inputs(radiance, depth, normal)
    power, prefilter = _check_params(
        passes,
        kernel_size,
        sigma_spatial,
        sigma_depth,
        sigma_normal,
        sigma_luminance,
        variance_kernel_size,
        depth_step_power,
        prefilter_luminance,
    )
    check_variance_inputs(radiance, variance, moments, history_length, max_frames)
    if exclude is not None:
        check_mask("exclude", exclude, radiance)
    tensors = (variance, moments, history_length)
    path = atrous_path(strategy, radiance, depth, normal, tensors, passes, sigma_normal)
    out, var = (core_native if path == NATIVE else _core)(
        radiance,
        depth,
        normal,
        variance,
        moments,
        history_length,
        float(max_frames),
        passes,
        kernel_size,
        float(sigma_spatial),
        float(sigma_depth),
        float(sigma_normal),
        None if sigma_luminance is None else float(sigma_luminance),
        variance_kernel_size,
        return_variance,
        exclude,
        power,
        prefilter,
    )
    return (out, var) if return_variance else out


class ATrousFilter(nn.Module):
    """Module form of :func:`atrous_filter`: holds the passes, the window and the sigmas.

    Args:
        passes: number of passes (default 2: steps 1, 2).
        kernel_size: odd taps per axis (default 5).
        sigma_spatial, sigma_depth, sigma_normal: the seed's weight (defaults 2.0, 0.1, 16.0).
        sigma_luminance: luminance scale in standard deviations (default 4.0; None: off).
        variance_kernel_size: window of the default spatial variance estimate (default 3).
        depth_step_power: the depth tolerance's growth with the step (default 0: none).
        prefilter_luminance: pass 0 compares the luminance guide (default False).
        strategy: ``"auto"`` (default), ``"fused"`` or ``"native"`` (see :func:`atrous_filter`).

    Attributes:
        last_path: the strategy the last call ran (``"auto"`` resolved), None before the first call.

    Shape:
        - radiance ``(B, C, H, W)``, depth ``(B, 1, H, W)``, normal ``(B, 3, H, W)``, optional variance
          ``(B, 1, H, W)``, optional ``exclude`` bool mask ``(B, 1, H, W)`` (keyword); instead of the
          variance, optional ``moments`` ``(B, 2, H, W)`` with ``history_length`` ``(B, 1, H, W)`` and
          ``max_frames`` (keywords, see :func:`atrous_filter`)
        - output ``(B, C, H, W)``, dtype of radiance

    Example:
        >>> import torch
        >>> f = ATrousFilter(passes=3)
        >>> x, d = torch.rand(2, 3, 17, 33), torch.rand(2, 1, 17, 33)
        >>> n = torch.nn.functional.normalize(torch.randn(2, 3, 17, 33), dim=1)
        >>> f(x, d, n).shape
        torch.Size([2, 3, 17, 33])
    """

    def __init__(
        self,
        passes: int = 2,
        kernel_size: int = 5,
        sigma_spatial: float = 2.0,
        sigma_depth: float = 0.1,
        sigma_normal: float = 16.0,
        sigma_luminance: float | None = 4.0,
        variance_kernel_size: int = 3,
        *,
        depth_step_power: float = 0.0,
        prefilter_luminance: bool = False,
        strategy: str = AUTO,
    ) -> None:
        super().__init__()
        check_choice("strategy", strategy, ATROUS_STRATEGIES)
        self.depth_step_power, self.prefilter_luminance = _check_params(
            passes,
            kernel_size,
            sigma_spatial,
            sigma_depth,
            sigma_normal,
            sigma_luminance,
            variance_kernel_size,
            depth_step_power,
            prefilter_luminance,
        )
        self.passes = passes
        self.kernel_size = kernel_size
        self.sigma_spatial = float(sigma_spatial)
        self.sigma_depth = float(sigma_depth)
        self.sigma_normal = float(sigma_normal)
        self.sigma_luminance = None if sigma_luminance is None else float(sigma_luminance)
        self.variance_kernel_size = variance_kernel_size
        self.strategy = strategy
        self.last_path: str | None = None

    def forward(
        self,
        radiance: Tensor,
        depth: Tensor,
        normal: Tensor,
        variance: Tensor | None = None,
        *,
        exclude: Tensor | None = None,
        moments: Tensor | None = None,
        history_length: Tensor | None = None,
        max_frames: float = math.inf,
    ) -> Tensor:
        check_blur_inputs(radiance, depth, normal)
        self.last_path = atrous_path(
            self.strategy,
            radiance,
            depth,
            normal,
            (variance, moments, history_length),
            self.passes,
            self.sigma_normal,
        )
        return atrous_filter(
            radiance,
            depth,
            normal,
            variance,
            moments=moments,
            history_length=history_length,
            max_frames=max_frames,
            exclude=exclude,
            passes=self.passes,
            kernel_size=self.kernel_size,
            sigma_spatial=self.sigma_spatial,
            sigma_depth=self.sigma_depth,
            sigma_normal=self.sigma_normal,
            sigma_luminance=self.sigma_luminance,
            variance_kernel_size=self.variance_kernel_size,
            depth_step_power=self.depth_step_power,
            prefilter_luminance=self.prefilter_luminance,
            strategy=self.last_path,
        )

    def extra_repr(self) -> str:
        return (
            f"passes={self.passes}, kernel_size={self.kernel_size}, sigma_spatial={self.sigma_spatial}, "
            f"sigma_depth={self.sigma_depth}, sigma_normal={self.sigma_normal}, "
            f"sigma_luminance={self.sigma_luminance}, variance_kernel_size={self.variance_kernel_size}, "
            f"depth_step_power={self.depth_step_power}, prefilter_luminance={self.prefilter_luminance}, "
            f"strategy={self.strategy!r}"
        )
