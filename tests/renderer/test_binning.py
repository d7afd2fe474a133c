"""Tile binning against brute force: every pixel a splat reaches puts it in that pixel's tile, tiles list their
splats front to back once each, and large boxes list only tiles their ellipse reaches."""

from __future__ import annotations

import pytest
import torch

from pvfx_mcp.renderer.binning import bin_gaussians
from pvfx_mcp.renderer.footprint import pixel_box

W, H = 67, 45  # not multiples of any tile edge


def _splats(n: int, seed: int):
    g = torch.Generator().manual_seed(seed)
    means = torch.rand(n, 2, generator=g) * torch.tensor([W + 20.0, H + 20.0]) - 10.0  # some off screen
    # sizes from sub-pixel to a third of the image, elongated and turned
    sig = torch.exp(torch.rand(n, 2, generator=g) * 3.5 - 1.0)
    ang = torch.rand(n, generator=g) * torch.pi
    c, s = torch.cos(ang), torch.sin(ang)
    sxx = c * c * sig[:, 0] ** 2 + s * s * sig[:, 1] ** 2 + 0.3
    syy = s * s * sig[:, 0] ** 2 + c * c * sig[:, 1] ** 2 + 0.3
    sxy = c * s * (sig[:, 0] ** 2 - sig[:, 1] ** 2)
    det = sxx * syy - sxy * sxy
    cov2d = torch.stack([sxx, sxy, syy], 1)
    conic = torch.stack([syy / det, -sxy / det, sxx / det], 1)
    opacity = 0.02 + 0.97 * torch.rand(n, generator=g)
    q_max = 2.0 * torch.log(opacity * 255.0)
    depth = torch.rand(n, generator=g) + 0.5
    return means, cov2d, conic, q_max, depth


def _q(means, conic, tile: int):
    """(n, tiles, pixels per tile) q at every pixel centre, grouped by tile (pixels beyond the image: inf)."""
    tx, ty = -(-W // tile), -(-H // tile)
    ys, xs = torch.meshgrid(torch.arange(ty * tile), torch.arange(tx * tile), indexing="ij")
    px = xs.reshape(ty, tile, tx, tile).permute(0, 2, 1, 3).reshape(tx * ty, -1).float() + 0.5
    py = ys.reshape(ty, tile, tx, tile).permute(0, 2, 1, 3).reshape(tx * ty, -1).float() + 0.5
    dx = px[None] - means[:, 0, None, None]
    dy = py[None] - means[:, 1, None, None]
    a, b, c = (conic[:, k, None, None] for k in range(3))
    q = a * dx * dx + 2 * b * dx * dy + c * dy * dy
    return torch.where((px < W) & (py < H), q, torch.inf)


def _rect_min_q(means, conic, tile: int):
    """(n, tiles) the least q over each tile's rectangle of pixel centres (in the image): a convex quadratic's
    minimum over a box is at the mean when inside, else on an edge where it is a 1-D parabola."""
    tx, ty = -(-W // tile), -(-H // tile)
    t = torch.arange(tx * ty)
    xa = (t % tx * tile).float() + 0.5
    ya = (t // tx * tile).float() + 0.5
    xb = torch.clamp(xa + tile - 1, max=W - 0.5)
    yb = torch.clamp(ya + tile - 1, max=H - 0.5)
    a, b, c = (conic[:, k, None] for k in range(3))
    mx, my = means[:, 0, None], means[:, 1, None]
    q = lambda dx, dy: a * dx * dx + 2 * b * dx * dy + c * dy * dy  # noqa: E731
    best = torch.where((mx >= xa) & (mx <= xb) & (my >= ya) & (my <= yb), 0.0, torch.inf)
    for x in (xa, xb):  # vertical edges: dy at the parabola's vertex, clamped to the edge
        dx = x - mx
        dy = torch.maximum(torch.minimum(-b * dx / c, yb - my), ya - my)
        best = torch.minimum(best, q(dx, dy))
    for y in (ya, yb):
        dy = y - my
        dx = torch.maximum(torch.minimum(-b * dy / a, xb - mx), xa - mx)
        best = torch.minimum(best, q(dx, dy))
    return best


@pytest.mark.parametrize("tile", [4, 8])
@pytest.mark.parametrize("seed", [0, 1])
def test_tiles_hold_every_splat_that_reaches_them_front_to_back(tile, seed):
    means, cov2d, conic, q_max, depth = _splats(400, seed)
    bins = bin_gaussians(means, cov2d, conic, q_max, depth, W, H, tile=tile)
    q = _q(means, conic, tile)  # (n, tiles, pix)
    reach = (q <= q_max[:, None, None]).any(2)  # (n, tiles): some pixel centre of the tile is visible
    listed = torch.zeros_like(reach)
    for t in range(bins.n_tiles):
        ids = bins.pair_gauss[bins.tile_start[t]:bins.tile_end[t]]
        assert ids.unique().numel() == ids.numel(), f"tile {t} lists a splat twice"
        assert bool((depth[ids][1:] >= depth[ids][:-1]).all()), f"tile {t} is not front to back"
        listed[ids, t] = True
    missed = reach & ~listed
    assert not bool(missed.any()), f"{int(missed.sum())} (splat, tile) pairs a pixel reaches are not listed"
    assert int(reach.sum()) > 400  # the case is not trivial: many splats span several tiles
    # Boxes over 2x2 tiles keep only the tiles whose pixel-centre rectangle their ellipse meets (to the spans'
    # rounding slack): a tile is never listed only to be tested and dropped.
    near = _rect_min_q(means, conic, tile) <= q_max[:, None] * 1.001 + 0.05
    x0, x1, y0, y1 = pixel_box(means, cov2d, q_max, W, H)
    tiles_w = x1.clamp_min(0).int() // tile - x0.int() // tile + 1
    tiles_h = y1.clamp_min(0).int() // tile - y0.int() // tile + 1
    large = ((tiles_w > 2) | (tiles_h > 2))[:, None]
    assert int((listed & large).sum()) > 100
    extra = listed & large & ~near
    assert not bool(extra.any()), f"{int(extra.sum())} pairs of large boxes list tiles their ellipse misses"
