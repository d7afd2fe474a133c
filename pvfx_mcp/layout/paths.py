"""Paths over a level's free map: shortest (8-connected Dijkstra), then straightened into a few waypoints."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

_STEPS = ((1, 0, 1.0), (0, 1, 1.0), (1, 1, np.sqrt(2.0)), (1, -1, np.sqrt(2.0)))


class FreeGraph:
    """Shortest paths between free cells of a map (the cells where the object's pivot may be)."""

    def __init__(self, free: np.ndarray):
        self.free = free
        self.shape = free.shape
        nx, ny = free.shape
        rows, cols, weights = [], [], []
        flat = np.arange(nx * ny).reshape(nx, ny)
        for di, dj, w in _STEPS:
            # Pairs (i, j) -> (i + di, j + dj) with both cells on the grid.
            a = free[max(0, -di):nx - max(0, di), max(0, -dj):ny - max(0, dj)]
            b = free[max(0, di):nx + min(0, di), max(0, dj):ny + min(0, dj)]
            both = a & b
            ia = flat[max(0, -di):nx - max(0, di), max(0, -dj):ny - max(0, dj)][both]
            ib = flat[max(0, di):nx + min(0, di), max(0, dj):ny + min(0, dj)][both]
            rows += [ia, ib]
            cols += [ib, ia]
            weights += [np.full(ia.size, w)] * 2
        r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
        c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
        wt = np.concatenate(weights) if weights else np.zeros(0)
        self.graph = coo_matrix((wt, (r, c)), shape=(nx * ny, nx * ny)).tocsr()

    def from_cell(self, cell: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """(distance in cells, predecessor) from ``cell`` to every cell (inf where unreachable)."""
        start = cell[0] * self.shape[1] + cell[1]
        dist, pred = dijkstra(self.graph, directed=False, indices=start, return_predecessors=True)
        return dist.reshape(self.shape), pred

    def cells_to(self, pred: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
        ny = self.shape[1]
        s, g = start[0] * ny + start[1], goal[0] * ny + goal[1]
        out = [g]
        while out[-1] != s:
            p = int(pred[out[-1]])
            if p < 0:
                return []
            out.append(p)
        return [(int(c // ny), int(c % ny)) for c in reversed(out)]


def segment_clear(free: np.ndarray, a, b) -> bool:
    """Whether every cell a straight segment between cell centres a and b crosses is free."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    n = int(np.ceil(2 * np.max(np.abs(b - a)))) + 1
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    cells = np.rint(a + t * (b - a)).astype(np.int64)
    nx, ny = free.shape
    if (cells < 0).any() or (cells[:, 0] >= nx).any() or (cells[:, 1] >= ny).any():
        return False
    return bool(free[cells[:, 0], cells[:, 1]].all())


def straighten(free: np.ndarray, cells: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The fewest waypoints of a cell path joined by straight free segments (greedy line of sight)."""
    if len(cells) <= 2:
        return list(cells)
    out = [cells[0]]
    i = 0
    while i < len(cells) - 1:
        j = len(cells) - 1
        while j > i + 1 and not segment_clear(free, cells[i], cells[j]):
            j -= 1
        out.append(cells[j])
        i = j
    return out
