"""Tile binning: which Gaussians touch which 8x8 tile, depth-sorted per tile.

Each Gaussian's opacity-aware ellipse (q <= q_max) gives a tile rectangle;
candidate (Gaussian, tile) pairs of boxes larger than 2x2 tiles are then
tested exactly: the minimum of the quadratic form over the tile's pixel-centre
rectangle must be <= q_max. Small boxes keep every tile (a missed corner tile
of a 2x2 box only costs the compositor a pair whose alpha is < 1/255 everywhere).

Gaussians are depth-sorted once and each owns counts[g] = box tiles
consecutive pair slots in that order. Small boxes (<= 2x2 tiles, the common
case) fill their slots with a fixed 4-wide expansion; larger ones use
repeat_interleave. Slots the ellipse misses get a sentinel tile id; one
stable sort by tile id (int16 keys) then gives every tile's list front to
back, with the sentinels at the end.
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
    """Expand the Gaussians ``sel`` (in depth order) into (gauss, local slot, tile x, tile y)."""
    c = counts.index_select(0, sel)
    g = torch.repeat_interleave(sel, c)
    first = torch.cumsum(c, 0) - c
    local = torch.arange(g.numel(), device=g.device, dtype=c.dtype) - torch.repeat_interleave(first, c)
    w = tw.index_select(0, g)
    return g, local, tx0.index_select(0, g) + local % w, ty0.index_select(0, g) + local // w


def _touches(txt, tyt, gmx, gmy, cg, qm, width: int, height: int):
    """Exact test: does the ellipse q <= qm reach a pixel centre of tile (txt, tyt)?"""
    x0 = txt * TILE + 0.5
    x1 = torch.clamp(txt * TILE + (TILE - 0.5), max=width - 0.5)
    y0 = tyt * TILE + 0.5
    y1 = torch.clamp(tyt * TILE + (TILE - 0.5), max=height - 0.5)
    return _min_quad_over_rect(cg[..., 0], cg[..., 1], cg[..., 2], x0 - gmx, x1 - gmx, y0 - gmy, y1 - gmy) <= qm


# Fixed-width slots for small boxes (<= 2x2 tiles, ~80% of Gaussians at 1M): slot s is tile (s % 2, s // 2).
_SLOT_X = (0, 1, 0, 1)
_SLOT_Y = (0, 0, 1, 1)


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

    # Sort the visible Gaussians by depth once; pairs are then laid out in depth order and
    # a STABLE sort by tile id alone (small ints) gives every tile's front-to-back list.
    # Per-Gaussian arrays are permuted into that order so every per-pair gather below
    # reads increasing addresses (random gathers over 1M rows cost ~5x more).
    vis = on_screen.nonzero().squeeze(1)
    # Depths are > 0 (near plane), and positive float32s order like their int32 bits: the integer
    # sort takes a radix path, ~5x faster than sorting floats.
    vis = vis.index_select(0, torch.sort(depth.index_select(0, vis).view(torch.int32), stable=True).indices)
    sel = lambda t: t.index_select(0, vis)  # noqa: E731
    px0, px1, py0, py1, mx, my, q_max = (sel(t) for t in (px0, px1, py0, py1, mx, my, q_max))
    conic = sel(conic)
    # Tile ranges in int32 (pixel bounds are non-negative integers here, so truncation is floor).
    tx0 = px0.int() // TILE
    ty0 = py0.int() // TILE
    tw = px1.int() // TILE - tx0 + 1
    th = py1.int() // TILE - ty0 + 1
    counts = tw * th
    nv = vis.numel()
    # Every Gaussian owns counts[g] consecutive pair slots, in depth order; a slot whose tile the
    # ellipse misses gets the sentinel tile id n_tiles (sorted to the end, then dropped).
    first = torch.cumsum(counts, 0, dtype=torch.int64) - counts
    total = int(first[-1] + counts[-1]) if nv else 0
    key_dtype = torch.int16 if n_tiles < 2**15 - 1 else torch.int32
    tile_buf = torch.empty(total + 1, dtype=torch.int32, device=device)  # last entry: dump for unused slots
    # gauss_buf holds the Projected row itself (not the depth rank): the final per-pair lookup is then
    # one gather instead of two (these writes read vis in increasing order, the final one at random).
    gauss_buf = torch.empty(total + 1, dtype=torch.int32, device=device)
    vis32 = vis.int()

    small = (tw <= 2) & (th <= 2)
    rows = small.nonzero().squeeze(1)
    if rows.numel():
        sx = torch.tensor(_SLOT_X, dtype=torch.int32, device=device)
        sy = torch.tensor(_SLOT_Y, dtype=torch.int32, device=device)
        tws, ths = tw.index_select(0, rows)[:, None], th.index_select(0, rows)[:, None]
        in_box = (sx < tws) & (sy < ths)  # (Ns, 4)
        txs = tx0.index_select(0, rows)[:, None] + sx
        tys = ty0.index_select(0, rows)[:, None] + sy
        tile = tys * tiles_x + txs
        # No exact test for small boxes: it would drop only ~6% of their pairs (a thin diagonal
        # ellipse missing a corner tile of a 2x2 box) but cost ~70 ms at 1M Gaussians. A pair the
        # ellipse misses has alpha < 1/255 at every pixel, so the compositor adds nothing for it.
        pos = torch.where(in_box, first.index_select(0, rows)[:, None] + (sy * tws + sx), total).reshape(-1)
        tile_buf.index_copy_(0, pos, tile.reshape(-1))
        gauss_buf.index_copy_(0, pos, vis32.index_select(0, rows)[:, None].expand(-1, 4).reshape(-1))
    rows = (~small).nonzero().squeeze(1)
    if rows.numel():
        g, local, tx, ty = _pairs_for(rows, tx0, ty0, tw, counts)
        # Exact test on every pair (boxes one tile wide, ~10% of these, pass it anyway): testing
        # them is cheaper than selecting the others out.
        hit = _touches(tx, ty, mx.index_select(0, g), my.index_select(0, g), conic.index_select(0, g),
                       q_max.index_select(0, g), width, height)
        tile = torch.where(hit, ty * tiles_x + tx, n_tiles).int()
        pos = first.index_select(0, g) + local
        tile_buf.index_copy_(0, pos, tile)
        gauss_buf.index_copy_(0, pos, vis32.index_select(0, g))
    # Slots are in depth order; a stable sort by tile id keeps that order within each tile.
    tile_buf = tile_buf[:total]
    perm = torch.sort(tile_buf.to(key_dtype), stable=True).indices
    tile_count = torch.bincount(tile_buf, minlength=n_tiles + 1)[:n_tiles]
    n_pairs = int(tile_count.sum())
    pair_gauss = gauss_buf.index_select(0, perm[:n_pairs]).long()
    tile_end = torch.cumsum(tile_count, 0)
    return Bins(tiles_x, tiles_y, pair_gauss, tile_end - tile_count, tile_end)
