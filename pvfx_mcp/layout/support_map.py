"""The scene's supports as stacked height maps: what field code lands on, and what contact checks measure.

One level per support (lowest first): its top face's height over the cells of
its top footprint, the scene's bottom elsewhere. The lowest support, when it is
the scene's floor (its top within a few cells of the lowest solid Gaussians), is
extended over the whole grid: debris that flies past the captured patch of floor
still lands on it. Field code reads the maps as ``ctx.support_tops`` /
``ctx.support_grid`` (through ``support_height`` and ``ballistic``); the floor
constraint and the contact diagnostics use the same maps through ``height_under``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from pvfx_mcp.executor.particle_helpers import heights_under
from pvfx_mcp.layout.scene_layout import SceneLayout

# Field code that reads the maps (field code reaches them only by these names)
_USES_SUPPORTS = re.compile(r"\b(ballistic|support_height|support_tops|support_grid)\b")
FLOOR_CELLS = 4  # the lowest support is the floor when its top is this close to the scene's bottom


@dataclass(frozen=True)
class SupportMap:
    tops: np.ndarray = field(repr=False)  # (L, GX, GY) float32
    grid: np.ndarray  # (3,) float32: origin x, origin y, cell edge
    names: tuple[str, ...]  # per level: "support 1", ...
    bottom: float  # the height of "no support" (the scene's bottom)
    present: np.ndarray = field(repr=False, default=None)  # (L, GX, GY) bool: the level has a top in that cell

    def height_under(self, xyz: np.ndarray, z_ref: np.ndarray | float | None = None) -> np.ndarray:
        """(M,) the highest support top under each point at or below ``z_ref`` (default: the point's z);
        -inf where none is (a point below every support is below none of them)."""
        xyz = np.asarray(xyz, np.float64)
        return heights_under(self.tops, self.grid, xyz[:, :2], xyz[:, 2] if z_ref is None else z_ref, none=-np.inf)

    def level_under(self, xyz: np.ndarray, z_ref) -> np.ndarray:
        """(M,) index into ``names`` of that support (-1: none, the scene's bottom)."""
        h = self.height_under(xyz, z_ref)
        ox, oy, cell = (float(v) for v in self.grid)
        p = np.asarray(xyz, np.float64)
        ix = np.clip(np.floor((p[:, 0] - ox) / cell), 0, self.tops.shape[1] - 1).astype(np.int64)
        iy = np.clip(np.floor((p[:, 1] - oy) / cell), 0, self.tops.shape[2] - 1).astype(np.int64)
        levels = self.tops[:, ix, iy]
        match = (np.abs(levels - h[None, :]) <= 1e-6) & self.present[:, ix, iy]
        out = np.where(match.any(axis=0), levels.shape[0] - 1 - np.argmax(match[::-1], axis=0), -1)
        return np.where(np.isfinite(h), out, -1)

    def ctx_fields(self) -> dict:
        """The ctx fields field code reads (contract.CTX_REGISTRY: support_tops, support_grid)."""
        return {"support_tops": self.tops, "support_grid": self.grid}


def support_map(layout: SceneLayout) -> SupportMap | None:
    """The layout's supports as height maps (None where it found no support)."""
    supports = [p for p in layout.supports if p.plane is not None and p.top_footprint is not None
                and p.top_footprint.any()]
    if not supports:
        return None
    grid = layout.grid
    solid_z = layout.means[layout.solid, 2] if layout.solid.any() else layout.means[:, 2]
    bottom = float(np.percentile(solid_z, 0.5)) if len(solid_z) else 0.0
    ii, jj = np.meshgrid(np.arange(grid.shape[0]), np.arange(grid.shape[1]), indexing="ij")
    centres = grid.center(ii.ravel(), jj.ravel())
    levels = []
    for part in supports:
        top = part.top_at(centres).reshape(grid.shape)
        levels.append((float(np.median(top[part.top_footprint])), part, top))
    levels.sort(key=lambda x: x[0])
    bottom = min(bottom, levels[0][0])
    tops = np.full((len(levels), *grid.shape), bottom, np.float32)
    present = np.zeros(tops.shape, bool)
    for i, (_, part, top) in enumerate(levels):
        if i == 0 and levels[0][0] - bottom <= FLOOR_CELLS * grid.cell:
            tops[0] = top  # the floor goes on beyond what the capture saw of it
            present[0] = True
        else:
            tops[i][part.top_footprint] = top[part.top_footprint]
            present[i] = part.top_footprint
    grid_arr = np.array([grid.origin[0], grid.origin[1], grid.cell], np.float32)
    tops.setflags(write=False)
    grid_arr.setflags(write=False)
    return SupportMap(tops=tops, grid=grid_arr, names=tuple(p.key for _, p, _ in levels), bottom=bottom,
                      present=present)


def support_map_of(layout: SceneLayout) -> SupportMap | None:
    """``support_map`` kept on the layout (layouts are cached per scene, their data never changes)."""
    cached = layout.__dict__.get("_support_map", False)
    if cached is False:
        cached = support_map(layout)
        layout.__dict__["_support_map"] = cached
    return cached


def uses_supports(code: str | None) -> bool:
    """Whether field code lands on supports (so the studio builds the layout for its ctx)."""
    return bool(code) and _USES_SUPPORTS.search(code) is not None
