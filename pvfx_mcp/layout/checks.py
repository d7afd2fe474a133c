"""The scene side of the placement constraints (``stays_on``, ``no_overlap``) for one animated selection.

``PlacementContext`` is what ``animation.constraints`` calls: it resolves the
names in a constraint and measures points (the selection at a sampled time)
against the rest of the scene, with the same columns and tolerances the
placement itself used, so a pose ``place_object`` returned passes them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.layout.contacts import contact_tolerance
from pvfx_mcp.layout.entities import Entity, find_entity
from pvfx_mcp.layout.obstacles import Obstacles
from pvfx_mcp.layout.scene_layout import SceneLayout


# Share of an object's Gaussians allowed inside others: a capture's base Gaussians poke a little
# into what it stands on (0.2% for the tarot box on its mat); a real collision is far more.
OVERLAP_SHARE = 0.005


def overlap_tolerance(layout: SceneLayout) -> float:
    """Points closer than this to the end of another object's column do not count as inside it."""
    return 0.5 * layout.grid.cell


@dataclass
class Overlap:
    share: float  # of the points, inside something else
    depth: float  # the deepest, scene units
    names: list[str]  # what they are inside


class PlacementContext:
    def __init__(self, layout: SceneLayout, entities: list[Entity], selection: np.ndarray, units: str = "scene units"):
        self.layout = layout
        self.entities = entities
        self.selection = np.asarray(selection, bool)
        self.units = units
        self._obstacles: dict[tuple, Obstacles] = {}

    @property
    def support_map(self):
        """The scene's supports as height maps (``layout.support_map``; None without supports)."""
        from pvfx_mcp.layout.support_map import support_map_of

        return support_map_of(self.layout)

    @property
    def contact_tolerance(self) -> float:
        return contact_tolerance(self.layout)

    @property
    def overlap_tolerance(self) -> float:
        return overlap_tolerance(self.layout)

    def entity(self, name: str) -> Entity:
        e = find_entity(self.entities, name)
        if e is None:
            known = ", ".join(x.name for x in self.entities) or "none"
            raise InvalidArgument(f"no object or support {name!r} in this scene (known: {known})")
        if (e.mask & self.selection).sum() > 0.5 * e.mask.sum():
            raise InvalidArgument(f"{name!r} is (mostly) the animated selection itself")
        return e

    def surface_gap(self, xyz: np.ndarray, name: str) -> tuple[float, float]:
        """(gap, share off): the lowest point's height over the surface under it (negative: sunk into
        it), and the share of points not over the surface at all (hanging off its edge)."""
        e = self.entity(name)
        p = np.asarray(xyz, np.float64)
        grid = self.layout.grid
        ix, iy, inside = grid.cells_of(p[:, :2])
        over = np.zeros(len(p), bool)
        d = np.full(len(p), np.inf)
        for k in e.parts:
            part = self.layout.parts[k]
            if part.kind == "support":
                on = inside & part.top_footprint[ix, iy]
                dk = p[:, 2] - part.top_at(p[:, :2])
            else:
                lo, hi = part.cols.at(ix, iy)
                on = inside & np.isfinite(lo)
                # Above the column: its height over the top; within it: touching; below: how far under.
                dk = np.where(p[:, 2] >= hi, p[:, 2] - hi, np.where(p[:, 2] >= lo, 0.0, p[:, 2] - lo))
            d = np.where(on, np.minimum(d, dk), d)
            over |= on
        if not over.any():
            return float("inf"), 1.0
        # The object's base: points near its lowest height over the surface decide the gap.
        return float(d[over].min()), float(1.0 - over.mean())

    def overlap(self, xyz: np.ndarray, names: list[str] | None = None, ignore: list[str] | None = None) -> Overlap:
        key = (tuple(names) if names else None, tuple(ignore or ()))
        if key not in self._obstacles:
            only = None
            if names:
                only = sorted({k for n in names for k in self.entity(n).parts})
            skip = {k for n in (ignore or []) for k in self.entity(n).parts}
            if skip:
                base = only if only is not None else list(range(len(self.layout.parts)))
                only = [k for k in base if k not in skip]
            self._obstacles[key] = Obstacles.around(self.layout, self.entities, self.selection, only=only)
        obs = self._obstacles[key]
        depth, who = obs.inside(np.asarray(xyz, np.float64), self.overlap_tolerance)
        hit = depth > 0
        return Overlap(share=float(hit.mean()) if len(hit) else 0.0,
                       depth=float((depth[hit] + self.overlap_tolerance).max()) if hit.any() else 0.0,
                       names=sorted({obs.names[int(k)] for k in np.unique(who[hit])}))
