"""Pixel-list compositing: every (pixel, splat) pair the ellipses cover, sorted per pixel, one scan.

At preview sizes most splats of a real capture cover a few pixels (playbot at
256 px: a median of 11), so evaluating them over whole 8x8 tiles wastes ~90%
of the work. Here each splat emits exactly the pixels its ellipse (q <= q_max)
covers, row by row from the analytic row spans (``footprint.band_x_span``),
with alpha computed once per pair. A stable sort by pixel keeps the splats'
front-to-back order; transmittance is a segmented product (a float64 cumulative
sum of log(1 - alpha) within each pixel's run), and the weights, colours and
depths add up per pixel. The rules are Inria's, as in the tile compositor:
alpha = min(0.99, o exp(-q/2)), nothing below 1/255, and a pixel stops before
the splat that would take T below 1e-4. There is no early termination, so the
cost is the number of covered pairs; ``render`` picks this path only where that
is smaller than the tile path's work.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .footprint import band_x_span, pixel_box

T_EPS = 1e-4
MIN_ALPHA = 1.0 / 255.0
MAX_ALPHA = 0.99
# Rows processed per generation chunk (bounds the temporaries).
_ROW_CHUNK = 1 << 21


@dataclass
class PixelPairs:
    """Covered (pixel, splat) pairs sorted by pixel, front to back within a pixel."""

    pixel: torch.Tensor  # (M,) int32 y * W + x
    splat: torch.Tensor  # (M,) int32 row into the Splats
    alpha: torch.Tensor  # (M,) float32, min(0.99, o exp(-q/2)) (0 where below 1/255)

    @property
    def n(self) -> int:
        return int(self.pixel.numel())


def estimate_pairs(splats, width: int, height: int) -> float:
    """About how many pairs ``pixel_pairs`` would emit: the ellipses' areas, clipped to the image."""
    if splats.n == 0:
        return 0.0
    c = splats.cov2d
    det = (c[:, 0] * c[:, 2] - c[:, 1] * c[:, 1]).clamp_min(0.0)
    area = torch.pi * splats.q_max * det.sqrt()
    return float(area.clamp_max(float(width * height)).sum())


def _row_entries(splats, width: int, height: int):
    """One entry per (splat, pixel row) of its box: the splat row and the row's y."""
    x0, x1, y0, y1 = pixel_box(splats.means2d, splats.cov2d, splats.q_max, width, height)
    rows = torch.where(x1 >= x0, (y1 - y0 + 1).clamp_min(0), torch.zeros_like(y0)).to(torch.int64)
    g = torch.repeat_interleave(torch.arange(splats.n, device=rows.device), rows)
    first = torch.cumsum(rows, 0) - rows
    local = torch.arange(g.numel(), device=rows.device) - torch.repeat_interleave(first, rows)
    return g, y0.index_select(0, g) + local.to(y0.dtype), x0, x1


def pixel_pairs(splats, width: int, height: int) -> PixelPairs:
    """Every covered (pixel, splat) pair, sorted by pixel (front to back within a pixel)."""
    device = splats.means2d.device
    if splats.n == 0:
        e = torch.zeros(0, dtype=torch.int32, device=device)
        return PixelPairs(e, e.clone(), torch.zeros(0, device=device))
    g_all, y_all, bx0, bx1 = _row_entries(splats, width, height)
    mx, my = splats.means2d[:, 0], splats.means2d[:, 1]
    a, b, c = splats.conic.unbind(-1)
    sxx, sxy, syy = splats.cov2d.unbind(-1)
    log_o = torch.log(splats.opacity)
    pix_parts, splat_parts, alpha_parts = [], [], []
    for r0 in range(0, g_all.numel(), _ROW_CHUNK):
        g = g_all[r0:r0 + _ROW_CHUNK]
        y = y_all[r0:r0 + _ROW_CHUNK]
        pick = lambda t: t.index_select(0, g)  # noqa: E731
        ga, gb, gc, gmx = pick(a), pick(b), pick(c), pick(mx)
        v = y + 0.5 - pick(my)
        lo, hi = band_x_span(ga, gb, gc, pick(splats.q_max), pick(syy), pick(sxy), pick(sxx), v, v)
        xs = torch.maximum(torch.ceil(gmx + lo - 0.5), pick(bx0))
        xe = torch.minimum(torch.floor(gmx + hi - 0.5), pick(bx1))
        cnt = (xe - xs + 1).clamp_min(0).to(torch.int64)
        # Per row, log alpha along x is a quadratic in d = x + 0.5 - mx: A d^2 + B d + C.
        coef = torch.stack([-0.5 * ga, -gb * v, pick(log_o) - 0.5 * gc * v * v, xs + 0.5 - gmx], 1)
        ints = torch.stack([(y * width + xs).to(torch.int32), g.to(torch.int32)], 1)
        r = torch.repeat_interleave(torch.arange(g.numel(), device=device), cnt)
        first = torch.cumsum(cnt, 0) - cnt
        local = (torch.arange(r.numel(), device=device) - first.index_select(0, r)).to(torch.int32)
        cr = coef.index_select(0, r)
        ir = ints.index_select(0, r)
        d = cr[:, 3] + local
        la = (cr[:, 0] * d + cr[:, 1]) * d + cr[:, 2]
        alpha = torch.exp(la.clamp_(max=0.0)).clamp_(max=MAX_ALPHA)
        alpha = torch.where(alpha >= MIN_ALPHA, alpha, 0.0)
        pix_parts.append(ir[:, 0] + local)
        splat_parts.append(ir[:, 1])
        alpha_parts.append(alpha)
    pix = torch.cat(pix_parts)
    # Pairs were emitted splat by splat, front to back: a stable sort by pixel keeps that order per pixel.
    pix, perm = torch.sort(pix, stable=True)
    return PixelPairs(pix, torch.cat(splat_parts).index_select(0, perm), torch.cat(alpha_parts).index_select(0, perm))


def composite_pixels(pairs: PixelPairs, colors, depth, width: int, height: int, need_top: bool = True):
    """-> rgb (H,W,3) without background, T_final (H,W), depth_sum (H,W), top (H,W) splat row or -1."""
    device = colors.device
    n_pix = width * height
    acc = torch.zeros(n_pix, 5, device=device)
    top = torch.full((n_pix,), -1, dtype=torch.long, device=device)
    if pairs.n:
        w = pair_weights(pairs)
        col5 = torch.cat([colors, depth[:, None], torch.ones_like(depth)[:, None]], 1)
        pix = pairs.pixel.long()
        acc.index_add_(0, pix, col5.index_select(0, pairs.splat.long()) * w[:, None])
        if need_top:
            top = dominant(pix, w, pairs.splat, n_pix)
    t_final = (1.0 - acc[:, 4]).clamp_(0.0, 1.0)
    return (acc[:, :3].reshape(height, width, 3), t_final.reshape(height, width), acc[:, 3].reshape(height, width),
            top.reshape(height, width))


def pair_weights(pairs: PixelPairs) -> torch.Tensor:
    """(M,) w = alpha * T_before for the pairs each pixel adds (0 after its stop)."""
    alpha = pairs.alpha
    la = torch.log1p(-alpha.double())
    cs = torch.cumsum(la, 0)
    pix = pairs.pixel
    start = torch.ones_like(pix, dtype=torch.bool)
    start[1:] = pix[1:] != pix[:-1]
    seg = torch.cumsum(start, 0) - 1
    base = (cs - la).index_select(0, start.nonzero().squeeze(1))  # log T before each run
    log_after = cs - base.index_select(0, seg)
    t_after = torch.exp(log_after).float()
    t_before = torch.exp(log_after - la).float()
    return torch.where(t_after >= T_EPS, alpha * t_before, 0.0)


def dominant(pix: torch.Tensor, w: torch.Tensor, splat: torch.Tensor, n_pix: int) -> torch.Tensor:
    """(n_pix,) the splat with the largest weight per pixel, -1 where none has any."""
    # Non-negative float32s order like their int32 bits: (bits << 32) | splat, one amax per pixel.
    key = (w.view(torch.int32).long() << 32) | splat.long()
    best = torch.full((n_pix,), -1, dtype=torch.long, device=w.device)
    best.scatter_reduce_(0, pix, key, reduce="amax", include_self=True)
    return torch.where(best >= (1 << 32), best & 0xFFFFFFFF, -1)
