"""The grid sweeps every placement rests on: footprint offsets go the way they say."""

from __future__ import annotations

import numpy as np

from pvfx_mcp.layout.grid import Columns, Footprint, Grid, columns, count_under, reduce_under


def test_sweeps_follow_asymmetric_footprints():
    fp = Footprint.from_offsets(np.array([[0, 0], [2, 0], [0, 1]]))  # lopsided on purpose
    m = np.zeros((8, 8), bool)
    m[5, 3] = True
    counts = count_under(m, fp)
    # q sees m[q + d] for d in the footprint: q = (5,3), (3,3), (5,2) each see the one set cell.
    assert set(zip(*np.nonzero(counts))) == {(5, 3), (3, 3), (5, 2)}
    values = np.zeros((8, 8))
    values[5, 3] = 7.0
    top = reduce_under(values, fp, np.maximum, fill=-np.inf)
    assert set(zip(*np.nonzero(top == 7.0))) == {(5, 3), (3, 3), (5, 2)}
    # Beyond the grid counts as `outside`.
    assert count_under(np.zeros((8, 8), bool), fp, outside=True)[7, 7] == 2


def test_footprint_of_points_matches_where_a_placement_puts_them():
    grid = Grid(origin=np.array([0.0, 0.0]), cell=0.1, shape=(20, 20))
    pts = np.array([[0.53, 0.51], [0.71, 0.52], [0.55, 0.78]])
    pivot = np.array([0.62, 0.64])
    fp = Footprint.of_points(grid, pts, pivot)
    q = (4, 9)  # put the pivot at this cell's centre: the moved points land in q + offsets
    moved = pts - pivot + grid.center(*q)
    ix, iy, _ = grid.cells_of(moved)
    assert set(zip(ix.tolist(), iy.tolist())) == {(q[0] + a, q[1] + b) for a, b in fp.offsets.tolist()}
    ring = fp.dilated(1)
    assert ring.area_cells > fp.area_cells and set(map(tuple, fp.offsets.tolist())) <= set(map(tuple, ring.offsets.tolist()))


def test_columns_keep_lowest_and_highest_per_cell():
    grid = Grid(origin=np.array([0.0, 0.0]), cell=1.0, shape=(4, 4))
    cols = columns(grid, np.array([[1.5, 1.5, 0.2], [1.4, 1.2, 0.9], [2.5, 3.5, 0.5], [9.0, 9.0, 1.0]]))
    lo, hi = cols.full(grid.shape)
    assert lo[1, 1] == 0.2 and hi[1, 1] == 0.9 and lo[2, 3] == hi[2, 3] == 0.5
    assert np.isinf(lo[0, 0]) and np.isinf(lo[3, 3])  # empty, and the stray point beyond the grid is ignored
    assert Columns.empty().is_empty
