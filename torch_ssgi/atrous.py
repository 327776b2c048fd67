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
accumulation, differentiable);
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

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ._checks import check_choice, check_image, check_odd_size, check_positive, check_same_layout
from .atrous_strategy import ATROUS_STRATEGIES, NATIVE, atrous_path, core_native
from .bilateral import (
    _dot3,
    _needs_grad,
    _normal_term,
    _normal_term_,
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
from .variance import MIN_TEMPORAL_FRAMES, luminance, luminance_moments, moments_variance

__all__ = ["ATROUS_STRATEGIES", "ATrousFilter", "LUMINANCE_EPS", "atrous_filter", "prefilter_variance"]

#: Pixels per row tile of a pass: twice the seed blur's tiles. A pass runs ~20 small ops per tap, and at
#: 2 threads their per-op overhead outweighs the cache misses of larger tiles (measured 3.6x-4.0x vs
#: 4.2x the seed blur for 4 passes at 960x540 against 64k-pixel tiles).
ATROUS_TILE_PIXELS = 1 << 17
#: Added to ``sigma_luminance * std`` so that zero variance never divides by zero.
LUMINANCE_EPS = 1e-6


def prefilter_variance(var: Tensor) -> Tensor:
    """The 3x3 ``[1, 2, 1]^2 / 16`` blur of ``var`` ``(B, 1, H, W)`` with clamped coordinates.

    Example:
        >>> import torch
        >>> prefilter_variance(torch.ones(1, 1, 3, 4)).unique().tolist()
        [1.0]
    """
    H, W = var.shape[2], var.shape[3]
    p = F.pad(var, (1, 1, 1, 1), mode="replicate")
    # Separable, [1, 2, 1] along rows then columns, / 16 at the end: 5 passes instead of the 17 of nine
    # weighted taps (the WGSL twin sums the nine taps; the two agree to float32 rounding).
    rows = (p[..., :W] + p[..., 2:]).add_(p[..., 1 : W + 1], alpha=2.0)
    return (rows[:, :, :H] + rows[:, :, 2:]).add_(rows[:, :, 1 : H + 1], alpha=2.0).mul_(1.0 / 16.0)


def _check_params(passes, kernel_size, sigma_spatial, sigma_depth, sigma_normal, sigma_luminance, vks):
    if isinstance(passes, bool) or not isinstance(passes, int) or passes < 1:
        raise ValueError(f"passes: expected an int >= 1, got {passes!r}")
    check_blur_params(kernel_size, sigma_spatial, sigma_depth, sigma_normal)
    if sigma_luminance is not None:
        check_positive("sigma_luminance", sigma_luminance)
    check_odd_size("variance_kernel_size", vks)


def _check_variance_inputs(radiance, variance, moments, history_length, max_frames) -> None:
    if variance is not None:
        check_image("variance", variance, channels=1)
        check_same_layout("variance", variance, "radiance", radiance, channels=1, same_dtype=False)
    if moments is not None:
        if variance is not None:
            raise ValueError("moments: give either variance or moments (with history_length), not both")
        check_image("moments", moments, channels=2)
        check_same_layout("moments", moments, "radiance", radiance, channels=2, same_dtype=False)
        if history_length is None:
            raise ValueError("moments: needs history_length, the frames each pixel's moments hold")
    if history_length is not None:
        if moments is None:
            raise ValueError("history_length: only used with moments, got no moments")
        check_image("history_length", history_length, channels=1)
        check_same_layout(
            "history_length", history_length, "radiance", radiance, channels=1, same_dtype=False
        )
    if isinstance(max_frames, bool) or not isinstance(max_frames, (int, float)) or not max_frames >= 1:
        raise ValueError(f"max_frames: expected a number >= 1 (inf allowed), got {max_frames!r}")


def _taps(xa, d, n, lum, inv, va, spatial, k, step, sigma_normal, h, W, self_n=None, pairs=None):
    """Sum over the taps of ``w * xa(q)`` (and of ``w^2 * va(q)`` when ``va`` is given), one tap at a time,
    out of place (the autograd path). Inputs padded by ``R = r * step``; ``lum``/``inv`` None: no
    luminance term. Returns ``(total, vacc)``. ``self_n`` and ``pairs`` (see :func:`_symmetric_taps_`)
    are ignored: this path recomputes every weight from the guides, so gradients reach them."""
    R = (k // 2) * step
    centre = (slice(None), slice(None), slice(R, R + h), slice(R, R + W))
    dc, nc = d[centre], n[centre]
    lc = lum[centre] if lum is not None else None
    total, vacc = 0.0, 0.0 if va is not None else None
    for dy in range(k):
        ys = slice(dy * step, dy * step + h)
        for dx in range(k):
            xs = slice(dx * step, dx * step + W)
            logw = -(d[:, :, ys, xs] - dc).abs()
            if lum is not None:
                logw = logw - (lum[:, :, ys, xs] - lc).abs() * inv
            w = torch.exp(logw) * spatial[dy * k + dx]
            if sigma_normal > 0:
                w = w * _normal_term((n[:, :, ys, xs] * nc).sum(dim=1, keepdim=True), sigma_normal)
            total = total + xa[:, :, ys, xs] * w
            if va is not None:
                vacc = vacc + va[:, :, ys, xs] * (w * w)
    return total, vacc


def _symmetric_taps_(xa, d, n, lum, inv, va, spatial, k, step, sigma_normal, h, W, self_n, pairs):
    """:func:`_taps` without autograd, in place, sharing the symmetric part of each pair's weight.

    For the offsets ``+o`` and ``-o`` the depth difference, the normal term, the spatial weight and
    ``|l(q) - l(p)|`` are the same pair quantity ``g_o(u)`` of ``(u, u + o)`` on the padded grid, read at
    ``u = p`` and ``u = p - o`` (as in :func:`torch_ssgi.bilateral._symmetric_accumulate`): only the
    luminance scale ``inv(p)`` differs, so each tap costs one exp and the pair work is done once.

    ``self_n``: the centre tap's weight (its depth and luminance differences are exactly 0, so it is the
    normal term of ``n(p)`` with itself, the same in every pass), or None for 1. ``pairs``: a dict that
    carries the seed's pair weights ``exp(-|dd|) * normal * spatial`` of this tile from a pass without
    the luminance term (which fills it) to a pass with it on the same grid (which reuses them), or None.
    """
    r = k // 2
    R = r * step
    centre = (slice(None), slice(None), slice(R, R + h), slice(R, R + W))
    if self_n is None:
        total = xa[centre].clone()
        vacc = va[centre].clone() if va is not None else None
    else:
        total = xa[centre] * self_n
        vacc = va[centre] * self_n.square() if va is not None else None
    neg_inv = inv.neg() if inv is not None else None
    for oy in range(0, r + 1):
        for ox in range(-r, r + 1):
            if oy == 0 and ox <= 0:
                continue
            sy, sx = oy * step, ox * step
            # The pair grid: u and u + o for every centre p and every p - o of the tile.
            r0, r1 = R - sy, R + h
            c0, c1 = R - max(sx, 0), R + W + max(-sx, 0)
            a = (slice(None), slice(None), slice(r0, r1), slice(c0, c1))
            b = (slice(None), slice(None), slice(r0 + sy, r1 + sy), slice(c0 + sx, c1 + sx))
            seed_w = pairs.get((oy, ox)) if pairs is not None and lum is not None else None
            if seed_w is None:
                neg_dd = torch.sub(d[b], d[a]).abs_().neg_()
                s = spatial[(oy + r) * k + (ox + r)]  # same for +o and -o
                if sigma_normal > 0:
                    g = _normal_term_(_dot3(n[a], n[b]), sigma_normal).mul_(s)
                else:
                    g = torch.full_like(neg_dd, s)
                if lum is None:  # the whole weight is symmetric: one exp per pair
                    seed_w = neg_dd.exp_().mul_(g)
                    if pairs is not None:
                        pairs[(oy, ox)] = seed_w
            dl = torch.sub(lum[b], lum[a]).abs_() if lum is not None else None
            fwd = (slice(None), slice(None), slice(sy, sy + h), slice(max(sx, 0), max(sx, 0) + W))
            bwd = (slice(None), slice(None), slice(0, h), slice(max(-sx, 0), max(-sx, 0) + W))
            for grid, q in ((fwd, (R + sy, R + sx)), (bwd, (R - sy, R - sx))):
                qs = (slice(None), slice(None), slice(q[0], q[0] + h), slice(q[1], q[1] + W))
                if dl is None:
                    w = seed_w[grid]  # a view: squared out of place below
                elif seed_w is not None:
                    w = torch.mul(dl[grid], neg_inv).exp_().mul_(seed_w[grid])
                else:
                    w = torch.addcmul(neg_dd[grid], dl[grid], neg_inv).exp_().mul_(g[grid])
                total.addcmul_(xa[qs], w)
                if va is not None:
                    vacc.addcmul_(va[qs], w.square() if dl is None else w.square_())
    return total, vacc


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
):
    """One a-trous pass in the accumulation dtype. Returns ``(out, var_out)`` (``var_out`` None if unused,
    or when ``propagate`` is False: the last pass's variance is only needed with ``return_variance``).

    ``guides`` is ``(d, n, geom, P, self_n)``: :func:`_prepare_guides` of the whole frame (``geom`` as
    0/1 floats) replicate-padded by ``P`` pixels, prepared and padded once for all passes, and the
    unpadded centre-tap normal term (or None). Replicate padding commutes with that per-pixel
    preparation, and the centre ``R <= P`` border of a ``P`` replicate padding is the ``R`` replicate
    padding, so each tile is a view.

    ``pairs``: ``{tile row: {offset: seed pair weight}}`` shared by the variance pass and pass 0 when they
    run on the same grid (see :func:`_symmetric_taps_`). ``finite``: ``x`` is known to be finite
    everywhere (the output of an earlier pass, checked), so its tiles skip the non-finite sanitising and
    the gate is ``geom`` itself.
    """
    depth, normal, geom_full, P, self_n = guides
    B, C, H, W = x.shape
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
        g = prefilter_variance(var_in)  # >= 0: var is sanitised in _core, the blur's weights are > 0
        if inplace:
            inv_scale = g.sqrt_().mul_(sigma_luminance).add_(LUMINANCE_EPS).reciprocal_()
        else:  # sqrt's derivative is infinite at 0: select 0 there
            std = torch.where(g > 0, g.clamp_min(torch.finfo(g.dtype).tiny).sqrt(), 0.0)
            inv_scale = torch.reciprocal(sigma_luminance * std + LUMINANCE_EPS)
    taps = _symmetric_taps_ if inplace else _taps
    out = x.new_empty((B, C, H, W), dtype=acc)
    var_out = var.new_empty((B, 1, H, W)) if var is not None else None
    for y0 in range(0, H, rows_per_tile):
        y1 = min(H, y0 + rows_per_tile)
        h = y1 - y0
        d, n, geom = (t[:, :, P + y0 - R : P + y1 + R, P - R : P + W + R] for t in (depth, normal, geom_full))
        xa, x0 = _prepare_radiance(_padded_rows(x, y0, y1, R, acc), geom, finite=finite)
        centre = (slice(None), slice(None), slice(R, R + h), slice(R, R + W))
        lum = luminance(x0) if use_lum else None
        inv = inv_scale[:, :, y0:y1] if use_lum else None
        va = _padded_rows(var, y0, y1, R, acc) * xa[:, C : C + 1] if var is not None else None
        tile_pairs = None
        if pairs is not None:
            tile_pairs = pairs.setdefault(y0, {}) if not use_lum else pairs.pop(y0, None)
        sn = self_n[:, :, y0:y1] if self_n is not None else None
        total, vacc = taps(xa, d, n, lum, inv, va, spatial, k, step, sigma_normal, h, W, sn, tile_pairs)
        # bilateral._finish, with its selection shared by the variance.
        ok, den = _selection(total[:, C:], geom_full[:, :, P + y0 : P + y1, P : P + W])
        if inplace:  # lerp(out=) straight into the frame, no copy
            torch.lerp(x0[centre], total[:, :C] / den, ok, out=out[:, :, y0:y1])
        else:
            out[:, :, y0:y1] = torch.lerp(x0[centre], total[:, :C] / den, ok)
        if var is not None:
            # Two divisions, not one by den^2: den^2 underflows to 0 for den < 1e-19 (a non-finite pixel
            # among distant neighbours), which gave 0/0. vacc / den <= max(var) * den, so both are finite.
            var_out[:, :, y0:y1] = torch.lerp(var[:, :, y0:y1].to(acc), vacc / den / den, ok)
    return out, var_out


def _given_variance(variance, moments, history, max_frames, acc):
    """The variance the caller gives, sanitised (non-finite or negative: 0), in ``acc``: ``variance``, or
    ``max(m2 - m1^2, 0) / min(max(history, 1), max_frames)`` of temporal ``moments``; None for neither."""
    if moments is not None:
        m1, m2 = moments[:, 0:1].to(acc), moments[:, 1:2].to(acc)
        var = (m2 - m1 * m1) / history.to(acc).clamp(1.0, max_frames)
    elif variance is not None:
        var = variance.to(acc)
    else:
        return None
    return torch.nan_to_num(var, nan=0.0, posinf=0.0, neginf=0.0).clamp_min_(0.0)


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
):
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
        var = _given_variance(variance, moments, history, max_frames, acc)
        if moments is not None:  # a history too short to trust (NaN too) takes the spatial estimate
            estimate = ~(history >= MIN_TEMPORAL_FRAMES)
    # The spatial estimate where no variance is given or the moments' history is too short.
    own = sigma_luminance is not None and (var is None or estimate is not None)
    # The variance pass and pass 0 share their pair weights when they run on the same grid.
    vks = variance_kernel_size
    pairs = None
    if own and vks == kernel_size:
        pairs = {} if not _needs_grad(radiance, depth, normal) else None
    if own:
        # spatial_variance on the guides prepared above: its moments blur is the seed's bilateral
        # blur, i.e. a pass without the luminance term (a third cheaper than preparing them again).
        blurred, _ = _pass(
            luminance_moments(radiance),
            guides,
            None,
            1,
            gaussian_weights(vks, sigma_spatial),
            vks,
            sigma_normal,
            None,
            pairs=pairs,
        )
        own_var = moments_variance(blurred).to(acc)
        var = own_var if var is None else torch.where(estimate, own_var, var)
    x = radiance
    finite = False
    for i in range(passes):
        propagate = return_variance or i + 1 < passes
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
        )
        # A pass's output is finite unless a weighted sum overflowed (|x| > ~1e37): one sum says which
        # (any inf or NaN makes it non-finite), and the next pass skips the sanitising. Not on other
        # devices, where the check would be a sync and the sanitising is cheap; nor where a graph is recorded
        # (a data-dependent branch that traced backward graphs cannot take; skipping it only saves time).
        finite = i + 1 < passes and x.device.type == "cpu" and not x.requires_grad
        finite = finite and bool(torch.isfinite(x.sum()))
    return x.to(radiance.dtype), var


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
            non-finite or negative values count as 0), e.g. temporal moments; default: the spatial
            estimate :func:`torch_ssgi.variance.spatial_variance` with ``variance_kernel_size``,
            computed on the filter's own prepared guides (equal to it to float rounding, and cheaper
            than passing it in).
        passes: number of passes, >= 1 (steps 1, 2, 4, ...).
        kernel_size: odd taps per axis of each pass, >= 1.
        sigma_spatial: Gaussian of the tap offset (in taps, not pixels), > 0.
        sigma_depth: depth scale, > 0.
        sigma_normal: normal exponent, >= 0.
        sigma_luminance: luminance scale in standard deviations, > 0; None switches the term off.
        variance_kernel_size: odd window of the default spatial variance estimate.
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
    """
    check_blur_inputs(radiance, depth, normal)
    _check_params(
        passes, kernel_size, sigma_spatial, sigma_depth, sigma_normal, sigma_luminance, variance_kernel_size
    )
    _check_variance_inputs(radiance, variance, moments, history_length, max_frames)
    if exclude is not None:
        check_mask("exclude", exclude, radiance)
    tensors = (variance, moments, history_length)
    path = atrous_path(strategy, radiance, depth, normal, tensors, passes, sigma_normal)
    if path == NATIVE and exclude is not None:  # the kernel's own rule: excluded = no geometry
        depth = depth.masked_fill(exclude, float("nan"))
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
        *(() if path == NATIVE else (exclude,)),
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
        strategy: ``"auto"`` (default), ``"fused"`` or ``"native"`` (see :func:`atrous_filter`).

    Attributes:
        last_path: the strategy the last call ran (``"auto"`` resolved), None before the first call.

    Shape:
        - radiance ``(B, C, H, W)``, depth ``(B, 1, H, W)``, normal ``(B, 3, H, W)``, optional variance
          ``(B, 1, H, W)``, optional ``exclude`` bool mask ``(B, 1, H, W)`` (keyword)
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
        strategy: str = AUTO,
    ) -> None:
        super().__init__()
        check_choice("strategy", strategy, ATROUS_STRATEGIES)
        _check_params(
            passes,
            kernel_size,
            sigma_spatial,
            sigma_depth,
            sigma_normal,
            sigma_luminance,
            variance_kernel_size,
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
            strategy=self.last_path,
        )

    def extra_repr(self) -> str:
        return (
            f"passes={self.passes}, kernel_size={self.kernel_size}, sigma_spatial={self.sigma_spatial}, "
            f"sigma_depth={self.sigma_depth}, sigma_normal={self.sigma_normal}, "
            f"sigma_luminance={self.sigma_luminance}, variance_kernel_size={self.variance_kernel_size}, "
            f"strategy={self.strategy!r}"
        )
