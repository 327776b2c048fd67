"""The tap sums of one a-trous pass over a row tile (:func:`torch_ssgi.atrous._pass`): out of place for
autograd (:func:`taps_out_of_place`), or in place with the symmetric pair work shared
(:func:`symmetric_taps_`).
"""

from __future__ import annotations

import torch

from .bilateral import _dot3, _normal_term, _normal_term_

__all__ = ["symmetric_taps_", "taps_out_of_place"]


def taps_out_of_place(
    xa, d, n, lum, inv, va, spatial, k, step, sigma_normal, h, W, self_n=None, pairs=None, depth_scale=1.0
):
    """Sum over the taps of ``w * xa(q)`` (and of ``w^2 * va(q)`` when ``va`` is given), one tap at a time,
    out of place (the autograd path). Inputs padded by ``R = r * step``; ``lum``/``inv`` None: no
    luminance term; ``depth_scale``: the factor of the depth differences. Returns ``(total, vacc)``.
    ``self_n`` and ``pairs`` (see :func:`symmetric_taps_`) are ignored: this path recomputes every weight
    from the guides, so gradients reach them."""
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
            if depth_scale != 1.0:
                logw = logw * depth_scale
            if lum is not None:
                logw = logw - (lum[:, :, ys, xs] - lc).abs() * inv
            w = torch.exp(logw) * spatial[dy * k + dx]
            if sigma_normal > 0:
                w = w * _normal_term((n[:, :, ys, xs] * nc).sum(dim=1, keepdim=True), sigma_normal)
            total = total + xa[:, :, ys, xs] * w
            if va is not None:
                vacc = vacc + va[:, :, ys, xs] * (w * w)
    return total, vacc


def symmetric_taps_(
    xa, d, n, lum, inv, va, spatial, k, step, sigma_normal, h, W, self_n, pairs, depth_scale=1.0
):
    """:func:`taps_out_of_place` without autograd, in place, sharing the symmetric part of each pair's weight.

    For the offsets ``+o`` and ``-o`` the depth difference, the normal term, the spatial weight and
    ``|l(q) - l(p)|`` are the same pair quantity ``g_o(u)`` of ``(u, u + o)`` on the padded grid, read at
    ``u = p`` and ``u = p - o`` (as in :func:`torch_ssgi.bilateral._symmetric_accumulate`): only the
    luminance scale ``inv(p)`` differs, so each tap costs one exp and the pair work is done once.

    ``self_n``: the centre tap's weight (its depth and luminance differences are exactly 0, so it is the
    normal term of ``n(p)`` with itself, the same in every pass), or None for 1. ``pairs``: a dict that
    carries the seed's pair weights ``exp(-|dd|) * normal * spatial`` of this tile from a pass without
    the luminance term (which fills it) to a pass with it on the same grid (which reuses them), or None.
    ``depth_scale``: the factor of the depth differences (1 where pairs are shared: pass 0).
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
                # -|dd| * scale in one kernel: the sign is exact, so the bits are those of two
                neg_dd = torch.sub(d[b], d[a]).abs_().mul_(-depth_scale)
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
