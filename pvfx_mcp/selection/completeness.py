"""Is a selection the whole object? What an object about to move would leave behind.

A selection made by a box, a candidate or a colour often misses some of the
object's Gaussians: large soft splats that carry its look, a few inside it.
When the object moves they stay standing where it was (faint blurry copies).
This measures, for a selection, the **visible weight** (opacity x projected
area, averaged over the three axis views) of the unselected Gaussians

- **inside** its rest volume: the voxels its centres occupy, closed and with
  holes filled, above its support (the selection's lowest level: the table or
  mat it stands on is not part of it), and
- **around** it: a shell two voxels thick outside that volume, above the support,

as shares of the selection's own visible weight, so a model can include them
(``refine_selection(action="complete")``) before it animates. Shrinking
operations report the visible weight they remove with ``removed_weight``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from pvfx_mcp.scene.model import GaussianCloud
from pvfx_mcp.selection.masks import as_mask

VOXELS = 32  # voxels along the selection's largest extent
SHELL_VOXELS = 2
BOTTOM_Q = 1.0  # the support level: this percentile of the selection's heights
COMPLETE_ADVICE = "; refine_selection(action='complete') includes those inside"  # ends a summary that needs it


def visible_weight(cloud: GaussianCloud, idx=None) -> np.ndarray:
    """Opacity x the 1-sigma ellipse area seen along x, y and z (mean of the three), per Gaussian."""
    idx = np.arange(cloud.n) if idx is None else np.asarray(idx)
    q = np.asarray(cloud.quats[idx], np.float64)
    q = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
    w, x, y, z = q.T
    R = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                  2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                  2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1).reshape(-1, 3, 3)
    s = np.maximum(np.asarray(cloud.scales[idx], np.float64), 1e-9)
    # area along axis k = pi * s1 s2 s3 * sqrt(sum_i R[k, i]^2 / s_i^2)
    per_axis = np.sqrt(((R ** 2) / (s[:, None, :] ** 2)).sum(axis=2))  # (M, 3): one per view axis k
    area = np.pi * s.prod(axis=1)[:, None] * per_axis
    return np.asarray(cloud.opacities[idx], np.float64) * area.mean(axis=1)


@dataclass
class Completeness:
    selected_weight: float
    inside: np.ndarray  # (N,) bool: unselected Gaussians inside the rest volume, above the support
    around: np.ndarray  # (N,) bool: ... in the shell just around it
    inside_weight: float
    around_weight: float
    support_z: float
    voxel: float

    @property
    def inside_share(self) -> float:
        return self.inside_weight / self.selected_weight if self.selected_weight > 0 else 0.0

    @property
    def around_share(self) -> float:
        return self.around_weight / self.selected_weight if self.selected_weight > 0 else 0.0

    def to_dict(self) -> dict:
        return {"inside": {"count": int(self.inside.sum()), "visible_weight_share": round(self.inside_share, 4)},
                "around": {"count": int(self.around.sum()), "visible_weight_share": round(self.around_share, 4)},
                "support_z": round(self.support_z, 4), "voxel": round(self.voxel, 4)}

    def summary(self) -> str:
        text = (f"left behind if it moves: {self.inside.sum()} unselected Gaussians inside its volume "
                f"({share_text(self.inside_share)}), {self.around.sum()} just around it "
                f"({share_text(self.around_share)})")
        if self.inside_share > 1.0:
            text += ("; more than the selection itself weighs: it may be a piece of something larger (completing "
                     "it takes that in)")
        if self.inside_share > 0.02:
            text += COMPLETE_ADVICE
        return text


def share_text(share: float) -> str:
    """A visible-weight share as a reader takes it: '34.0% of its visible weight', or '9.7x its visible weight'."""
    return f"{share:.1%} of its visible weight" if share <= 1.0 else f"{share:.1f}x its visible weight"


def completeness(cloud: GaussianCloud, mask, support_z: float | None = None) -> Completeness:
    """The unselected visible weight inside and around the selection's rest volume (see module doc)."""
    mask = as_mask(mask, cloud.n)
    n = cloud.n
    empty = np.zeros(n, bool)
    sel = np.flatnonzero(mask)
    if sel.size < 4:
        return Completeness(0.0, empty, empty.copy(), 0.0, 0.0, 0.0, 0.0)
    pts = cloud.means[sel].astype(np.float64)
    lo, hi = np.percentile(pts, 0.5, axis=0), np.percentile(pts, 99.5, axis=0)
    h = max(float((hi - lo).max()) / VOXELS, 1e-9)
    floor = float(np.percentile(pts[:, 2], BOTTOM_Q)) if support_z is None else float(support_z)
    pad = SHELL_VOXELS + 2
    origin = lo - pad * h
    shape = np.ceil((hi - lo) / h).astype(int) + 2 * pad + 1

    def cells(p):
        c = np.floor((p - origin) / h).astype(np.int64)
        ok = np.all((c >= 0) & (c < shape), axis=1)
        return c, ok

    occ = np.zeros(shape, bool)
    c, ok = cells(pts)
    occ[tuple(c[ok].T)] = True
    solid = ndimage.binary_fill_holes(ndimage.binary_closing(occ, iterations=1))
    shell = ndimage.binary_dilation(solid, iterations=SHELL_VOXELS) & ~solid
    others = np.flatnonzero(~mask)
    others = others[cloud.means[others, 2] > floor + 0.5 * h]  # the support under it is not the object
    oc, ok = cells(cloud.means[others].astype(np.float64))
    inside, around = np.zeros(n, bool), np.zeros(n, bool)
    where = others[ok]
    key = tuple(oc[ok].T)
    inside[where[solid[key]]] = True
    around[where[shell[key]]] = True
    w_sel = float(visible_weight(cloud, sel).sum())
    w_in = float(visible_weight(cloud, np.flatnonzero(inside)).sum()) if inside.any() else 0.0
    w_ar = float(visible_weight(cloud, np.flatnonzero(around)).sum()) if around.any() else 0.0
    return Completeness(w_sel, inside, around, w_in, w_ar, floor, h)


def removed_weight(cloud: GaussianCloud, before, after) -> dict:
    """What a shrinking operation took away: count and its share of the selection's visible weight."""
    before, after = as_mask(before, cloud.n), as_mask(after, cloud.n)
    gone = np.flatnonzero(before & ~after)
    total = float(visible_weight(cloud, np.flatnonzero(before)).sum()) if before.any() else 0.0
    w = float(visible_weight(cloud, gone).sum()) if gone.size else 0.0
    return {"count": int(gone.size), "visible_weight_share": round(w / total, 4) if total > 0 else 0.0}
