"""Tile binning: which splats touch which tile (4x4 or 8x8 pixels), depth-sorted per tile.

Each splat's opacity-aware ellipse (q <= q_max) gives a pixel box, cut into
rows of tiles. Boxes of at most 2x2 tiles (the common case) keep every tile of
their rows (a missed corner tile only costs the compositor a pair whose alpha is
< 1/255 everywhere: exact spans for them removed 1-6% of the pairs and gained
nothing). Rows of larger boxes keep exactly the tiles the ellipse reaches
(``footprint.band_x_span`` over the row's pixel-centre band), so no pair is
generated only to be tested and dropped.

Splats come front to back and own consecutive rows in that order, so the rows
expand into pairs already in depth order (no scatter); one stable sort by tile
id (int16 keys) then gives every tile's list front to back.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .footprint import band_x_span, pixel_box

TILE = 8  # the default tile edge (pixels)
TILES = (4, 8)  # the edges ``choose_tile`` picks from
SMALL_SPLAT_PX = 10.0  # median box edge under which 4-px tiles pay (``choose_tile``)


@dataclass
class Bins:
    tiles_x: int
    tiles_y: int
    pair_gauss: torch.Tensor  # (M,) int64 row into the splats, sorted by (tile, depth)
    tile_start: torch.Tensor  # (T,) int64
    tile_end: torch.Tensor  # (T,) int64
    tile: int = TILE  # tile edge in pixels

    @property
    def n_tiles(self) -> int:
        return self.tiles_x * self.tiles_y

    def pair_tiles(self) -> torch.Tensor:
        """(M,) the tile of every pair (pairs are grouped by tile)."""
        counts = self.tile_end - self.tile_start
        return torch.repeat_interleave(torch.arange(self.n_tiles, device=counts.device), counts)


def tile_grid(width: int, height: int, tile: int = TILE) -> tuple[int, int]:
    return (width + tile - 1) // tile, (height + tile - 1) // tile


def choose_tile(cov2d: torch.Tensor, q_max: torch.Tensor, sample: int = 65_536) -> int:
    """The tile edge for these splats: 4 px when the median splat's box is under ``SMALL_SPLAT_PX``, else 8.

    Compositing evaluates every pixel of a tile for every splat in its list, so a sub-tile splat wastes
    most of an 8x8 tile's evaluations (a large scene at preview size: 2x faster at 4 px), while big splats
    make ~4x the pairs on 4-px tiles, and binning them costs more than it saves (1M random Gaussians:
    2x slower). Measured on plant and playbot at 256 and 512 px, the 3M tiled scene and 1M random
    Gaussians (``benchmarks/bench_render.py``); a strided sample of the splats decides.
    """
    n = cov2d.shape[0]
    if n == 0:
        return TILE
    step = max(1, n // sample)
    box = 2.0 * torch.sqrt(q_max[::step, None] * cov2d[::step][:, [0, 2]]).amax(1)
    return 4 if float(box.median()) < SMALL_SPLAT_PX else 8


def bin_gaussians(means2d, cov2d, conic, q_max, depth, width: int, height: int, presorted: bool = False,
                  tile: int | None = None) -> Bins:
    """Tile lists for splats; ``presorted``: the rows are already front to back (``Splats``); ``tile``: the
    tile edge (None: ``choose_tile``)."""
    tile = choose_tile(cov2d, q_max) if tile is None else tile
    if presorted:
        return _bin_sorted(means2d, cov2d, conic, q_max, width, height, tile)
    # Depths are > 0 (near plane), and positive float32s order like their int32 bits: an integer sort.
    order = torch.sort(depth.view(torch.int32)).indices
    pick = lambda t: t.index_select(0, order)  # noqa: E731
    bins = _bin_sorted(pick(means2d), pick(cov2d), pick(conic), pick(q_max), width, height, tile)
    bins.pair_gauss = order.index_select(0, bins.pair_gauss)
    return bins


def _bin_sorted(means2d, cov2d, conic, q_max, width: int, height: int, tile: int) -> Bins:
    device = means2d.device
    tiles_x, tiles_y = tile_grid(width, height, tile)
    n_tiles = tiles_x * tiles_y
    nv = means2d.shape[0]
    px0, px1, py0, py1 = pixel_box(means2d, cov2d, q_max, width, height)
    on = (px1 >= px0) & (py1 >= py0)
    # Tile ranges in int32 over every splat (pixel bounds of visible splats are non-negative integers, so
    # truncation is floor; splats off screen get no rows).
    tx0 = px0.int() // tile
    ty0 = py0.int() // tile
    tx1 = px1.clamp_min(0).int() // tile
    tw = tx1 - tx0 + 1
    th = torch.where(on, py1.clamp_min(0).int() // tile - ty0 + 1, 0)
    small = on & (tw <= 2) & (th <= 2)
    # Splat g owns th[g] consecutive rows of tiles, front to back; each row is (first tile, tile count).
    row_first = torch.cumsum(th, 0, dtype=torch.int32) - th
    n_rows = int(row_first[-1] + th[-1]) if nv else 0
    row_tile = torch.empty(n_rows + 1, dtype=torch.int32, device=device)  # last entry: dump for unused rows
    row_cnt = torch.zeros(n_rows + 1, dtype=torch.int32, device=device)
    base = ty0 * tiles_x + tx0
    for sy in (0, 1):  # a small box keeps its whole row: two 1-D passes over every splat, no gathers
        slot = torch.where(small & (th > sy), row_first + sy, n_rows).long()
        row_tile.index_copy_(0, slot, base + sy * tiles_x)
        row_cnt.index_copy_(0, slot, tw)
    large = (on & ~small).nonzero().squeeze(1)
    if large.numel():
        _large_rows(large, row_first, row_tile, row_cnt, tx0, tx1, ty0, th, means2d, cov2d, conic, q_max,
                    tiles_x, width, height, tile)
    row_tile, row_cnt = row_tile[:n_rows], row_cnt[:n_rows]
    # Pair p of a row is tile (row's first tile) + (p - row's first pair): rows in splat order give the
    # pairs front to back, with no scatter.
    row_splat = torch.repeat_interleave(torch.arange(nv, dtype=torch.int32, device=device), th.long())
    pair_first = torch.cumsum(row_cnt, 0, dtype=torch.int32) - row_cnt
    pair_row = torch.repeat_interleave(row_cnt.long())
    total = pair_row.numel()
    pair_tile = (row_tile - pair_first).index_select(0, pair_row) \
        + torch.arange(total, dtype=torch.int32, device=device)
    pair_splat = row_splat.index_select(0, pair_row)
    # Pairs are in depth order; a stable sort by tile id keeps that order within each tile.
    key_dtype = torch.int16 if n_tiles < 2**15 - 1 else torch.int32
    perm = torch.sort(pair_tile.to(key_dtype), stable=True).indices
    tile_count = torch.bincount(pair_tile, minlength=n_tiles)[:n_tiles]
    pair_gauss = pair_splat.index_select(0, perm).long()
    tile_end = torch.cumsum(tile_count, 0)
    return Bins(tiles_x, tiles_y, pair_gauss, tile_end - tile_count, tile_end, tile)


def _large_rows(large, row_first, row_tile, row_cnt, tx0, tx1, ty0, th, means2d, cov2d, conic, q_max,
                tiles_x: int, width: int, height: int, tile: int) -> None:
    """Write the rows of the large boxes ``large`` (splat rows) into ``row_tile`` / ``row_cnt``: each row keeps
    exactly the tiles the ellipse reaches over the row's band of pixel centres."""
    device = large.device
    n_r = th.index_select(0, large).long()
    g = torch.repeat_interleave(n_r)  # position in ``large`` of every row
    local = (torch.arange(g.numel(), device=device) - (torch.cumsum(n_r, 0) - n_r).index_select(0, g)).int()
    src = large.index_select(0, g)
    # One gather of packed fields, not one per field.
    mx, my, a, b, c, sxx, sxy, syy, qm = torch.cat([means2d, conic, cov2d, q_max[:, None]], 1) \
        .index_select(0, src).unbind(1)
    ty = ty0.index_select(0, src) + local
    band0 = (ty * tile).float() + 0.5 - my
    band1 = torch.clamp((ty * tile).float() + (tile - 0.5), max=height - 0.5) - my
    lo, hi = band_x_span(a, b, c, qm, syy, sxy, sxx, band0, band1)
    # A tile's pixel centres span [T tx + 0.5, T tx + T - 0.5]: it meets [x_lo, x_hi] for these tx. The span is
    # cut to the image's pixel centres first: past the edge a row could name a tile it only reaches outside.
    x_lo = torch.clamp(mx + lo, min=0.5)
    x_hi = torch.clamp(mx + hi, max=width - 0.5)
    # (The box's own tiles bound it too: the spans' slack can reach one pixel centre past the box.)
    txs = torch.maximum(torch.ceil((x_lo - (tile - 0.5)) / tile).int(), tx0.index_select(0, src))
    txe = torch.minimum(torch.floor((x_hi - 0.5) / tile).int(), tx1.index_select(0, src))
    slot = row_first.index_select(0, src).long() + local
    row_tile.index_copy_(0, slot, ty * tiles_x + txs)
    # (x_lo > x_hi: the band misses the ellipse, or meets it only outside the image; the tile formulas alone
    # could still give one tile there)
    row_cnt.index_copy_(0, slot, torch.where(x_lo <= x_hi, txe - txs + 1, 0).clamp_min(0))


def bin_splats(splats, width: int, height: int, tile: int | None = None) -> Bins:
    """Tile lists for depth-sorted ``Splats`` (``tile``: the edge, None: ``choose_tile``)."""
    return bin_gaussians(splats.means2d, splats.cov2d, splats.conic, splats.q_max, splats.depth, width, height,
                         presorted=True, tile=tile)
