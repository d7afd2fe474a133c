"""An object as a rigid body for placement: its solid points, pivot, height, footprint; and a pose.

The pivot is the centre of the object's footprint box at the height of its
lowest point (its "bottom centre"). A pose turns the object about the
vertical axis through the pivot, then moves it:

    placed = Rz(yaw) (xyz - pivot) + pivot + translation
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import label as label_components

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.layout.grid import Footprint, Grid
from pvfx_mcp.layout.scene_layout import SceneLayout


def rot_z(yaw_deg: float) -> np.ndarray:
    a = np.radians(yaw_deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class Pose:
    pivot: np.ndarray  # (3,) the object's bottom centre at rest
    translation: np.ndarray  # (3,)
    yaw_deg: float = 0.0

    def apply(self, xyz: np.ndarray) -> np.ndarray:
        p = np.asarray(xyz, np.float64)
        return (p - self.pivot) @ rot_z(self.yaw_deg).T + self.pivot + self.translation

    @property
    def target(self) -> np.ndarray:
        """Where the pivot ends up."""
        return self.pivot + self.translation

    def as_dict(self, nd: int = 4) -> dict:
        return {"translation": _r(self.translation, nd), "yaw_deg": round(float(self.yaw_deg), 2),
                "pivot": _r(self.pivot, nd), "pivot_to": _r(self.target, nd),
                "rotation": [_r(row, 6) for row in rot_z(self.yaw_deg)],
                "formula": "placed = rotation @ (xyz - pivot) + pivot + translation (rotation about +z)"}


@dataclass
class Body:
    mask: np.ndarray = field(repr=False)  # (N,) bool, every Gaussian of the object
    points: np.ndarray = field(repr=False)  # (M, 3) its solid centres
    centroid: np.ndarray  # (3,) mean of all its Gaussians (what diagnostics report)
    pivot: np.ndarray  # (3,)
    height: float

    @classmethod
    def of(cls, layout: SceneLayout, mask: np.ndarray) -> "Body":
        mask = np.asarray(mask, bool)
        if not mask.any():
            raise InvalidArgument("the object's selection is empty: nothing to place")
        solid = mask & layout.solid
        pts = layout.means[solid] if solid.sum() >= 3 else layout.means[mask & np.all(np.isfinite(layout.means), 1)]
        if len(pts) == 0:
            raise InvalidArgument("the object has no finite Gaussian centres: nothing to place")
        pts = drop_detached(drop_stray_below(pts, layout.grid.cell), layout.grid)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pivot = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
        centroid = np.asarray(layout.means[mask], np.float64).mean(axis=0)
        return cls(mask=mask, points=pts, centroid=centroid, pivot=pivot, height=float(hi[2] - lo[2]))

    @property
    def bottom(self) -> float:
        return float(self.pivot[2])

    def turned(self, yaw_deg: float) -> np.ndarray:
        """Its solid points turned about the pivot (not moved)."""
        return Pose(self.pivot, np.zeros(3), yaw_deg).apply(self.points)

    def footprint(self, grid: Grid, yaw_deg: float = 0.0) -> Footprint:
        return Footprint.of_points(grid, self.turned(yaw_deg)[:, :2], self.pivot[:2])

    def extent_xy(self, yaw_deg: float = 0.0) -> np.ndarray:
        p = self.turned(yaw_deg)[:, :2]
        return p.max(axis=0) - p.min(axis=0)


def drop_stray_below(pts: np.ndarray, cell: float, share: float = 0.2) -> np.ndarray:
    """The points without the few a capture leaves under an object's base (more than half a cell
    below its ``share`` percent lowest): they would sink it into what it stands on."""
    if len(pts) < 50:
        return pts
    floor = np.percentile(pts[:, 2], share) - 0.5 * cell
    return pts[pts[:, 2] >= floor]


def drop_detached(pts: np.ndarray, grid: Grid, share: float = 0.005) -> np.ndarray:
    """The points without stray bits off to the side (floaters of a capture): footprint pieces,
    apart from the main one, holding less than ``share`` of the points."""
    if len(pts) < 50:
        return pts
    ix, iy, inside = grid.cells_of(pts[:, :2])
    i0, j0 = ix.min(), iy.min()
    occ = np.zeros((ix.max() - i0 + 1, iy.max() - j0 + 1), np.int64)
    np.add.at(occ, (ix - i0, iy - j0), 1)
    comps, n = label_components(occ > 0, structure=np.ones((3, 3), bool))
    if n <= 1:
        return pts
    counts = np.bincount(comps[ix - i0, iy - j0], minlength=n + 1)
    keep = counts >= share * len(pts)
    keep[int(np.argmax(counts[1:])) + 1] = True
    keep[0] = False
    return pts[keep[comps[ix - i0, iy - j0]]]


def _r(v, nd: int = 4) -> list[float]:
    return [round(float(x), nd) for x in np.asarray(v).ravel()]
