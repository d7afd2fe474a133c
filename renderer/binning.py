"""Tile binning: which Gaussians touch which 16x16 tile, depth-sorted per tile.

Each Gaussian's opacity-aware ellipse (q <= q_max) gives a tile rectangle;
every candidate (Gaussian, tile) pair is then tested exactly: the minimum of
the quadratic form over the tile's pixel-centre rectangle must be <= q_max.
One global sort of (tile, depth rank) keys yields every tile's list in
front-to-back order.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

TILE = 8
# Pairs are generated and tested in slices of this many to bound peak memory.
_PAIR_SLICE = 4_000_000


@dataclass
class Bins:
    tiles_x: int
    tiles_y: int
    pair_gauss: torch.Tensor  # (M,) int64 row into Projected, sorted by (tile, depth)
    tile_start: torch.Tensor  # (T,) int64
    tile_end: torch.Tensor  # (T,) int64


def _quad(a, b, c, dx, dy):
    return a * dx * dx + 2 * b * dx * dy + c * dy * dy


def _min_quad_over_rect(a, b, c, dx0, dx1, dy0, dy1):
    """Exact min of a dx^2 + 2b dx dy + c dy^2 (positive definite) over a rectangle."""
    inside = (dx0 <= 0) & (dx1 >= 0) & (dy0 <= 0) & (dy1 >= 0)
    best = None
    for X in (dx0, dx1):  # vertical edges: minimise over dy
        dy = torch.maximum(torch.minimum(-b * X / c, dy1), dy0)
        q = _quad(a, b, c, X, dy)
        best = q if best is None else torch.minimum(best, q)
    for Y in (dy0, dy1):  # horizontal edges: minimise over dx
        dx = torch.maximum(torch.minimum(-b * Y / a, dx1), dx0)
        best = torch.minimum(best, _quad(a, b, c, dx, Y))
    return torch.where(inside, torch.zeros_like(best), best)


def bin_gaussians(means2d, cov2d, conic, q_max, depth, width: int, height: int) -> Bins:
    device = means2d.device
    tiles_x = (width + TILE - 1) // TILE
    tiles_y = (height + TILE - 1) // TILE
    n = means2d.shape[0]
    # Ellipse bounding box: half extents sqrt(q_max * Sigma_ii).
    rx = torch.sqrt(q_max * cov2d[:, 0])
    ry = torch.sqrt(q_max * cov2d[:, 2])
    mx, my = means2d[:, 0], means2d[:, 1]
    # Pixel indices whose centres (i + 0.5) fall in the box, clamped to the image.
    px0 = torch.ceil(mx - rx - 0.5).clamp(0, width - 1)
    px1 = torch.floor(mx + rx - 0.5).clamp(-1, width - 1)
    py0 = torch.ceil(my - ry - 0.5).clamp(0, height - 1)
    py1 = torch.floor(my + ry - 0.5).clamp(-1, height - 1)
    on_screen = (px1 >= px0) & (py1 >= py0) & (mx + rx > 0) & (mx - rx < width) & (my + ry > 0) & (my - ry < height)
    tx0 = (px0 // TILE).long()
    ty0 = (py0 // TILE).long()
    tw = torch.where(on_screen, (px1 // TILE).long() - tx0 + 1, 0)
    th = torch.where(on_screen, (py1 // TILE).long() - ty0 + 1, 0)
    counts = tw * th

    # Depth rank makes the sort key small and exact.
    order = torch.argsort(depth)
    rank = torch.empty_like(order)
    rank[order] = torch.arange(n, device=device)

    keys = []
    cum = torch.cumsum(counts, 0)
    total = int(cum[-1]) if n else 0
    g_all = torch.arange(n, device=device)
    # Slice the Gaussians so each slice expands to at most ~_PAIR_SLICE pairs.
    start_g = 0
    while start_g < n and total > 0:
        base = int(cum[start_g - 1]) if start_g > 0 else 0
        stop_g = int(torch.searchsorted(cum, base + _PAIR_SLICE, right=True))
        stop_g = max(stop_g, start_g + 1)
        stop_g = min(stop_g, n)
        sl = slice(start_g, stop_g)
        c = counts[sl]
        g = torch.repeat_interleave(g_all[sl], c)
        if g.numel():
            first = torch.cumsum(c, 0) - c
            local = torch.arange(g.numel(), device=device) - torch.repeat_interleave(first, c)
            w = tw[g]
            tx = tx0[g] + local % w
            ty = ty0[g] + local // w
            # Pixel-centre rectangle of the tile, clipped to the image.
            x0 = tx * TILE + 0.5
            x1 = torch.clamp(tx * TILE + (TILE - 0.5), max=width - 0.5)
            y0 = ty * TILE + 0.5
            y1 = torch.clamp(ty * TILE + (TILE - 0.5), max=height - 0.5)
            gmx, gmy = mx[g], my[g]
            qmin = _min_quad_over_rect(conic[g, 0], conic[g, 1], conic[g, 2], x0 - gmx, x1 - gmx, y0 - gmy, y1 - gmy)
            hit = qmin <= q_max[g]
            keys.append(((ty * tiles_x + tx) * n + rank[g])[hit])
        start_g = stop_g

    n_tiles = tiles_x * tiles_y
    if keys:
        key = torch.sort(torch.cat(keys)).values
        tile = key // max(n, 1)
        pair_gauss = order[key % max(n, 1)]
    else:
        tile = torch.zeros(0, dtype=torch.long, device=device)
        pair_gauss = tile
    tile_count = torch.bincount(tile, minlength=n_tiles)
    tile_end = torch.cumsum(tile_count, 0)
    return Bins(tiles_x, tiles_y, pair_gauss, tile_end - tile_count, tile_end)
