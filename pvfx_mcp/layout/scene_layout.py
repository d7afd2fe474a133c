"""The scene as parts on a grid: supports (slabs with a plane) and candidate objects, as height columns.

Built from ``selection.candidates.find_candidates`` (the same supports and
candidate numbers ``find_objects`` shows), so the layout never runs a second
detector. Each part keeps the indices of its Gaussians and its columns over
the grid (solid Gaussians only: faint haze does not block anything).

A support's columns are filled over its whole top footprint, from the slab's
underside to its top face: a capture never sees the table top under the vase,
but the top is there.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import binary_closing, binary_fill_holes

from pvfx_mcp.layout.grid import Columns, Grid, columns, occupancy
from pvfx_mcp.scene.model import GaussianCloud
from pvfx_mcp.selection.candidates import CandidateParams, CandidateSet, find_candidates

SOLID_OPACITY = CandidateParams().solid_opacity


@dataclass
class Part:
    key: str  # "support 2", "candidate 3": what find_objects calls it
    kind: str  # "support" or "object"
    number: int  # the support's or candidate's number
    index: np.ndarray = field(repr=False)  # its Gaussians (sorted int64)
    solid: np.ndarray = field(repr=False)  # the solid ones among them
    cols: Columns = field(repr=False)  # lowest / highest z per cell
    plane: tuple[float, float, float] | None = None  # supports: top face z = a x + b y + c
    underside: float = 0.0  # supports: the slab's underside, relative to the top face (<= 0)
    top_footprint: np.ndarray | None = field(default=None, repr=False)  # supports: cells under the top face
    roughness: float = 0.0  # supports: how far the top face's own Gaussians stray above its plane

    def top_at(self, xy) -> np.ndarray:
        """Supports: the top face's height at xy (N, 2) or (2,)."""
        a, b, c = self.plane
        p = np.asarray(xy, np.float64)
        return a * p[..., 0] + b * p[..., 1] + c


@dataclass
class SceneLayout:
    grid: Grid
    parts: list[Part]
    means: np.ndarray = field(repr=False)  # (N, 3) float64 canonical centres
    solid: np.ndarray = field(repr=False)  # (N,) bool: finite and opaque enough to block
    part_of: np.ndarray = field(repr=False)  # (N,) int: index into parts, -1 = floater
    candidates: CandidateSet = field(repr=False)

    @property
    def n(self) -> int:
        return len(self.means)

    @property
    def supports(self) -> list[Part]:
        return [p for p in self.parts if p.kind == "support"]

    @property
    def objects(self) -> list[Part]:
        return [p for p in self.parts if p.kind == "object"]

    def part(self, key: str) -> Part | None:
        return next((p for p in self.parts if p.key == key), None)

    def columns_without(self, part: Part, moving: np.ndarray | None) -> Columns:
        """The part's columns with the ``moving`` Gaussians taken out (they are going elsewhere)."""
        if moving is None or not moving[part.index].any():
            return part.cols
        keep = part.solid[~moving[part.solid]]
        cols = columns(self.grid, self.means[keep])
        if part.kind == "support" and len(keep):
            cols = _fill_slab(self.grid, part, cols)
        return cols


def build_layout(cloud: GaussianCloud, found: CandidateSet | None = None) -> SceneLayout:
    """Parts and columns for a canonical cloud (``found`` = a ``find_candidates`` result to reuse)."""
    found = found if found is not None else find_candidates(cloud)
    means = np.asarray(cloud.means, np.float64)
    finite = np.all(np.isfinite(means), axis=1)
    solid = finite & (np.asarray(cloud.opacities) >= SOLID_OPACITY)
    grid = Grid.covering(means[finite, :2] if finite.any() else np.zeros((1, 2)))
    parts: list[Part] = []
    part_of = np.full(len(means), -1, np.int64)
    for s in found.supports:
        idx = np.flatnonzero(s.mask)
        sol = idx[solid[idx]]
        part = Part(key=f"support {s.id}", kind="support", number=s.id, index=idx, solid=sol, cols=Columns.empty())
        _support_surface(grid, part, means[sol], s.plane)
        # The slab is flat: what the support detection kept above its top face is the base of
        # something standing on it, not a bump to collide with.
        sol = sol[means[sol, 2] <= part.top_at(means[sol, :2]) + part.roughness]
        part.solid = sol
        part.cols = _fill_slab(grid, part, columns(grid, means[sol]))
        part_of[idx] = len(parts)
        parts.append(part)
    for c in found.candidates:
        idx = np.flatnonzero(c.mask)
        sol = idx[solid[idx]]
        part_of[idx] = len(parts)
        parts.append(Part(key=f"candidate {c.id}", kind="object", number=c.id, index=idx, solid=sol,
                          cols=columns(grid, means[sol])))
    return SceneLayout(grid=grid, parts=parts, means=means, solid=solid, part_of=part_of, candidates=found)


def _support_surface(grid: Grid, part: Part, pts: np.ndarray, plane) -> None:
    """The top face (a plane refitted on the top layer alone) and the filled footprint under it.

    The detector's plane was fitted on a band that also holds the bases of what stands on the
    support; a few trimmed refits on the top layer keep only the face itself.
    """
    a, b, c, bottom, top = plane
    layer = max(grid.cell, 0.25 * (top - bottom))
    h = pts[:, 2] - (a * pts[:, 0] + b * pts[:, 1] + c) if len(pts) else np.zeros(0)
    near_top = (h >= top - layer) & (h <= top + 1e-9)
    coef = np.array([a, b, c + (float(np.median(h[near_top])) if near_top.any() else top)])
    spread = 0.0
    if near_top.sum() >= 3:
        sel = pts[near_top]
        A = np.c_[sel[:, 0], sel[:, 1], np.ones(len(sel))]
        keep = np.ones(len(sel), bool)
        for _ in range(4):
            coef, *_ = np.linalg.lstsq(A[keep], sel[keep, 2], rcond=None)
            resid = sel[:, 2] - A @ coef
            spread = 1.4826 * float(np.median(np.abs(resid[keep])))
            keep = np.abs(resid) <= max(2.5 * spread, 1e-6)
            if keep.sum() < 3:
                break
    part.plane = (float(coef[0]), float(coef[1]), float(coef[2]))
    part.roughness = max(0.25 * grid.cell, 3.0 * spread)
    # The underside, measured from the new face at the support's middle.
    mx, my = (np.median(pts[:, 0]), np.median(pts[:, 1])) if len(pts) else (0.0, 0.0)
    part.underside = min(float((a * mx + b * my + c + bottom) - (coef[0] * mx + coef[1] * my + coef[2])), 0.0)
    fp = occupancy(grid, pts[near_top, :2]) if near_top.any() else np.zeros(grid.shape, bool)
    # Closing bridges the sampling gaps; filling restores the top under whatever stands on it.
    part.top_footprint = binary_fill_holes(binary_closing(fp, structure=np.ones((3, 3), bool), iterations=2))


def _fill_slab(grid: Grid, part: Part, cols: Columns) -> Columns:
    fp = part.top_footprint
    if fp is None or not fp.any():
        return cols
    ii, jj = np.nonzero(fp)
    cols = cols.widened(int(ii.min()), int(jj.min()), int(ii.max()) + 1, int(jj.max()) + 1)
    top = part.top_at(grid.center(ii, jj))
    wi, wj = ii - cols.i0, jj - cols.j0
    cols.lo[wi, wj] = np.minimum(cols.lo[wi, wj], top + part.underside)
    cols.hi[wi, wj] = np.maximum(cols.hi[wi, wj], top)
    return cols
