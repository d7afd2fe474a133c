"""Everything but the moving object, as columns: what it can land on, bump into, or pass under.

``Obstacles.around(layout, entities, moving)`` takes every part's columns
with the moving Gaussians taken out, and the name to report for each part
(the most specific entity holding it).

Two questions are answered on it:

* ``drop_maps(z0)``: for an object whose top will be at most ``z0``, per cell,
  the highest thing entirely below z0 (where it would land, and whose it is),
  whether something spans z0 (a leg: blocked), and the lowest thing above
  (the ceiling).
* ``inside(xyz)``: for points, how deep each is inside another part's column
  (an overlap) and whose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pvfx_mcp.layout.entities import Entity
from pvfx_mcp.layout.grid import Columns, Grid
from pvfx_mcp.layout.scene_layout import SceneLayout


@dataclass
class DropMaps:
    z0: float
    land: np.ndarray  # (nx, ny) highest top entirely below z0, -inf where nothing
    land_part: np.ndarray  # (nx, ny) int, part index of that top, -1 where nothing
    straddle: np.ndarray  # (nx, ny) bool: something reaches from below z0 to above it
    ceiling: np.ndarray  # (nx, ny) lowest bottom of what lies above z0, +inf where nothing


@dataclass
class Obstacles:
    layout: SceneLayout
    parts: list[int]  # part indices
    cols: list[Columns]
    names: list[str]  # the entity name reported for each

    @classmethod
    def around(cls, layout: SceneLayout, entities: list[Entity], moving: np.ndarray | None,
               only: list[int] | None = None) -> "Obstacles":
        names = part_names(layout, entities)
        parts, cols, labels = [], [], []
        for k, part in enumerate(layout.parts):
            if only is not None and k not in only:
                continue
            c = layout.columns_without(part, moving)
            if c.is_empty:
                continue
            parts.append(k)
            cols.append(c)
            labels.append(names[k])
        return cls(layout, parts, cols, labels)

    @property
    def grid(self) -> Grid:
        return self.layout.grid

    def drop_maps(self, z0: float, tol: float) -> DropMaps:
        shape = self.grid.shape
        land = np.full(shape, -np.inf)
        land_part = np.full(shape, -1, np.int64)
        straddle = np.zeros(shape, bool)
        ceiling = np.full(shape, np.inf)
        for k, c in zip(self.parts, self.cols):
            w = c.window()
            occ = np.isfinite(c.lo)
            below = occ & (c.hi <= z0 + tol)
            above = occ & (c.lo >= z0 - tol) & ~below
            mid = occ & ~below & ~above
            lw, pw = land[w], land_part[w]
            up = below & (c.hi > lw)
            lw[up] = c.hi[up]
            pw[up] = k
            ceiling[w] = np.where(above, np.minimum(ceiling[w], c.lo), ceiling[w])
            straddle[w] |= mid
        return DropMaps(z0, land, land_part, straddle, ceiling)

    def top_map(self) -> tuple[np.ndarray, np.ndarray]:
        """Per cell the highest point of anything and the lowest: (hi, lo) over all parts."""
        shape = self.grid.shape
        hi, lo = np.full(shape, -np.inf), np.full(shape, np.inf)
        for c in self.cols:
            w = c.window()
            hi[w] = np.maximum(hi[w], c.hi)
            lo[w] = np.minimum(lo[w], c.lo)
        return hi, lo

    def inside(self, xyz: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
        """(depth, who) per point: how far inside the deepest part's column it is (0 if in none,
        counting only more than ``tol`` from the column's ends), and that part's index here (-1)."""
        xyz = np.asarray(xyz, np.float64)
        depth = np.zeros(len(xyz))
        who = np.full(len(xyz), -1, np.int64)
        if not len(xyz):
            return depth, who
        ix, iy, in_grid = self.grid.cells_of(xyz[:, :2])
        z = xyz[:, 2]
        for n, c in enumerate(self.cols):
            lo, hi = c.at(ix, iy)
            d = np.minimum(z - lo, hi - z) - tol
            d = np.where(in_grid & np.isfinite(lo), d, -np.inf)
            deeper = d > depth
            depth[deeper] = d[deeper]
            who[deeper] = n
        return depth, who


def part_names(layout: SceneLayout, entities: list[Entity]) -> list[str]:
    """For each part the most specific entity holding it (named ones before bare keys)."""
    names = [p.key for p in layout.parts]
    best: dict[int, tuple] = {}
    for e in entities:
        for k in e.parts:
            rank = (0 if e.named else 1, len(e.parts))
            if k not in best or rank < best[k]:
                best[k] = rank
                names[k] = e.name
    return names
