"""Tile binning: which splats touch which tile (4x4 or 8x8 pixels), depth-sorted per tile.

Each splat's opacity-aware ellipse (q <= q_max) gives a pixel box. Boxes of at
most 2x2 tiles (the common case) keep every tile of their box through a fixed
4-wide slot expansion (a missed corner tile only costs the compositor a pair
whose alpha is < 1/255 everywhere). Larger boxes are cut into rows of tiles and
each row keeps exactly the tiles the ellipse reaches (``footprint.band_x_span``
over the row's pixel-centre band), so no pair is generated only to be tested
and dropped.

Splats come front to back and each owns counts[g] consecutive pair slots in
that order; one stable sort by tile id (int16 keys) then gives every tile's
list front to back.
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


# Fixed-width slots for small boxes (<= 2x2 tiles, ~80% of splats at 1M): slot s is tile (s % 2, s // 2).
_SLOT_X = (0, 1, 0, 1)
_SLOT_Y = (0, 0, 1, 1)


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


def _large_rows(rows, tx0, tx1, ty0, th, mx, my, conic, cov2d, q_max, tiles_x: int, height: int, tile: int):
    """Rows of tiles of the large boxes ``rows``: (splat position in ``rows``, first tile id, tile count)."""
    n_rows = th.index_select(0, rows).long()
    g = torch.repeat_interleave(torch.arange(rows.numel(), device=rows.device), n_rows)
    first = torch.cumsum(n_rows, 0) - n_rows
    local = torch.arange(g.numel(), device=rows.device) - first.index_select(0, g)
    src = rows.index_select(0, g)
    pick = lambda t: t.index_select(0, src)  # noqa: E731
    ty = pick(ty0) + local.int()
    gmx, gmy = pick(mx), pick(my)
    band0 = (ty * tile).float() + 0.5 - gmy
    band1 = torch.clamp((ty * tile).float() + (tile - 0.5), max=height - 0.5) - gmy
    cg, sg = conic.index_select(0, src), cov2d.index_select(0, src)
    lo, hi = band_x_span(cg[:, 0], cg[:, 1], cg[:, 2], pick(q_max), sg[:, 2], sg[:, 1], sg[:, 0], band0, band1)
    # A tile's pixel centres span [T tx + 0.5, T tx + T - 0.5]: it meets [x_lo, x_hi] for these tx.
    txs = torch.maximum(torch.ceil((gmx + lo - (tile - 0.5)) / tile).int(), pick(tx0))
    txe = torch.minimum(torch.floor((gmx + hi - 0.5) / tile).int(), pick(tx1))
    cnt = (txe - txs + 1).clamp_min(0)
    return g, ty * tiles_x + txs, cnt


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
    # Tile ranges in int32 over every row (pixel bounds of visible rows are non-negative integers, so
    # truncation is floor; rows off screen get no slots). 1-D ops over all rows, no gathers.
    tx0 = px0.int() // tile
    ty0 = py0.int() // tile
    tx1 = px1.clamp_min(0).int() // tile
    tw = tx1 - tx0 + 1
    th = py1.clamp_min(0).int() // tile - ty0 + 1
    small = on & (tw <= 2) & (th <= 2)
    counts = torch.where(on, tw * th, 0).long()
    large_rows = (on & ~small).nonzero().squeeze(1)
    if large_rows.numel():
        g_row, tile_row, cnt_row = _large_rows(large_rows, tx0, tx1, ty0, th, means2d[:, 0], means2d[:, 1], conic,
                                               cov2d, q_max, tiles_x, height, tile)
        cnt_large = torch.zeros(large_rows.numel(), dtype=torch.long, device=device)
        cnt_large.index_add_(0, g_row, cnt_row.long())
        counts.index_copy_(0, large_rows, cnt_large)
    # Every splat owns counts[g] consecutive slots, front to back.
    first = torch.cumsum(counts, 0) - counts
    total = int(first[-1] + counts[-1]) if nv else 0
    tile_buf = torch.empty(total + 1, dtype=torch.int32, device=device)  # last entry: dump for unused slots
    # gauss_buf holds the splat row itself: the final lookup is then one gather.
    gauss_buf = torch.empty(total + 1, dtype=torch.int32, device=device)

    if bool(small.any()):
        # Slot s of a small box is tile (s % 2, s // 2) from its corner: four 1-D passes over every row.
        base = ty0 * tiles_x + tx0
        rows32 = torch.arange(nv, dtype=torch.int32, device=device)
        pos_parts, tile_parts = [], []
        for sx, sy in zip(_SLOT_X, _SLOT_Y):
            use = small & (tw > sx) & (th > sy)
            pos_parts.append(torch.where(use, first + (sy * tw + sx), total))
            tile_parts.append(base + (sy * tiles_x + sx))
        pos = torch.cat(pos_parts)
        tile_buf.index_copy_(0, pos, torch.cat(tile_parts))
        gauss_buf.index_copy_(0, pos, rows32.repeat(4))
    if large_rows.numel():
        # Pair p of row r: tile tile_row[r] + k and slot slot_row[r] + k, k = p - (first pair of r).
        pair_first = torch.cumsum(cnt_row.long(), 0) - cnt_row
        splat_first = torch.cumsum(cnt_large, 0) - cnt_large  # first pair of each large splat
        slot_row = first.index_select(0, large_rows).index_select(0, g_row) + pair_first \
            - splat_first.index_select(0, g_row)
        packed = torch.stack([pair_first, tile_row.long(), slot_row, large_rows.index_select(0, g_row)], 1)
        r = torch.repeat_interleave(torch.arange(cnt_row.numel(), device=device), cnt_row.long())
        pr = packed.index_select(0, r)
        k = torch.arange(r.numel(), device=device) - pr[:, 0]
        pos = pr[:, 2] + k
        tile_buf.index_copy_(0, pos, (pr[:, 1] + k).int())
        gauss_buf.index_copy_(0, pos, pr[:, 3].int())
    # Slots are in depth order; a stable sort by tile id keeps that order within each tile.
    tile_buf = tile_buf[:total]
    key_dtype = torch.int16 if n_tiles < 2**15 - 1 else torch.int32
    perm = torch.sort(tile_buf.to(key_dtype), stable=True).indices
    tile_count = torch.bincount(tile_buf, minlength=n_tiles)[:n_tiles]
    pair_gauss = gauss_buf.index_select(0, perm).long()
    tile_end = torch.cumsum(tile_count, 0)
    return Bins(tiles_x, tiles_y, pair_gauss, tile_end - tile_count, tile_end, tile)


def bin_splats(splats, width: int, height: int, tile: int | None = None) -> Bins:
    """Tile lists for depth-sorted ``Splats`` (``tile``: the edge, None: ``choose_tile``)."""
    return bin_gaussians(splats.means2d, splats.cov2d, splats.conic, splats.q_max, splats.depth, width, height,
                         presorted=True, tile=tile)
