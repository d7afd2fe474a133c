"""Where an object can stand on one surface: a map over the grid of its pivot's possible cells.

An object with footprint F and height h stands with its pivot in cell q on
surface S when

* every cell of F (a support) or most of them and the pivot's (an object as
  surface) lands on S: dropped from z0 = S's top + h, the first thing it meets
  there is S;
* nothing in F grown by the clearance ring rises above where it rests (no
  neighbour closer than the gap), and nothing spans z0 there (a leg, a wall);
* whatever lies above z0 (a table top over the floor) is out of its way by
  construction.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pvfx_mcp.layout.entities import Entity
from pvfx_mcp.layout.grid import Footprint, count_under, reduce_under
from pvfx_mcp.layout.obstacles import DropMaps, Obstacles


@dataclass
class Level:
    surface: Entity
    footprint: Footprint = field(repr=False)
    ring: Footprint = field(repr=False)  # the footprint grown by the clearance gap
    height: float  # the object's height
    drops: DropMaps = field(repr=False)
    supported: np.ndarray = field(repr=False)  # (nx, ny) bool
    clear: np.ndarray = field(repr=False)  # (nx, ny) bool: no neighbour within the gap, nothing in the way
    rest_z: np.ndarray = field(repr=False)  # (nx, ny): the surface's height under the pivot
    surface_cells: np.ndarray = field(repr=False)  # (nx, ny) bool: cells whose first hit is the surface

    @property
    def free(self) -> np.ndarray:
        return self.supported & self.clear

    def sky_clear(self, up_to: float) -> np.ndarray:
        """Pivot cells over which the ring has nothing up to height ``up_to`` (to come down from above)."""
        ceiling = reduce_under(self.drops.ceiling, self.ring, np.minimum, fill=np.inf)
        return ceiling >= up_to


def stand_map(obstacles: Obstacles, surface: Entity, footprint: Footprint, ring: Footprint,
              height: float, tol: float) -> Level:
    layout = obstacles.layout
    grid = layout.grid
    parts = [layout.parts[k] for k in surface.parts]
    gx, gy = grid.cell_xy()
    if surface.kind == "support":
        part = parts[0]
        top = part.top_at(np.stack([gx, gy], axis=-1))
        fp_top = part.top_footprint
        z0 = float(top[fp_top].max()) + height + tol if fp_top.any() else height + tol
        drops = obstacles.drop_maps(z0, tol)
        cells = np.isin(drops.land_part, surface.parts) & (drops.land >= top - tol) & fp_top
        supported = count_under(cells, footprint) == footprint.area_cells
        rest_z = top
        # Heights over the (possibly tilted) plane: a neighbour counts by how far it rises above it.
        over = reduce_under(drops.land - top, ring, np.maximum, fill=-np.inf)
        clear_of_neighbours = over <= tol
    else:
        z_top = max(float(np.max(p.cols.hi, initial=-np.inf)) for p in parts)
        z0 = z_top + height + tol
        drops = obstacles.drop_maps(z0, tol)
        cells = np.isin(drops.land_part, surface.parts)
        supported = (2 * count_under(cells, footprint) >= footprint.area_cells) & cells
        rest_z = reduce_under(np.where(cells, drops.land, -np.inf), footprint, np.maximum, fill=-np.inf)
        clear_of_neighbours = reduce_under(drops.land, ring, np.maximum, fill=-np.inf) <= rest_z + tol
    spans = count_under(drops.straddle, ring, outside=True) > 0
    clear = clear_of_neighbours & ~spans
    return Level(surface=surface, footprint=footprint, ring=ring, height=height, drops=drops,
                 supported=supported, clear=clear, rest_z=rest_z, surface_cells=cells)
