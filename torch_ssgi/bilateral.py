"""Edge-aware (cross) bilateral blur guided by G-buffer depth and normals: the seed's ``BilateralBlur``.

For pixel ``p`` and every ``q`` in the ``k x k`` window centred on ``p`` (coordinates clamped to the image, as
``textureLoad`` with clamped coordinates does):

    w(p, q) = exp(-|q - p|^2 / (2 sigma_spatial^2))
            * exp(-|d(q) - d(p)| / sigma_depth)
            * max(dot(n(p), n(q)), 0) ^ sigma_normal
    out(p)  = sum_q w(p, q) x(q) / sum_q w(p, q)

Hard-case policy (the WGSL twin ``shaders/bilateral_blur.wgsl`` implements the same rules):

* **Normals** are normalised first, ``n / max(|n|, 1e-6)``, so un-normalised normals give the same result as
  unit ones. A zero-length normal (sky, background) stays zero: its dot product with anything is 0, so with
  ``sigma_normal > 0`` it takes no weight from, and gives none to, any neighbour. ``sigma_normal == 0`` means
  the normal term is exactly 1 (``max(c, 0)^0 = 1``, normals ignored).
* **Non-finite depth or normal** (NaN, +-inf: misses, sky at infinity) marks a pixel *without geometry*: it
  contributes to no neighbour, and its own output is its own radiance (fallback below). Depth 0 is an
  ordinary finite depth.
* **Non-finite radiance** (NaN or +-inf in any channel) marks the *sample* invalid: it contributes to no
  neighbour, so it never spreads. Its own output is filtered from its valid neighbours, which heals it.
* **Fallback**: when the weight sum of a pixel is below the smallest normal number of the accumulation dtype
  (every weight underflowed, or no valid neighbour, or the pixel has no geometry) the output is the centre
  value, with a non-finite centre replaced by 0. The output is never ``0/0``.
* **Precision**: float16 and bfloat16 inputs are accumulated in float32 and returned in their own dtype;
  float32 in float32, float64 in float64. Weighted means cannot exceed the inputs' range, so float16 HDR
  values up to 65504 stay finite. Radiance above ~1e37 (float32) may overflow the weighted sum.
* **Gradients** (radiance, depth, normal) are finite everywhere, including at the hard cases above: every
  non-finite value is replaced before arithmetic, and ``max(c, 0)^sigma`` is guarded at ``c = 0``.

Strategies (selectable with ``strategy=``; all agree within float32 rounding, cross-checked in tests):

* ``"auto"`` (default): decided per call by :mod:`torch_ssgi.strategy`: ``"native"`` for CPU tensors when
  no gradient is needed and the kernel builds (or was built: the first call of a process with an empty
  cache compiles it, a few seconds, once), else ``"fused"`` (gradients, CUDA, no compiler: the last warns
  once per process).
* ``"fused"``: shifted accumulation, one window offset at a time over row tiles of about
  256k pixels, each symmetric pair weight computed once for +o and -o; no neighbourhood tensor. Peak extra
  memory: the output plus one tile's temporaries (61 MiB at 1920x1080, C = 3, output included). The
  fastest that needs no compilation.
* ``"compiled"``: the same symmetric accumulation through ``torch.compile``, one fused graph per row
  tile of about 96k pixels (guides, weights and finish stay in cache; no full-frame temporaries), the
  first and last ``r`` rows through ``"fused"``. Fastest at steady state; pays a one-off compile per tile
  shape, dtype and parameter set (seconds). Past ``torch._dynamo.config.recompile_limit`` (8 variants by
  default) torch runs new variants eagerly; raise that limit for sweeps.
* ``"native"`` (CPU only): a C++ kernel (``torch_ssgi/native/bilateral_blur.cpp``) built for the host CPU
  at first use with the host compiler (``-O3 -march=native``, a few seconds, cached; see
  :mod:`torch_ssgi.native.build`). Each thread streams a band of output rows through a ring of ``k``
  prepared input rows (each row prepared once). For float32 with C = 1, 3, 4, ``sigma_normal`` 0 or a
  power of two and ``k <= 9`` (the defaults) each symmetric pair weight is computed once for +o and -o and
  the whole window is summed per vector register of pixels, accumulators in registers; other cases run one
  loop per window offset. Peak extra memory: the output plus ``(k (2C + 8) + (k^2 - 1) (r + 1) / 2) S``
  floats per thread, ``S`` the column strip plus ~20 (``S <= 4096`` at ``k = 3``, 2048 at 5, 1024 above;
  0.9 MiB at the defaults). The fastest strategy on CPU (figures: ``benchmarks/results/blur_cpu.md``),
  with no per-shape compile. Backward recomputes the blur through ``"fused"`` and differentiates that. A
  custom ``torch.library`` operator, so it also runs inside ``torch.compile`` graphs.
* Under ``torch.compile`` every strategy is one opaque call: ``"native"`` is a custom operator, and the
  torch strategies' row-tile loops are ``torch.compiler.disable`` boundaries (they run as they do eagerly).
  Traced, each tile became part of one graph that grows with the image (480x270 was still in inductor's
  code generation after 10 minutes).
* ``"unfold"``: neighbourhoods from ``F.unfold``, in row tiles so that the unfolded neighbourhoods of one
  tile stay within ``tile_bytes`` (32 MiB default: every temporary then stays under glibc's 32 MiB mmap
  threshold and is reused from the heap; at 64 MiB each tile page-faulted fresh memory, 410k faults and
  1 s of kernel time per 1920x1080 call). Peak extra memory <= ``tile_bytes`` plus the prepared
  full-frame guides, ``(C + 6) x 4 B`` per padded pixel (float32 accumulation).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ._checks import (
    check_choice,
    check_image,
    check_non_negative,
    check_odd_size,
    check_positive,
    check_same_layout,
)
from ._finite import finite_pixels, finite_weight
from .strategy import AUTO, native_op, resolve

__all__ = [
    "BilateralBlur",
    "bilateral_blur",
    "gaussian_weights",
    "check_blur_inputs",
    "check_blur_params",
    "STRATEGIES",
    "blur_path",
]

Strategy = Literal["auto", "fused", "unfold", "compiled", "native"]
STRATEGIES: tuple[str, ...] = ("auto", "fused", "unfold", "compiled", "native")
#: The C++ source behind ``strategy="native"``; what ``"auto"`` runs where native does not.
NATIVE_KERNEL, AUTO_TORCH_PATH = "bilateral_blur.cpp", "fused"

#: Normals shorter than this are treated as zero-length (no geometry), see the module docstring.
NORMAL_EPS = 1e-6
#: Default budget for one tile's unfolded neighbourhoods (``strategy="unfold"``), see the module docstring.
DEFAULT_TILE_BYTES = 32 * 2**20
#: Pixels per row tile of the eager fused path: ~1 MB per channel, so the
#: ~170 small ops of a tile stay in the L3 cache while their per-op overhead stays small at 2 threads
#: (at 1920x1080: 128-170 ms against 150-227 ms with 64k-pixel tiles, interleaved runs).
FUSED_TILE_PIXELS = 1 << 18


def gaussian_weights(kernel_size: int, sigma_spatial: float) -> list[float]:
    """Spatial weights ``exp(-|q - p|^2 / (2 sigma^2))`` of a ``k x k`` window, row-major, centre = 1.

    Args:
        kernel_size: odd window size ``k``.
        sigma_spatial: standard deviation in pixels, > 0.

    Returns:
        ``k * k`` Python floats (computed in float64), indexed ``dy * k + dx``.

    Example:
        >>> w = gaussian_weights(3, 2.0)
        >>> round(w[4], 6), round(w[0], 6)
        (1.0, 0.778801)
    """
    r = kernel_size // 2
    two_s2 = 2.0 * sigma_spatial * sigma_spatial
    return [math.exp(-(dy * dy + dx * dx) / two_s2) for dy in range(-r, r + 1) for dx in range(-r, r + 1)]


def accumulation_dtype(dtype: torch.dtype) -> torch.dtype:
    """float64 stays float64; every other float dtype is accumulated in float32."""
    return torch.float64 if dtype == torch.float64 else torch.float32


def check_blur_inputs(radiance: Tensor, depth: Tensor, normal: Tensor) -> None:
    """Raises the blur's errors for bad G-buffer tensors; shared by the torch and wgpu blurs."""
    check_image("radiance", radiance)
    check_image("depth", depth, channels=1)
    check_image("normal", normal, channels=3)
    check_same_layout("depth", depth, "radiance", radiance, channels=1)
    check_same_layout("normal", normal, "radiance", radiance, channels=3)


def check_blur_params(
    kernel_size: int, sigma_spatial: float, sigma_depth: float, sigma_normal: float
) -> None:
    """Raises the blur's errors for bad window size or sigmas; shared by every blur implementation."""
    check_odd_size("kernel_size", kernel_size)
    check_positive("sigma_spatial", sigma_spatial)
    check_positive("sigma_depth", sigma_depth)
    check_non_negative("sigma_normal", sigma_normal)


def _all_true(mask: Tensor) -> bool:
    """Whether every element of the bool ``mask`` is True, where asking is free: False (unknown) on other
    devices than the CPU (the answer would be a sync) and for tensors without data (``torch.compile``,
    the fake and functional tensors of traced graphs, which cannot branch on data)."""
    if mask.device.type != "cpu" or type(mask) is not torch.Tensor or torch.compiler.is_compiling():
        return False
    return bool(mask.all())


def _prepare_guides(
    depth: Tensor, normal: Tensor, sigma_depth: float, *, select: bool = False
) -> tuple[Tensor, Tensor, Tensor]:
    """``(d, n, geom)``: depth / sigma_depth (non-finite set to 0), normalised normals (non-finite set to 0)
    and the ``(B, 1, H, W)`` bool "pixel has geometry" (finite depth and normal).

    ``select``: the same values through ``torch.where``, for ``torch.compile`` graphs. Inductor fuses a
    select for free, while the eager forms (``nan_to_num``, float masks) made the compiled blur's tile
    graph 1.3-1.7x slower (measured 93-123 ms against 69-74 ms at 1920x1080).
    """
    d_ok, n_ok = finite_pixels(depth), finite_pixels(normal)
    if select:
        d = torch.where(d_ok, depth, 0.0) * (1.0 / sigma_depth)
        n = torch.where(n_ok, normal, 0.0)
        n = n * torch.rsqrt((n * n).sum(dim=1, keepdim=True).clamp_min(NORMAL_EPS * NORMAL_EPS))
        return d, n, d_ok & n_ok
    # nan_to_num, not torch.where (see torch_ssgi._finite): depth has one channel, so zeroing its
    # non-finite values is zeroing its non-finite pixels; a normal with one non-finite channel has its
    # finite ones zeroed by the multiply first.
    d = torch.nan_to_num(depth, nan=0.0, posinf=0.0, neginf=0.0) * (1.0 / sigma_depth)
    if _all_true(n_ok):  # nothing to sanitise: two 3-channel frame passes less
        n = normal
    else:
        n = torch.nan_to_num(normal * n_ok.to(normal.dtype), nan=0.0, posinf=0.0, neginf=0.0)
    n = n * torch.rsqrt(_sum_of_squares(n).clamp_min(NORMAL_EPS * NORMAL_EPS))
    return d, n, d_ok & n_ok


def _sum_of_squares(t: Tensor) -> Tensor:
    """``(t * t).sum(dim=1, keepdim=True)`` with the same bits (each square rounded, then summed in channel
    order), through channel-sized temporaries only."""
    acc = t[:, 0:1] * t[:, 0:1]
    for c in range(1, t.shape[1]):
        acc.add_(t[:, c : c + 1] * t[:, c : c + 1])
    return acc


def _prepare_radiance(
    radiance: Tensor, geom: Tensor, *, select: bool = False, finite: bool = False
) -> tuple[Tensor, Tensor]:
    """``(xa, x0)`` of :func:`_prepare` from the radiance and the geometry mask (bool, or 0/1 floats).

    ``select``: as in :func:`_prepare_guides`. ``finite``: the caller knows ``radiance`` is finite
    everywhere (e.g. the checked output of an earlier a-trous pass): the same values, without the
    sanitising (two kernels instead of ten).
    """
    if finite:
        gate = geom.to(radiance.dtype)
        return torch.cat([radiance * gate, gate], dim=1), radiance
    if select:
        x_ok = finite_pixels(radiance)
        gate = torch.where(x_ok, geom, False if geom.dtype == torch.bool else 0.0).to(radiance.dtype)
        x0 = torch.where(x_ok, radiance, 0.0)
        return torch.cat([x0 * gate, gate], dim=1), x0
    ok = finite_weight(radiance)
    gate = ok * geom
    # x * ok zeroes the finite channels of a non-finite pixel, nan_to_num its NaN/inf ones (3x cheaper
    # than a broadcast torch.where).
    x0 = torch.nan_to_num(radiance * ok, nan=0.0, posinf=0.0, neginf=0.0)
    return torch.cat([x0 * gate, gate], dim=1), x0


def _prepare(radiance: Tensor, depth: Tensor, normal: Tensor, sigma_depth: float, *, select: bool = False):
    """Sanitised guides in the accumulation dtype.

    Returns ``(xa, x0, d, n, geom)``: ``xa`` is ``(B, C + 1, H, W)``, the radiance times the sample gate
    followed by the gate itself (so one multiply-add accumulates numerator and denominator); ``x0`` is the
    radiance with non-finite pixels set to 0 (the fallback); ``d`` is depth / sigma_depth with non-finite
    set to 0; ``n`` the normalised normals; ``geom`` the ``(B, 1, H, W)`` bool "pixel has geometry".
    ``select``: see :func:`_prepare_guides`.
    """
    d, n, geom = _prepare_guides(depth, normal, sigma_depth, select=select)
    xa, x0 = _prepare_radiance(radiance, geom, select=select)
    return xa, x0, d, n, geom


def _int_power(c: Tensor, e: int) -> Tensor:
    """``c ** e`` by repeated squaring (a few multiplies instead of ``exp(e * log c)``)."""
    result = None
    base = c
    while e:
        if e & 1:
            result = base if result is None else result * base
        e >>= 1
        if e:
            base = base * base
    return result


def _normal_term(cos: Tensor, sigma_normal: float) -> Tensor:
    """``max(cos, 0) ^ sigma_normal`` for ``sigma_normal > 0``, with finite gradients at ``cos = 0``."""
    if sigma_normal >= 1.0:
        # pow's derivative sigma * c^(sigma - 1) is finite at c = 0 for sigma >= 1.
        c = cos.clamp_min(0.0)
        if sigma_normal.is_integer() and sigma_normal <= 1024:
            return _int_power(c, int(sigma_normal))
        return c.pow(sigma_normal)
    # 0 < sigma < 1: c^(sigma - 1) is infinite at 0, so keep the base away from 0 and select.
    tiny = torch.finfo(cos.dtype).tiny
    return torch.where(cos > 0, cos.clamp_min(tiny).pow(sigma_normal), 0.0)


def _dot3(a: Tensor, b: Tensor) -> Tensor:
    """Per-pixel dot product of two ``(B, 3, H, W)`` tensors: one multiply and two in-place multiply-adds.

    Cheaper than ``(a * b).sum(dim=1)`` in eager mode (no 3-channel temporary, no reduction kernel); safe
    under autograd, since ``addcmul_`` never needs the value it overwrites.
    """
    return (a[:, 0:1] * b[:, 0:1]).addcmul_(a[:, 1:2], b[:, 1:2]).addcmul_(a[:, 2:3], b[:, 2:3])


def _normal_term_(cos: Tensor, sigma_normal: float) -> Tensor:
    """:func:`_normal_term` overwriting ``cos`` (a temporary) where that is exact: integer exponents."""
    if not (sigma_normal >= 1.0 and sigma_normal.is_integer() and sigma_normal <= 1024):
        return _normal_term(cos, sigma_normal)
    e = int(sigma_normal)
    base = cos.clamp_min_(0.0)
    result = None
    while e:
        if e & 1:
            if result is not None:
                result = result.mul_(base)
            else:  # base is squared in place below unless this is the last bit
                result = base if e == 1 else base.clone()
        e >>= 1
        if e:
            base = base.mul_(base)
    return result


def _pair_weight(
    d_a: Tensor, n_a: Tensor, d_b: Tensor, n_b: Tensor, sigma_normal: float, *, inplace: bool = False
) -> Tensor:
    """Range weight between pixels a and b (depth already divided by sigma_depth): symmetric in a, b.

    ``inplace`` (only without autograd) computes the same values in place on the temporaries, which saves
    about a tenth of the eager blur's time in allocation and memory traffic.
    """
    if not inplace:
        w = torch.exp(-(d_b - d_a).abs())
        if sigma_normal > 0:
            w = w * _normal_term(_dot3(n_a, n_b), sigma_normal)
        return w
    w = (d_b - d_a).abs_().neg_().exp_()
    if sigma_normal > 0:
        w = w.mul_(_normal_term_(_dot3(n_a, n_b), sigma_normal))
    return w


def _finish(
    acc: Tensor,
    x0: Tensor,
    geom: Tensor,
    out_dtype: torch.dtype,
    out: Tensor | None = None,
    *,
    select: bool = False,
) -> Tensor:
    """``num / den`` where the pixel has geometry and ``den`` does not underflow, else ``x0``.

    ``lerp`` with a 0/1 weight selects exactly (``x0 + 0 * diff``, ``q - 0 * diff``) and costs less than half
    of the two broadcast ``torch.where``; ``num`` is finite wherever the selection is 0 (no geometry: no
    weight at all; an underflowed sum: ``num <= den * max|x|``), so ``diff`` is too. ``out``: a view of
    ``out_dtype`` to write into (no autograd). ``select``: through ``torch.where`` (see
    :func:`_prepare_guides`).
    """
    num, den = acc[:, :-1], acc[:, -1:]
    if select:
        keep = geom & (den >= torch.finfo(den.dtype).tiny)
        return torch.where(keep, num / torch.where(keep, den, 1.0), x0).to(out_dtype)
    ok, safe = _selection(den, geom)
    if out is not None and out.dtype == num.dtype:
        return torch.lerp(x0, num / safe, ok, out=out)
    res = torch.lerp(x0, num / safe, ok).to(out_dtype)
    return res if out is None else out.copy_(res)


def _selection(den: Tensor, geom: Tensor) -> tuple[Tensor, Tensor]:
    """``(ok, safe)`` of :func:`_finish`: 0/1 floats "has geometry (``geom``, bool or 0/1 floats) and
    ``den`` does not underflow", and ``den`` clamped to the smallest normal float.

    Without autograd the comparison writes floats directly (``out=``: a bool result and its cast cost ~4x
    on this CPU build).
    """
    tiny = torch.finfo(den.dtype).tiny
    if den.requires_grad and torch.is_grad_enabled():
        ok = (den >= tiny).to(den.dtype)
    else:
        ok = torch.ge(den, tiny, out=torch.empty_like(den))
    return ok.mul_(geom), den.clamp_min(tiny)


def _padded_rows(t: Tensor, y0: int, y1: int, r: int, dtype: torch.dtype) -> Tensor:
    """Rows ``[y0 - r, y1 + r)`` and columns ``[-r, W + r)`` of ``t``, coordinates clamped to the image."""
    H = t.shape[2]
    a, b = max(0, y0 - r), min(H, y1 + r)
    tile = t[:, :, a:b].to(dtype)
    pads = (r, r, r - (y0 - a), r - (b - y1))
    return F.pad(tile, pads, mode="replicate") if any(pads) else tile


def _prepared_tile(
    radiance: Tensor, depth: Tensor, normal: Tensor, y0: int, y1: int, r: int, sigma_depth: float
):
    acc = accumulation_dtype(radiance.dtype)
    return _prepare(*(_padded_rows(t, y0, y1, r, acc) for t in (radiance, depth, normal)), sigma_depth)


def _run_tiled(radiance, depth, normal, kernel_size, sigma_depth, rows_per_tile, accumulate) -> Tensor:
    """Prepares, accumulates and finishes the frame one row tile at a time, writing into one output tensor.

    Only the output is full-frame; every temporary is the size of a tile (plus its ``r``-pixel halo).
    """
    B, C, H, W = radiance.shape
    r = kernel_size // 2
    out = None
    for y0 in range(0, H, rows_per_tile):
        y1 = min(H, y0 + rows_per_tile)
        xa, x0, d, n, geom = _prepared_tile(radiance, depth, normal, y0, y1, r, sigma_depth)
        inner = (slice(None), slice(None), slice(r, r + y1 - y0), slice(r, r + W))
        tile = _finish(accumulate(xa, d, n, y1 - y0), x0[inner], geom[inner], radiance.dtype)
        if rows_per_tile >= H:
            return tile
        if out is None:
            out = radiance.new_empty((B, C, H, W))
        out[:, :, y0:y1] = tile
    return out


def _symmetric_accumulate(
    xa: Tensor,
    d: Tensor,
    n: Tensor,
    spatial: list[float],
    kernel_size: int,
    sigma_normal: float,
    rows: tuple[int, int],
    *,
    fold_spatial: bool = False,
    inplace: bool = False,
) -> Tensor:
    """Sum over window offsets of ``w * xa(q)`` for output rows ``rows``, inputs padded by ``r``.

    Each range weight is computed once for offsets +o and -o.

    ``w(p, p + o)`` and ``w(p, p - o)`` are the same symmetric pair weight ``g_o(u) = w(u, u + o)`` on the
    padded grid, read at ``u = p`` and ``u = p - o``; replicate padding makes the padded grid an ordinary
    image, so this is exact (bit for bit the same weights), and it halves the exp/dot/pow work.

    ``fold_spatial`` multiplies the spatial weight into each pair weight once (one multiply per offset
    instead of one per channel and tap): what inductor needs, while eager mode is faster with
    ``addcmul(..., value=s)``, a single kernel. ``inplace``: see :func:`_pair_weight`.
    """
    k, r = kernel_size, kernel_size // 2
    W = d.shape[3] - 2 * r
    y0, y1 = rows
    h = y1 - y0
    centre = (slice(None), slice(None), slice(y0 + r, y1 + r), slice(r, r + W))
    acc = xa[centre] * _pair_weight(d[centre], n[centre], d[centre], n[centre], sigma_normal, inplace=inplace)
    for oy in range(0, r + 1):
        for ox in range(-r, r + 1):
            if oy == 0 and ox <= 0:
                continue
            s = spatial[(oy + r) * k + (ox + r)]  # same for +o and -o
            r0, r1 = y0 + r - oy, y1 + r
            c0, c1 = r - max(ox, 0), r + W + max(-ox, 0)
            g = _pair_weight(
                d[:, :, r0:r1, c0:c1],
                n[:, :, r0:r1, c0:c1],
                d[:, :, r0 + oy : r1 + oy, c0 + ox : c1 + ox],
                n[:, :, r0 + oy : r1 + oy, c0 + ox : c1 + ox],
                sigma_normal,
                inplace=inplace,
            )
            if fold_spatial:
                g = g * s
            fwd = g[:, :, oy : oy + h, max(ox, 0) : max(ox, 0) + W]
            bwd = g[:, :, 0:h, max(-ox, 0) : max(-ox, 0) + W]
            x_fwd = xa[:, :, y0 + r + oy : y1 + r + oy, r + ox : r + ox + W]
            x_bwd = xa[:, :, y0 + r - oy : y1 + r - oy, r - ox : r - ox + W]
            if fold_spatial:
                acc = acc + x_fwd * fwd + x_bwd * bwd
            else:
                # In place on the accumulator: addcmul's backward never needs the value it overwrites.
                acc = acc.addcmul_(x_fwd, fwd, value=s).addcmul_(x_bwd, bwd, value=s)
    return acc


def _needs_grad(*tensors: Tensor) -> bool:
    return torch.is_grad_enabled() and any(t.requires_grad for t in tensors)


@torch.compiler.disable  # an eager tile loop (see "Under torch.compile" in the module docstring)
def _core_fused(radiance, depth, normal, kernel_size, sigma_spatial, sigma_depth, sigma_normal):
    spatial = gaussian_weights(kernel_size, sigma_spatial)
    B, W = radiance.shape[0], radiance.shape[3]
    rows_per_tile = max(1, FUSED_TILE_PIXELS // (W * B))
    inplace = not _needs_grad(radiance, depth, normal)

    def accumulate(xa, d, n, h):
        return _symmetric_accumulate(xa, d, n, spatial, kernel_size, sigma_normal, (0, h), inplace=inplace)

    return _run_tiled(radiance, depth, normal, kernel_size, sigma_depth, rows_per_tile, accumulate)


@torch.compiler.disable  # an eager tile loop (see "Under torch.compile" in the module docstring)
def _core_unfold(radiance, depth, normal, kernel_size, sigma_spatial, sigma_depth, sigma_normal, tile_bytes):
    B, C, H, W = radiance.shape
    k, kk = kernel_size, kernel_size * kernel_size
    acc_dtype = accumulation_dtype(radiance.dtype)
    spatial = torch.tensor(gaussian_weights(k, sigma_spatial), dtype=acc_dtype, device=radiance.device)
    G = C + 5  # gated radiance, gate, depth, 3 normal channels
    # Per output pixel: unfolded guides (G * kk) plus ~4 weight-sized temporaries (kk each).
    bytes_per_row = (G + 4) * kk * torch.finfo(acc_dtype).bits // 8 * B * W
    rows_per_tile = max(1, min(H, tile_bytes // bytes_per_row))
    centre = kk // 2

    def accumulate(xa, d, n, h):
        L = h * W
        patch = F.unfold(torch.cat([xa, d, n], dim=1), kernel_size=k).view(B, G, kk, L)
        xu, du, nu = patch[:, : C + 1], patch[:, C + 1], patch[:, C + 2 :]
        w = torch.exp(-(du - du[:, centre : centre + 1]).abs()) * spatial[:, None]
        if sigma_normal > 0:
            w = w * _normal_term((nu * nu[:, :, centre : centre + 1]).sum(dim=1), sigma_normal)
        return torch.einsum("bkl,bckl->bcl", w, xu).view(B, C + 1, h, W)

    return _run_tiled(radiance, depth, normal, kernel_size, sigma_depth, rows_per_tile, accumulate)


#: Pixels per row tile of the compiled path: the tile's guides and pair weights stay in the L2/L3 cache.
COMPILED_TILE_PIXELS = 96 * 1024

_compiled_tile: Callable | None = None


def _pad_columns(t: Tensor, r: int) -> Tensor:
    """``t`` with its first and last column repeated ``r`` times (clamped coordinates along W).

    Written as a concatenation rather than ``F.pad(mode="replicate")``: inductor turns a replicate pad into
    clamped (scalar) loads, but a concatenation into masked vector loads.
    """
    return torch.cat([t[..., :1].expand(-1, -1, -1, r), t, t[..., -1:].expand(-1, -1, -1, r)], dim=3)


def _compiled_rows(radiance, depth, normal, r, sigma_depth, spatial, kernel_size, sigma_normal, out=None):
    """Output rows ``[r, h - r)`` of input rows ``[0, h)``: guides, accumulation and finish in one graph.

    The rows above and below come from the image itself (interior tiles), so only columns need clamping.
    """
    acc_dtype = accumulation_dtype(radiance.dtype)
    x, d, n = radiance.to(acc_dtype), depth.to(acc_dtype), normal.to(acc_dtype)
    xa, x0, dg, ng, geom = _prepare(x, d, n, sigma_depth, select=True)
    xa, dg, ng = (_pad_columns(t, r) for t in (xa, dg, ng))
    h = x.shape[2] - 2 * r
    acc = _symmetric_accumulate(
        xa,
        dg,
        ng,
        spatial,
        kernel_size,
        sigma_normal,
        (0, h),
        fold_spatial=True,
    )
    inner = (slice(None), slice(None), slice(r, r + h))
    res = _finish(acc, x0[inner], geom[inner], radiance.dtype, select=True)
    if out is None:
        return res
    out.copy_(res)  # inductor writes the tile straight into the frame (no graph output, no copy)
    return None


@torch.compiler.disable  # an eager tile loop (see "Under torch.compile" in the module docstring)
def _core_compiled(radiance, depth, normal, kernel_size, sigma_spatial, sigma_depth, sigma_normal):
    """The symmetric accumulation through ``torch.compile``, one graph per row tile.

    Each tile reads its rows plus an ``r``-row halo straight from the inputs and prepares, accumulates
    and finishes them in one fused graph, so no full-frame guide or weight buffer is ever written: at
    1920x1080 that traffic (and the page faults of fresh full-frame buffers) was half the time of the
    two-graph version. Tiles all have the same height (the last one overlaps its neighbour and rewrites
    identical values), so one input size compiles one graph. The ``r`` rows at the top and bottom, which
    need clamped rows, go through the eager ``"fused"`` path on ``2r``-row strips.
    """
    global _compiled_tile
    B, C, H, W = radiance.shape
    r = kernel_size // 2
    interior = H - 2 * r
    if interior < max(1, r):
        return _core_fused(radiance, depth, normal, kernel_size, sigma_spatial, sigma_depth, sigma_normal)
    if _compiled_tile is None:
        _compiled_tile = torch.compile(_compiled_rows, dynamic=False)
    spatial = gaussian_weights(kernel_size, sigma_spatial)
    rows = min(interior, max(8, COMPILED_TILE_PIXELS // (W * B)))
    out = radiance.new_empty((B, C, H, W))
    starts = list(range(r, H - r - rows, rows)) + [H - r - rows]
    for y0 in starts:
        window = slice(y0 - r, y0 + rows + r)
        _compiled_tile(
            radiance[:, :, window],
            depth[:, :, window],
            normal[:, :, window],
            r,
            sigma_depth,
            spatial,
            kernel_size,
            sigma_normal,
            out[:, :, y0 : y0 + rows],
        )
    if r:  # the first and last r rows, from 2r-row strips whose own clamping matches the image's
        fused = (kernel_size, sigma_spatial, sigma_depth, sigma_normal)
        top = _core_fused(radiance[:, :, : 2 * r], depth[:, :, : 2 * r], normal[:, :, : 2 * r], *fused)
        bottom = _core_fused(radiance[:, :, -2 * r :], depth[:, :, -2 * r :], normal[:, :, -2 * r :], *fused)
        out[:, :, :r] = top[:, :, :r]
        out[:, :, H - r :] = bottom[:, :, r:]
    return out


def _core_native(radiance, depth, normal, kernel_size, sigma_spatial, sigma_depth, sigma_normal):
    if radiance.device.type != "cpu":
        raise ValueError(
            f"radiance: strategy='native' runs on CPU tensors, got device {radiance.device}; "
            "use strategy='compiled' or 'fused' there"
        )
    return native_op("bilateral_blur_native")(
        radiance, depth, normal, kernel_size, sigma_spatial, sigma_depth, sigma_normal
    )


def blur_path(strategy: str, radiance: Tensor, depth: Tensor, normal: Tensor) -> str:
    """The strategy one blur call runs: ``strategy``, ``"auto"`` resolved (:mod:`torch_ssgi.strategy`)."""
    return resolve(strategy, AUTO_TORCH_PATH, NATIVE_KERNEL, radiance, depth, normal)


def bilateral_blur(
    radiance: Tensor,
    depth: Tensor,
    normal: Tensor,
    *,
    kernel_size: int = 5,
    sigma_spatial: float = 2.0,
    sigma_depth: float = 0.1,
    sigma_normal: float = 16.0,
    strategy: Strategy = AUTO,
    tile_bytes: int = DEFAULT_TILE_BYTES,
) -> Tensor:
    """Edge-aware bilateral blur of ``radiance`` guided by ``depth`` and ``normal`` (the seed's formula).

    See the module docstring for the formula, the hard-case policy and the strategies.

    Args:
        radiance: noisy SSGI signal ``(B, C, H, W)``, any ``C >= 1``, float16/bfloat16/float32/float64.
        depth: linear view depth ``(B, 1, H, W)``, same dtype and device.
        normal: normals ``(B, 3, H, W)`` (normalised internally), same dtype and device.
        kernel_size: odd window size ``k >= 1``.
        sigma_spatial: spatial standard deviation in pixels, > 0.
        sigma_depth: depth scale of ``exp(-|dd| / sigma_depth)``, > 0.
        sigma_normal: exponent of the normal term, >= 0 (0 ignores normals).
        strategy: ``"auto"`` (default), ``"fused"``, ``"compiled"``, ``"unfold"`` or ``"native"`` (CPU only).
        tile_bytes: memory budget of one tile's unfolded neighbourhoods (``"unfold"`` only), >= 1.

    Returns:
        The filtered radiance ``(B, C, H, W)`` in the dtype of ``radiance``.

    Example:
        >>> import torch
        >>> radiance = torch.rand(1, 3, 32, 48)
        >>> depth = torch.ones(1, 1, 32, 48)
        >>> normal = torch.zeros(1, 3, 32, 48); normal[:, 2] = 1
        >>> bilateral_blur(radiance, depth, normal).shape
        torch.Size([1, 3, 32, 48])
    """
    check_blur_inputs(radiance, depth, normal)
    check_blur_params(kernel_size, sigma_spatial, sigma_depth, sigma_normal)
    check_choice("strategy", strategy, STRATEGIES)
    strategy = blur_path(strategy, radiance, depth, normal)
    args = (
        radiance,
        depth,
        normal,
        kernel_size,
        float(sigma_spatial),
        float(sigma_depth),
        float(sigma_normal),
    )
    if strategy == "unfold":
        if isinstance(tile_bytes, bool) or not isinstance(tile_bytes, int) or tile_bytes < 1:
            raise ValueError(f"tile_bytes: expected an int >= 1, got {tile_bytes!r}")
        return _core_unfold(*args, tile_bytes)
    if strategy == "compiled":
        return _core_compiled(*args)
    if strategy == "native":
        return _core_native(*args)
    return _core_fused(*args)


class BilateralBlur(nn.Module):
    """Module form of :func:`bilateral_blur`: holds the window size, the three sigmas and the strategy.

    Args:
        kernel_size: odd window size ``k >= 1`` (the seed: 5).
        sigma_spatial: spatial standard deviation in pixels (the seed: 2.0).
        sigma_depth: depth scale (the seed: 0.1).
        sigma_normal: normal exponent (the seed: 16.0).
        strategy: ``"auto"`` (default), ``"fused"``, ``"compiled"``, ``"unfold"`` or ``"native"`` (CPU only).

    Attributes:
        last_path: the strategy the last call ran (``"auto"`` resolved), None before the first call.

    Shape:
        - radiance: ``(B, C, H, W)``; depth: ``(B, 1, H, W)``; normal: ``(B, 3, H, W)``
        - output: ``(B, C, H, W)``, dtype of radiance

    Example:
        >>> import torch
        >>> blur = BilateralBlur()
        >>> x, d = torch.rand(2, 3, 17, 33), torch.rand(2, 1, 17, 33)
        >>> n = torch.nn.functional.normalize(torch.randn(2, 3, 17, 33), dim=1)
        >>> blur(x, d, n).shape
        torch.Size([2, 3, 17, 33])
    """

    def __init__(
        self,
        kernel_size: int = 5,
        sigma_spatial: float = 2.0,
        sigma_depth: float = 0.1,
        sigma_normal: float = 16.0,
        *,
        strategy: Strategy = AUTO,
    ) -> None:
        super().__init__()
        check_blur_params(kernel_size, sigma_spatial, sigma_depth, sigma_normal)
        check_choice("strategy", strategy, STRATEGIES)
        self.kernel_size = kernel_size
        self.sigma_spatial = float(sigma_spatial)
        self.sigma_depth = float(sigma_depth)
        self.sigma_normal = float(sigma_normal)
        self.strategy = strategy
        self.last_path: str | None = None

    def forward(self, radiance: Tensor, depth: Tensor, normal: Tensor) -> Tensor:
        check_blur_inputs(radiance, depth, normal)
        self.last_path = blur_path(self.strategy, radiance, depth, normal)
        return bilateral_blur(
            radiance,
            depth,
            normal,
            kernel_size=self.kernel_size,
            sigma_spatial=self.sigma_spatial,
            sigma_depth=self.sigma_depth,
            sigma_normal=self.sigma_normal,
            strategy=self.last_path,
        )

    def extra_repr(self) -> str:
        return (
            f"kernel_size={self.kernel_size}, sigma_spatial={self.sigma_spatial}, "
            f"sigma_depth={self.sigma_depth}, sigma_normal={self.sigma_normal}, strategy={self.strategy!r}"
        )
