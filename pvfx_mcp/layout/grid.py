"""A horizontal grid over the scene, height columns of point sets on it, and footprint sweeps.

The layout reasons in 2.5D: for each part of the scene (a support, an object)
and each grid cell, the lowest and highest Gaussian centre of that part in the
cell (a "column"). That is exact for what matters when things rest on things
(under a table top, beside a mug, legs from the floor up) and cheap: a few
arrays the size of the grid.

A ``Footprint`` is the set of cells an object covers, as integer offsets from
the cell of its pivot. Asking "does the object fit with its pivot in cell q"
for every q at once is a sweep of the footprint over a map: ``count_under``
(how many footprint cells are set) and ``reduce_under`` (max/min of a map
under the footprint).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import binary_dilation, correlate

CELLS_ALONG_DIAGONAL = 240  # about 1 cm on a 1.5 m x 1.9 m floor
MARGIN_CELLS = 8
MAX_CELLS = 512


@dataclass(frozen=True)
class Grid:
    origin: np.ndarray  # (2,) xy of the lower corner of cell (0, 0)
    cell: float  # cell edge, scene units
    shape: tuple[int, int]  # cells along x, along y

    @classmethod
    def covering(cls, xy: np.ndarray, cells_along_diagonal: int = CELLS_ALONG_DIAGONAL) -> "Grid":
        """A grid over the robust xy extent of ``xy`` (stray points beyond it are ignored)."""
        xy = np.asarray(xy, np.float64)
        if len(xy) >= 200:
            lo, hi = np.percentile(xy, 0.2, axis=0), np.percentile(xy, 99.8, axis=0)
        else:
            lo, hi = xy.min(axis=0), xy.max(axis=0)
        diag = float(np.hypot(*(hi - lo)))
        cell = max(diag / cells_along_diagonal, 1e-6)
        cell = max(cell, float(np.max(hi - lo)) / (MAX_CELLS - 2 * MARGIN_CELLS))
        shape = tuple(int(np.ceil((hi[i] - lo[i]) / cell)) + 2 * MARGIN_CELLS for i in range(2))
        return cls(origin=lo - MARGIN_CELLS * cell, cell=cell, shape=shape)

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]

    def cells_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ix, iy, inside) for points ``xy`` (N, 2); ix/iy are clipped where outside."""
        f = (np.asarray(xy, np.float64) - self.origin) / self.cell
        ix, iy = np.floor(f[:, 0]).astype(np.int64), np.floor(f[:, 1]).astype(np.int64)
        inside = (ix >= 0) & (iy >= 0) & (ix < self.shape[0]) & (iy < self.shape[1])
        return np.clip(ix, 0, self.shape[0] - 1), np.clip(iy, 0, self.shape[1] - 1), inside

    def center(self, ix, iy) -> np.ndarray:
        """xy of cell centres, (..., 2)."""
        return np.stack([self.origin[0] + (np.asarray(ix) + 0.5) * self.cell,
                         self.origin[1] + (np.asarray(iy) + 0.5) * self.cell], axis=-1)

    def cell_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """Centre coordinates of every cell, two (nx, ny) arrays."""
        xs = self.origin[0] + (np.arange(self.shape[0]) + 0.5) * self.cell
        ys = self.origin[1] + (np.arange(self.shape[1]) + 0.5) * self.cell
        return np.meshgrid(xs, ys, indexing="ij")

    def box_of(self, mask: np.ndarray) -> tuple[list[float], list[float]] | None:
        """xy bounds (cell edges) of the set cells of ``mask``."""
        ii, jj = np.nonzero(mask)
        if ii.size == 0:
            return None
        lo = self.origin + np.array([ii.min(), jj.min()]) * self.cell
        hi = self.origin + np.array([ii.max() + 1, jj.max() + 1]) * self.cell
        return lo.tolist(), hi.tolist()


@dataclass
class Columns:
    """Per cell, the lowest and highest z of a point set, over the window of cells it touches.

    ``lo`` is +inf and ``hi`` -inf where the set has no point; cells beyond the
    window read as empty. Windows keep many parts on a fine grid cheap.
    """

    i0: int
    j0: int
    lo: np.ndarray  # (wx, wy)
    hi: np.ndarray

    @classmethod
    def empty(cls) -> "Columns":
        return cls(0, 0, np.full((0, 0), np.inf), np.full((0, 0), -np.inf))

    @property
    def is_empty(self) -> bool:
        return not np.isfinite(self.lo).any()

    def at(self, ix: np.ndarray, iy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) at cells (ix, iy)."""
        wi, wj = np.asarray(ix) - self.i0, np.asarray(iy) - self.j0
        ok = (wi >= 0) & (wj >= 0) & (wi < self.lo.shape[0]) & (wj < self.lo.shape[1])
        lo = np.full(ok.shape, np.inf)
        hi = np.full(ok.shape, -np.inf)
        lo[ok] = self.lo[wi[ok], wj[ok]]
        hi[ok] = self.hi[wi[ok], wj[ok]]
        return lo, hi

    def window(self) -> tuple[slice, slice]:
        return slice(self.i0, self.i0 + self.lo.shape[0]), slice(self.j0, self.j0 + self.lo.shape[1])

    def full(self, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = np.full(shape, np.inf), np.full(shape, -np.inf)
        w = self.window()
        lo[w], hi[w] = self.lo, self.hi
        return lo, hi

    def widened(self, i0: int, j0: int, i1: int, j1: int) -> "Columns":
        """The same columns over a window that also spans cells [i0, i1) x [j0, j1)."""
        a0, b0 = min(self.i0, i0), min(self.j0, j0)
        if self.lo.size:
            a1, b1 = max(self.i0 + self.lo.shape[0], i1), max(self.j0 + self.lo.shape[1], j1)
        else:
            a1, b1 = i1, j1
        lo, hi = np.full((a1 - a0, b1 - b0), np.inf), np.full((a1 - a0, b1 - b0), -np.inf)
        if self.lo.size:
            lo[self.i0 - a0:self.i0 - a0 + self.lo.shape[0], self.j0 - b0:self.j0 - b0 + self.lo.shape[1]] = self.lo
            hi[self.i0 - a0:self.i0 - a0 + self.lo.shape[0], self.j0 - b0:self.j0 - b0 + self.lo.shape[1]] = self.hi
        return Columns(a0, b0, lo, hi)


def columns(grid: Grid, xyz: np.ndarray) -> Columns:
    """The columns of the points ``xyz`` (points beyond the grid are ignored)."""
    if not len(xyz):
        return Columns.empty()
    ix, iy, inside = grid.cells_of(xyz[:, :2])
    if not inside.any():
        return Columns.empty()
    ix, iy = ix[inside], iy[inside]
    z = np.asarray(xyz, np.float64)[inside, 2]
    i0, j0 = int(ix.min()), int(iy.min())
    wx, wy = int(ix.max()) - i0 + 1, int(iy.max()) - j0 + 1
    flat = (ix - i0) * wy + (iy - j0)
    lo = np.full(wx * wy, np.inf)
    hi = np.full(wx * wy, -np.inf)
    np.minimum.at(lo, flat, z)
    np.maximum.at(hi, flat, z)
    return Columns(i0, j0, lo.reshape(wx, wy), hi.reshape(wx, wy))


def occupancy(grid: Grid, xy: np.ndarray) -> np.ndarray:
    """Cells holding at least one of the points."""
    occ = np.zeros(grid.size, bool)
    if len(xy):
        ix, iy, inside = grid.cells_of(xy)
        occ[(ix * grid.shape[1] + iy)[inside]] = True
    return occ.reshape(grid.shape)


@dataclass(frozen=True)
class Footprint:
    """Cells an object covers, as offsets (di, dj) from its pivot's cell."""

    offsets: np.ndarray  # (K, 2) int
    kernel: np.ndarray  # (2R+1, 2R+1) bool, centre = the pivot's cell

    @classmethod
    def of_points(cls, grid: Grid, xy: np.ndarray, pivot_xy: np.ndarray) -> "Footprint":
        """The footprint of points ``xy`` around ``pivot_xy`` (its cell is the kernel's centre).

        A point at offset p from the pivot lands in the cell floor(p / cell + 0.5) away from the
        pivot's cell when the pivot sits at a cell centre, which is where placements put it.
        """
        rel = np.floor((np.asarray(xy, np.float64) - pivot_xy) / grid.cell + 0.5).astype(np.int64)
        offsets = np.unique(rel, axis=0) if len(rel) else np.zeros((1, 2), np.int64)
        return cls.from_offsets(offsets)

    @classmethod
    def from_offsets(cls, offsets: np.ndarray) -> "Footprint":
        offsets = np.asarray(offsets, np.int64).reshape(-1, 2)
        r = int(np.abs(offsets).max(initial=0))
        kernel = np.zeros((2 * r + 1, 2 * r + 1), bool)
        kernel[offsets[:, 0] + r, offsets[:, 1] + r] = True
        return cls(offsets=offsets, kernel=kernel)

    @property
    def radius(self) -> int:
        return (self.kernel.shape[0] - 1) // 2

    @property
    def area_cells(self) -> int:
        return int(len(self.offsets))

    def dilated(self, cells: int) -> "Footprint":
        """The footprint grown by ``cells`` in every direction (a clearance ring)."""
        if cells <= 0:
            return self
        r = self.radius + cells
        big = np.zeros((2 * r + 1, 2 * r + 1), bool)
        big[cells:cells + self.kernel.shape[0], cells:cells + self.kernel.shape[1]] = self.kernel
        big = binary_dilation(big, structure=np.ones((3, 3), bool), iterations=cells)
        ii, jj = np.nonzero(big)
        return Footprint.from_offsets(np.stack([ii - r, jj - r], axis=1))


def count_under(mask: np.ndarray, fp: Footprint, outside: bool = False) -> np.ndarray:
    """For every cell q, how many cells q + d (d in the footprint) are set in ``mask``.

    Cells beyond the grid count as ``outside``.
    """
    # correlate: out[q] = sum_d kernel[d + R] * in[q + d] (no flip, unlike convolve).
    return np.rint(correlate(mask.astype(np.float32), fp.kernel.astype(np.float32), mode="constant",
                             cval=float(outside))).astype(np.int64)


def reduce_under(values: np.ndarray, fp: Footprint, op, fill: float) -> np.ndarray:
    """For every cell q, op (np.maximum / np.minimum) of ``values[q + d]`` over the footprint."""
    r = fp.radius
    padded = np.pad(values, r, mode="constant", constant_values=fill)
    nx, ny = values.shape
    out = np.full(values.shape, fill, dtype=np.float64)
    for di, dj in fp.offsets:
        op(out, padded[r + di:r + di + nx, r + dj:r + dj + ny], out=out)
    return out
