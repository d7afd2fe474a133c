"""Tile binning: which Gaussians touch which 8x8 tile, depth-sorted per tile.

Each Gaussian's opacity-aware ellipse (q <= q_max) gives a tile rectangle;
every candidate (Gaussian, tile) pair is then tested exactly: the minimum of
the quadratic form over the tile's pixel-centre rectangle must be <= q_max.
Gaussians are depth-sorted once; pairs generated in that order and stably
sorted by tile id (int16 keys) give every tile's list front to back.
Boxes one tile wide or high skip the exact test (the ellipse touches every
tile of such a box).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

TILE = 8


@dataclass
class Bins:
    tiles_x: int
    tiles_y: int
    pair_gauss: torch.Tensor  # (M,) int64 row into Projected, sorted by (tile, depth)
    tile_start: torch.Tensor  # (T,) int64
    tile_end: torch.Tensor  # (T,) int64


def _quad(a, b, c, dx, dy):
    return a * dx * dx + 2 * b * dx * dy + c * dy * dy


def _edge_min(a, b, c, X, y0, y1):
    """min over dy in [y0, y1] of q(X, dy) (q convex in dy: clamp the stationary point)."""
    dy = torch.maximum(torch.minimum(-b * X / c, y1), y0)
    return _quad(a, b, c, X, dy)


def _min_quad_over_rect(a, b, c, dx0, dx1, dy0, dy1):
    """Exact min of a dx^2 + 2b dx dy + c dy^2 (positive definite) over a rectangle.

    The segment from the mean to any rectangle point enters through an edge facing
    the mean, and q is smaller there (convexity, q(mean) = 0), so the minimum lies on
    the facing edges. Clamping 0 into [d0, d1] picks the facing vertical edge (or the
    line through the mean when it is within the x range, which is inside the
    rectangle and harmless), likewise horizontally: two edge minima instead of four,
    and a mean inside the rectangle gives 0.
    """
    X = torch.clamp(torch.zeros_like(dx0), dx0, dx1)
    Y = torch.clamp(torch.zeros_like(dy0), dy0, dy1)
    return torch.minimum(_edge_min(a, b, c, X, dy0, dy1), _edge_min(c, b, a, Y, dx0, dx1))


def _pairs_for(sel, tx0, ty0, tw, counts):
    """Expand the Gaussians ``sel`` (in depth order) into (gauss, tile x, tile y) triples."""
    c = counts.index_select(0, sel)
    g = torch.repeat_interleave(sel, c)
    first = torch.cumsum(c, 0) - c
    local = torch.arange(g.numel(), device=g.device) - torch.repeat_interleave(first, c)
    w = tw.index_select(0, g)
    return g, tx0.index_select(0, g) + local % w, ty0.index_select(0, g) + local // w


def bin_gaussians(means2d, cov2d, conic, q_max, depth, width: int, height: int) -> Bins:
    device = means2d.device
    tiles_x = (width + TILE - 1) // TILE
    tiles_y = (height + TILE - 1) // TILE
    n_tiles = tiles_x * tiles_y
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

    # Sort the visible Gaussians by depth once; pairs are then generated in depth order and
    # a STABLE sort by tile id alone (small ints) gives every tile's front-to-back list.
    # Per-Gaussian arrays are permuted into that order so every per-pair gather below
    # reads increasing addresses (random gathers over 1M rows cost ~5x more).
    vis = on_screen.nonzero().squeeze(1)
    vis = vis.index_select(0, torch.argsort(depth.index_select(0, vis)))
    sel = lambda t: t.index_select(0, vis)  # noqa: E731
    px0, px1, py0, py1, mx, my, q_max = (sel(t) for t in (px0, px1, py0, py1, mx, my, q_max))
    conic = sel(conic)
    tx0 = (px0 // TILE).long()
    ty0 = (py0 // TILE).long()
    tw = (px1 // TILE).long() - tx0 + 1
    th = (py1 // TILE).long() - ty0 + 1
    counts = tw * th
    nv = vis.numel()

    # A Gaussian whose box spans one tile row or column touches every tile of it (the
    # ellipse touches all four sides of its box); only boxes >= 2x2 tiles need the exact test.
    g, tx, ty = _pairs_for(torch.arange(nv, device=device), tx0, ty0, tw, counts)
    test = ((tw > 1) & (th > 1)).index_select(0, g).nonzero().squeeze(1)
    if test.numel():
        gt = g.index_select(0, test)
        txt, tyt = tx.index_select(0, test), ty.index_select(0, test)
        gmx, gmy = mx.index_select(0, gt), my.index_select(0, gt)
        x0 = txt * TILE + 0.5
        x1 = torch.clamp(txt * TILE + (TILE - 0.5), max=width - 0.5)
        y0 = tyt * TILE + 0.5
        y1 = torch.clamp(tyt * TILE + (TILE - 0.5), max=height - 0.5)
        cg = conic.index_select(0, gt)
        qmin = _min_quad_over_rect(cg[:, 0], cg[:, 1], cg[:, 2], x0 - gmx, x1 - gmx, y0 - gmy, y1 - gmy)
        miss = test.masked_select(qmin > q_max.index_select(0, gt))
        if miss.numel():
            keep = torch.ones(g.numel(), dtype=torch.bool, device=device)
            keep[miss] = False
            kept = keep.nonzero().squeeze(1)
            g, tx, ty = g.index_select(0, kept), tx.index_select(0, kept), ty.index_select(0, kept)
    # Pairs are in depth order (g = depth rank); a stable sort by tile id keeps it within each tile.
    tile = ty * tiles_x + tx
    key_dtype = torch.int16 if n_tiles < 2**15 else torch.int32
    perm = torch.sort(tile.to(key_dtype), stable=True).indices
    pair_gauss = vis.index_select(0, g.index_select(0, perm))
    tile_count = torch.bincount(tile, minlength=n_tiles)
    tile_end = torch.cumsum(tile_count, 0)
    return Bins(tiles_x, tiles_y, pair_gauss, tile_end - tile_count, tile_end)
