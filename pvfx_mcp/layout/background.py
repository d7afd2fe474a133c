"""What an object leaves when it moves away: a baked shadow on its support, and a hole where it stood.

Captures bake lighting in: the support (table, mat, floor) under and around an
object is darker where the object shadowed it, and where the object stood the
support was never seen (few or no Gaussians). Without a learned model:

- **support**: the Gaussians (not the object) at the object's bottom level
  (within ``SUPPORT_BAND`` of its height) in a region around its footprint
  (the footprint dilated by ``REACH`` of its radius), plus a ring beyond;
- **shadow lift**: a contact shadow is a smooth darkening: each support
  Gaussian's luminance, averaged over its neighbours within a few texture
  grains, against the ring's (a plane fitted to it, so slow changes of the
  support stay) gives a gain; dividing the colour by it brings the region back
  to its surroundings and keeps its texture (the per-Gaussian detail);
- **fill**: under the object, Gaussians whose (lifted) colour is far from every
  colour of the ring (its underside, smears of a surface never seen) fade out;
  footprint cells where what stays is much sparser than in the ring get copies of ring patches (same Gaussians: scale, density, opacity,
  colour), moved onto the support's level.

``plan_background(cloud, mask)`` does this once per object; ``BackgroundPlan``
then gives, for a weight w in [0, 1] (how far the object has left its
footprint), the recoloured support and the added Gaussians (opacity x w). The
animation layer draws it as a generated track (``animation.track_kinds.generated``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from pvfx_mcp.scene.model import SH_C0, GaussianCloud
from pvfx_mcp.selection.masks import as_mask

GRID = 48  # footprint cells along the object's larger horizontal extent
SUPPORT_BAND = 0.08  # of the object's height (at least 2 cells): how close to its bottom the support lies
REACH = 0.8  # the region around the footprint, in footprint radii (contact shadows spread beyond it) ...
HEIGHT_REACH = 0.25  # ... plus this share of the object's height
RING = 0.5  # the reference ring beyond the region, in footprint radii
SMOOTH = 0.12  # luminance neighbourhood radius, in footprint radii (a few texture grains)
LEVEL_Q = 80  # the percentile of a neighbourhood's luminance that stands for its lighting level
MIN_GAIN = 0.25
MIN_RING = 200  # support Gaussians the ring needs to stand for the surroundings
FOREIGN = 3.0  # a colour this many times the ring's own 95th-percentile spacing from every ring colour is foreign
UNSEEN = 0.1  # more foreign than this share of the footprint's support: the surface there was never seen
HOLE_SHARE = 0.25  # sparse cells fill only when they cover this share of the footprint
SPARSE = 0.3  # a footprint cell with fewer support Gaussians than this x the ring's median count is a hole
LEAVE = 1.5  # the object has left once it moved this many footprint radii


def _luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb @ np.array([0.2126, 0.7152, 0.0722])


@dataclass
class BackgroundPlan:
    support: np.ndarray  # (S,) int64 scene indices whose colour is lifted
    lifted_rgb: np.ndarray  # (S, 3) their colour with the shadow lifted
    rest_rgb: np.ndarray  # (S, 3) their colour as captured
    added: GaussianCloud | None  # synthesised Gaussians where the footprint had none
    footprint_radius: float
    centre: np.ndarray  # (3,) the object's bottom centre
    facts: dict
    fade: np.ndarray  # (S,) bool: support Gaussians unlike the surroundings (faded out, filled instead)

    def support_cloud(self, cloud: GaussianCloud, w: float) -> GaussianCloud:
        """The support Gaussians recoloured a share ``w`` of the way to their lifted colour."""
        part = cloud.subset(self.support)
        rgb = self.rest_rgb + float(w) * (self.lifted_rgb - self.rest_rgb)
        sh = part.sh.copy()
        sh[:, 0, :] += ((rgb - self.rest_rgb) / SH_C0).astype(np.float32)
        part.sh = sh
        if self.fade.any():
            op = part.opacities.copy()
            op[self.fade] *= np.float32(1.0 - np.clip(w, 0.0, 1.0))
            part.opacities = op
        return part

    def added_cloud(self, w: float) -> GaussianCloud | None:
        if self.added is None or self.added.n == 0:
            return None
        part = self.added.copy()
        part.opacities = (part.opacities * float(np.clip(w, 0.0, 1.0))).astype(np.float32)
        return part

    def weight(self, centroid_shift: np.ndarray) -> np.ndarray:
        """How far the object has left its footprint (0 at rest, 1 once it moved ``LEAVE`` radii)."""
        d = np.linalg.norm(np.asarray(centroid_shift, np.float64).reshape(-1, 3), axis=1)
        return np.clip(d / (LEAVE * self.footprint_radius), 0.0, 1.0)


def plan_background(cloud: GaussianCloud, mask, seed: int = 0) -> BackgroundPlan:
    """The shadow lift and fill for the object ``mask`` leaving its footprint (see module doc)."""
    mask = as_mask(mask, cloud.n)
    obj = cloud.means[mask].astype(np.float64)
    bottom = float(np.percentile(obj[:, 2], 1.0))
    height = float(np.percentile(obj[:, 2], 99.0)) - bottom
    lo_xy, hi_xy = np.percentile(obj[:, :2], 1.0, axis=0), np.percentile(obj[:, :2], 99.0, axis=0)
    cell = float(max(hi_xy - lo_xy)) / GRID
    band = max(SUPPORT_BAND * height, 2 * cell)
    base = obj[obj[:, 2] < bottom + max(0.15 * height, 2 * cell)]  # what stands on the support
    area = cell * cell * max(len(np.unique(np.floor(base[:, :2] / cell), axis=0)), 1)
    radius = float(np.sqrt(area / np.pi))
    centre = np.array([*np.median(base[:, :2], axis=0), bottom])
    # contact shadows spread with the object's size and height (a tall object shadows farther)
    reach = REACH * radius + HEIGHT_REACH * height
    ring_w, smooth = RING * radius, max(SMOOTH * radius, 2 * cell)

    # footprint occupancy and distance from it, on a grid around the object
    pad = int(np.ceil((reach + ring_w + smooth) / cell)) + 2
    origin = lo_xy - pad * cell
    shape = np.ceil((hi_xy - lo_xy) / cell).astype(int) + 2 * pad + 1
    occ = np.zeros(shape, bool)
    c = np.floor((base[:, :2] - origin) / cell).astype(int)
    ok = np.all((c >= 0) & (c < shape), axis=1)
    occ[tuple(c[ok].T)] = True
    foot = ndimage.binary_fill_holes(ndimage.binary_closing(occ, iterations=2))
    dist = ndimage.distance_transform_edt(~foot) * cell  # 0 inside the footprint

    # the support near it
    near = ~mask & (np.abs(cloud.means[:, 2] - bottom) < band)
    cand = np.flatnonzero(near)
    cc = np.floor((cloud.means[cand, :2] - origin) / cell).astype(int)
    ok = np.all((cc >= 0) & (cc < shape), axis=1)
    cand, cc = cand[ok], cc[ok]
    d = dist[tuple(cc.T)]
    for _ in range(3):  # a small support (a mat under a tall box): a narrower region, so the ring is on it
        in_region = d <= reach
        in_ring = (d > reach) & (d <= reach + ring_w)
        if in_ring.sum() >= MIN_RING or reach <= 2 * cell:
            break
        reach *= 0.5
    facts = {"footprint_radius": round(radius, 4), "support_level": round(bottom, 4), "reach": round(reach, 4)}
    rgb_all = cloud.base_rgb().astype(np.float64)
    if in_ring.sum() < 20:  # nothing to learn the surroundings from (an object in mid-air, a bare capture)
        return BackgroundPlan(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), None, radius, centre,
                              {**facts, "support": "none found under it"}, np.zeros(0, bool))
    pts = cloud.means[cand, :2].astype(np.float64)
    lum = _luminance(rgb_all[cand])
    tree = cKDTree(pts)
    nbrs = tree.query_ball_point(pts, smooth, workers=-1)
    # the neighbourhood's bright level: a high-contrast texture (a speckled mat) keeps it, a shadow lowers it
    smooth_lum = np.array([np.percentile(lum[n], LEVEL_Q) for n in nbrs])
    # the surroundings' level: a plane through the ring's smoothed luminance (slow changes of the support)
    ring_pts = pts[in_ring]
    A = np.c_[np.ones(len(ring_pts)), ring_pts - centre[:2]]
    coef, *_ = np.linalg.lstsq(A, smooth_lum[in_ring], rcond=None)
    trend = np.c_[np.ones(len(pts)), pts - centre[:2]] @ coef
    gain = np.clip(smooth_lum / np.maximum(trend, 1e-6), MIN_GAIN, 1.0)
    lifted_all = np.clip(rgb_all[cand] / gain[:, None], 0.0, 1.0)
    # under the object, what does not look like the surroundings even lifted (its underside, smears of a
    # surface never seen) is faded out and filled like a hole
    in_foot = d <= 0.0
    foreign = np.zeros(len(cand), bool)
    ring_rgb = lifted_all[in_ring][np.random.default_rng(seed).permutation(int(in_ring.sum()))[:4000]]
    if in_foot.any() and len(ring_rgb) > 10:
        palette = cKDTree(ring_rgb)
        own = palette.query(ring_rgb, k=2)[0][:, 1]
        limit = FOREIGN * float(np.percentile(own, 95))
        foreign[in_foot] = palette.query(lifted_all[in_foot], k=1)[0] > limit
        if foreign[in_foot].mean() > UNSEEN:  # the surface under it was never seen: replace all of it
            foreign[in_foot] = True
    lift = in_region & ((gain < 0.985) | foreign)
    support = cand[lift]
    rest_rgb = rgb_all[support]
    lifted = np.where(foreign[lift, None], rest_rgb, lifted_all[lift])
    fade = foreign[lift]
    facts.update({"shadow_lifted": int((lift & ~foreign).sum()), "faded_unlike_surroundings": int(foreign.sum()),
                  "darkest_gain": round(float(gain[in_region].min()), 3) if in_region.any() else 1.0})

    # holes: footprint cells much sparser than the ring, filled with copies of ring patches
    counts = np.zeros(shape, np.int32)
    np.add.at(counts, tuple(cc[~foreign].T), 1)  # what stays counts: faded Gaussians leave holes
    ring_cells = (dist > reach) & (dist <= reach + ring_w)
    # density over windows a few support spacings wide (a cell is smaller than the spacing)
    spacing = float(np.median(cKDTree(ring_pts).query(ring_pts, k=2)[0][:, 1]))
    k = max(1, int(np.ceil(3 * spacing / cell)))
    density = ndimage.uniform_filter(counts.astype(np.float64), size=k, mode="constant")
    populated = ring_cells & (density > 0)  # the ring where the support is (a mat may end inside it)
    typical = float(np.median(density[populated])) if populated.any() else 0.0
    sparse = foot & (density < SPARSE * typical) if typical > 0 else np.zeros_like(foot)
    # scattered sparse cells are sampling noise of a surface that was seen; a hole covers the footprint
    holes = np.argwhere(sparse) if sparse.sum() >= HOLE_SHARE * foot.sum() else np.zeros((0, 2), int)
    added = None
    if len(holes):
        rng = np.random.default_rng(seed)
        donors = np.argwhere(populated)  # ring cells on the support: copies keep its density on average
        by_cell: dict = {}
        source = (d > reach) & ~foreign  # unshadowed support outside the region
        for i, key in zip(cand[source], map(tuple, cc[source])):
            by_cell.setdefault(key, []).append(i)
        # one translation for the whole hole keeps the copied texture coherent (dots stay dots): the one
        # whose copy source lies on the populated ring most
        good = populated | ((dist > reach) & (counts > 0))
        best, best_score = None, -1.0
        for r_cells in (np.array([1.0, 1.5, 2.0]) * (reach + 0.5 * ring_w + radius) / cell):
            for th in np.linspace(0, 2 * np.pi, 16, endpoint=False):
                off = np.round(r_cells * np.array([np.cos(th), np.sin(th)])).astype(int)
                src = holes + off
                inside = np.all((src >= 0) & (src < shape), axis=1)
                score = float(good[tuple(src[inside].T)].sum()) / len(holes) if inside.any() else 0.0
                if score > best_score:
                    best, best_score = off, score
        picks, shifts = [], []
        for h in holes:
            src = tuple(np.asarray(h) + best)
            if not (all(0 <= src[i] < shape[i] for i in range(2)) and good[src]):
                src = tuple(donors[rng.integers(len(donors))])
            ids = by_cell.get(src, [])
            picks += ids
            shifts += [(np.asarray(h) - np.asarray(src)) * cell] * len(ids)
        if picks:
            added = cloud.subset(np.asarray(picks, np.int64))
            means = added.means.astype(np.float64)
            means[:, :2] += np.asarray(shifts)
            added.means = means.astype(np.float32)
            for k in list(added.extra):
                if k == "label":  # generated: no object label
                    added.extra[k] = np.full(added.n, -1, added.extra[k].dtype)
        facts.update({"holes_filled_cells": int(len(holes)), "added": int(added.n) if added is not None else 0})
    return BackgroundPlan(support, lifted, rest_rgb, added, radius, centre, facts, fade)
