"""Open-world candidate objects without a learned model.

1. Support surfaces (floor, table top, a mat under an object): a thin height
   layer that covers a large horizontal area, wider than everything standing
   above it, with something standing on it. Found from per-layer occupancy of
   a coarse xy grid, refined by a least-squares plane, then grown into the
   whole slab (its thickness and side Gaussians). Pieces that hang under a
   slab (table legs) join that support.
2. What is left is clustered by position: connected components of a
   radius graph (cKDTree pairs + scipy sparse components) over the opaque
   Gaussians; faint Gaussians join the nearest cluster; crumbs merge into a
   nearby cluster or are dropped as floaters.
3. A cluster that holds two touching objects of different colour is split by
   2-means on colour, kept only when the two colour halves are spatially
   coherent (few graph edges between them): a speckled or printed object
   fails that test and stays whole.

Everything works in the canonical frame (+z up) on a numpy ``GaussianCloud``.

Parts of one candidate (the pot and the plant of plant.ply come out as one,
because they touch and the colour test sees soil and terracotta between
them): take the candidate and cut it with ``masks.select_box`` (e.g. below
the soil's height) or ``refine.select_color(..., within=candidate.mask)``.
``CandidateParams(split_by_color=False)`` keeps touching objects together.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.cluster.vq import kmeans2
from scipy.ndimage import binary_closing, binary_dilation
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene.model import GaussianCloud
from pvfx_mcp.selection.colors import color_name, dominant_color_name


@dataclass
class CandidateParams:
    """Tuning knobs; lengths are relative to the scene's robust diagonal unless noted."""

    solid_opacity: float = 0.1  # Gaussians at least this opaque seed the clusters
    layer_thickness: float = 0.012  # support detection: height bin, fraction of the diagonal
    grid_cells: int = 64  # xy occupancy grid resolution along the longer side
    support_min_cover: float = 0.08  # a support covers >= this fraction of the scene's footprint
    support_wider_than_above: float = 1.5  # ... and this many times the footprint standing above it
    support_min_above: float = 0.005  # ... with at least this fraction of the Gaussians above it
    slab_max_thickness: float = 0.08  # a support slab is at most this thick (fraction of diagonal)
    link_radius_nn: float = 3.0  # cluster link radius = this x median 8th-neighbour distance
    min_cluster_fraction: float = 0.002  # smaller clusters are crumbs (merged or dropped)
    min_cluster_size: int = 30
    split_by_color: bool = True
    split_max_cut: float = 0.04  # colour split kept when cut edges / smaller side's edges is below this
    split_min_part: float = 0.08  # ... and each side holds at least this fraction of the cluster
    split_min_chroma: float = 0.18  # ... and the two colours differ by this much in chroma


@dataclass
class Candidate:
    id: int
    mask: np.ndarray = field(repr=False)
    count: int
    bbox_min: list[float]
    bbox_max: list[float]
    center: list[float]
    rgb: list[float]
    color: str

    def as_dict(self) -> dict:
        return {"id": self.id, "count": self.count, "bbox_min": self.bbox_min, "bbox_max": self.bbox_max,
                "center": self.center, "rgb": self.rgb, "color": self.color}


@dataclass
class SupportSurface:
    id: int
    mask: np.ndarray = field(repr=False)
    count: int
    height: float  # plane height at the support's centre (its top face)
    normal: list[float]
    bbox_min: list[float]
    bbox_max: list[float]
    rgb: list[float]
    color: str
    # The slab: z = a x + b y + c is its fitted plane; it spans [c + bottom, c + top] over it.
    plane: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def as_dict(self) -> dict:
        return {"id": self.id, "count": self.count, "height": self.height, "normal": self.normal,
                "bbox_min": self.bbox_min, "bbox_max": self.bbox_max, "rgb": self.rgb, "color": self.color}


@dataclass
class CandidateSet:
    candidates: list[Candidate]
    supports: list[SupportSurface]
    floaters: np.ndarray = field(repr=False)  # Gaussians in neither (crumbs, haze)
    labels: np.ndarray = field(repr=False)  # (N,) int32: candidate id, 0 = none
    link_radius: float = 0.0

    def get(self, candidate_id: int) -> Candidate:
        for c in self.candidates:
            if c.id == int(candidate_id):
                return c
        ids = ", ".join(str(c.id) for c in self.candidates) or "none"
        raise InvalidArgument(f"no candidate {candidate_id}; candidates are {ids}")

    def as_dict(self) -> dict:
        return {"candidates": [c.as_dict() for c in self.candidates],
                "supports": [s.as_dict() for s in self.supports],
                "floaters": int(self.floaters.sum())}


# --- public entry ---------------------------------------------------------------------------

def find_candidates(cloud: GaussianCloud, params: CandidateParams | None = None) -> CandidateSet:
    """Support surfaces and candidate objects (ids 1..K, largest first) of a canonical cloud.

    Never raises on degenerate input: an empty cloud gives no candidates, NaN
    centres end up in ``floaters``, a cloud collapsed to one point is one candidate.
    """
    p = params or CandidateParams()
    n = cloud.n
    if n == 0:
        return CandidateSet([], [], np.zeros(0, bool), np.zeros(0, np.int32))
    means = np.asarray(cloud.means, dtype=np.float64)
    finite = np.all(np.isfinite(means), axis=1)
    diag = _robust_diagonal(means[finite]) if finite.any() else 0.0
    if diag <= 0:
        # All at one point: a single candidate, no supports.
        labels = finite.astype(np.int32)
        return _assemble(cloud, labels, [], ~finite, 0.0)

    solid = finite & (cloud.opacities >= p.solid_opacity)
    support_masks, support_planes = find_supports(means, solid, finite, diag, p)
    in_support = np.zeros(n, bool)
    for m in support_masks:
        in_support |= m

    rest = finite & ~in_support
    radius = _link_radius(means[solid & rest] if (solid & rest).sum() > 16 else means[rest], p)
    labels = cluster_positions(means, rest & solid, radius)
    if p.split_by_color:
        labels = split_by_color(means, cloud.base_rgb(), labels, radius, p)
    min_size = max(p.min_cluster_size, int(p.min_cluster_fraction * n))
    labels = _absorb_crumbs(means, labels, min_size, radius * 3.0)
    # Faint Gaussians (and support-free leftovers) join the nearest cluster within reach.
    labels = _attach(means, labels, rest & (labels == 0), radius * 2.0)
    labels, support_masks = _legs_to_supports(means, labels, support_masks, support_planes, radius)
    labels, support_masks = _reclaim_bases(means, cloud.base_rgb(), labels, support_masks, radius)
    floaters = finite & (labels == 0)
    for m in support_masks:
        floaters &= ~m
    floaters |= ~finite
    return _assemble(cloud, labels, list(zip(support_masks, support_planes)), floaters, radius)


# --- supports ---------------------------------------------------------------------------------

def find_supports(means: np.ndarray, solid: np.ndarray, finite: np.ndarray, diag: float,
                  p: CandidateParams) -> tuple[list[np.ndarray], list[tuple]]:
    """Masks of support slabs (lowest first) and their planes (a, b, c, z_lo, z_hi) over z = a x + b y + c."""
    pts = means[solid]
    if len(pts) < 100:
        return [], []
    lo, hi = np.percentile(pts, 0.5, axis=0), np.percentile(pts, 99.5, axis=0)
    cell = max(hi[0] - lo[0], hi[1] - lo[1]) / p.grid_cells
    if cell <= 0:
        return [], []
    gx = np.clip(((pts[:, 0] - lo[0]) / cell).astype(np.int64), 0, p.grid_cells)
    gy = np.clip(((pts[:, 1] - lo[1]) / cell).astype(np.int64), 0, p.grid_cells)
    cells = gx * (p.grid_cells + 1) + gy
    footprint_total = len(np.unique(cells))
    ncell = (p.grid_cells + 1) ** 2

    t = p.layer_thickness * diag
    z = pts[:, 2]
    zmin = float(z.min())
    # Highest z per cell, to count the footprint of whatever stands above a layer.
    cell_top = np.full(ncell, -np.inf)
    np.maximum.at(cell_top, cells, z)
    found: list[tuple[float, float]] = []
    for offset in (0.0, 0.5):  # two bin phases so a layer cut by a bin edge is still seen
        b = np.floor((z - zmin) / t + offset).astype(np.int64)
        nb = int(b.max()) + 1
        cover = np.bincount(np.unique(b * ncell + cells) // ncell, minlength=nb)
        count = np.bincount(b, minlength=nb)
        above_count = np.cumsum(count[::-1])[::-1]
        for k in np.flatnonzero(cover >= p.support_min_cover * footprint_total):
            z_lo = zmin + (k - offset) * t
            z_hi = z_lo + t
            n_above = above_count[k + 2] if k + 2 < nb else 0
            if n_above < p.support_min_above * len(pts):
                continue
            above_fp = int(np.sum(cell_top > z_hi + t))
            if cover[k] >= p.support_wider_than_above * above_fp:
                found.append((z_lo, z_hi))
    if not found:
        return [], []
    # Merge overlapping / touching layers.
    found.sort()
    layers = [list(found[0])]
    for a, b_ in found[1:]:
        if a <= layers[-1][1] + 1e-9:
            layers[-1][1] = max(layers[-1][1], b_)
        else:
            layers.append([a, b_])

    masks, planes = [], []
    taken = np.zeros(len(means), bool)
    for z_lo, z_hi in layers:
        m, plane = _grow_slab(means, finite & ~taken, solid, z_lo, z_hi, t, diag, lo, cell, p)
        if m is not None:
            masks.append(m)
            planes.append(plane)
            taken |= m
    return masks, planes


def _grow_slab(means, pool, solid, z_lo, z_hi, t, diag, lo, cell, p):
    """The whole slab around a detected layer: plane fit, thickness downwards, sides."""
    z = means[:, 2]
    band = pool & solid & (z >= z_lo) & (z <= z_hi)
    if band.sum() < 50:
        return None, None
    # Least-squares plane z = a x + b y + c on the band, trimmed once.
    A = np.c_[means[band, 0], means[band, 1], np.ones(int(band.sum()))]
    coef, *_ = np.linalg.lstsq(A, z[band], rcond=None)
    resid = z[band] - A @ coef
    keep = np.abs(resid) <= max(np.percentile(np.abs(resid), 80), 1e-9)
    if keep.sum() >= 3:
        coef, *_ = np.linalg.lstsq(A[keep], z[band][keep], rcond=None)
    h = z - (means[:, 0] * coef[0] + means[:, 1] * coef[1] + coef[2])  # height over the plane
    top = float(np.percentile(h[band], 97))

    # Footprint of the layer, dilated by one cell (catches the edge Gaussians).
    # Padded grid: closing erodes at the array border, which must not eat the slab's edge.
    pad = 4
    side = p.grid_cells + 1 + 2 * pad

    def cell_of(idx_mask):
        gx = np.clip(((means[idx_mask, 0] - lo[0]) / cell).astype(np.int64), 0, p.grid_cells) + pad
        gy = np.clip(((means[idx_mask, 1] - lo[1]) / cell).astype(np.int64), 0, p.grid_cells) + pad
        return gx * side + gy
    fp = np.zeros(side * side, bool)
    fp[cell_of(band)] = True
    grid = fp.reshape(side, side)
    grid = binary_dilation(binary_closing(grid, iterations=2), iterations=1)
    fp = grid.ravel()

    # Thickness: walk down in layers; a layer still covering half the top's
    # footprint (the slab's underside) extends the slab.
    band_cover = len(np.unique(cell_of(band)))
    bottom = float(np.percentile(h[band], 0.5))
    max_th = p.slab_max_thickness * diag
    cand = pool & solid & (h < bottom) & (h >= bottom - max_th)
    if cand.any():
        k = np.floor((bottom - h[cand]) / t).astype(np.int64)
        cc = cell_of(cand)
        inside = fp[cc]
        if inside.any():
            ks = k[inside]
            cover = np.bincount(np.unique(ks * (side * side) + cc[inside]) // (side * side), minlength=int(ks.max()) + 1)
            deep = np.flatnonzero(cover >= 0.5 * band_cover)
            if deep.size:
                bottom = bottom - (int(deep.max()) + 1) * t
    # The top face, finely: the highest thin layer that still covers a good part
    # of the footprint (objects resting on the slab cover only their own base).
    fine = t / 10.0
    near_top = pool & solid & (h >= top - t) & (h <= top + t)
    if near_top.any():
        kf = np.floor((h[near_top] - (top - t)) / fine).astype(np.int64)
        cf = cell_of(near_top)
        cover_f = np.bincount(np.unique(kf * (side * side) + cf) // (side * side), minlength=int(kf.max()) + 1)
        full = np.flatnonzero(cover_f >= 0.3 * cover_f.max())
        top = (top - t) + (int(full.max()) + 1) * fine
    margin = fine  # objects resting on the slab start just above its top face
    inwin = pool & (h >= bottom - margin) & (h <= top + margin)
    inwin_idx = np.flatnonzero(inwin)
    slab = np.zeros(len(means), bool)
    slab[inwin_idx[fp[cell_of(inwin)]]] = True
    return slab, (float(coef[0]), float(coef[1]), float(coef[2]), bottom, top)


# --- clustering ------------------------------------------------------------------------------

def _robust_diagonal(means: np.ndarray) -> float:
    lo, hi = np.percentile(means, 1, axis=0), np.percentile(means, 99, axis=0)
    return float(np.linalg.norm(hi - lo))


def _link_radius(pts: np.ndarray, p: CandidateParams) -> float:
    if len(pts) < 10:
        return 1e-6
    rng = np.random.default_rng(0)
    sample = pts[rng.choice(len(pts), size=min(len(pts), 4000), replace=False)]
    k = min(9, len(pts))
    d, _ = cKDTree(pts).query(sample, k=k)
    r = float(np.median(d[:, -1])) * p.link_radius_nn
    return max(r, 1e-6)


def cluster_positions(means: np.ndarray, mask: np.ndarray, radius: float, k: int = 10) -> np.ndarray:
    """Connected components (ids 1..K, largest first) of the k-nearest-within-radius graph over ``mask``.

    The kNN graph capped at ``radius`` has N*k edges at most (a full radius graph
    has tens of millions on dense captures) and connects the same objects.
    """
    labels = np.zeros(len(means), np.int32)
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return labels
    rows, cols = knn_edges(means[idx], radius, k)
    graph = csr_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(idx.size, idx.size))
    _, comp = connected_components(graph, directed=True, connection="weak")
    labels[idx] = _relabel_by_size(comp)
    return labels


def knn_edges(pts: np.ndarray, radius: float, k: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Directed edges (i, j) from each point to its k nearest others within ``radius``."""
    kk = min(k + 1, len(pts))
    d, j = cKDTree(pts).query(pts, k=kk, distance_upper_bound=radius, workers=-1)
    d, j = d.reshape(len(pts), kk), j.reshape(len(pts), kk)
    ok = np.isfinite(d)
    ok[:, 0] &= j[:, 0] != np.arange(len(pts))  # drop self edges
    rows = np.repeat(np.arange(len(pts)), kk)[ok.ravel()]
    return rows, j[ok]


def _relabel_by_size(comp: np.ndarray) -> np.ndarray:
    """Component ids -> 1..K ordered by decreasing size (0 stays 0 if given as -1)."""
    valid = comp >= 0
    counts = np.bincount(comp[valid])
    order = np.argsort(-counts, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(1, len(order) + 1)
    out = np.zeros(len(comp), np.int32)
    out[valid] = rank[comp[valid]]
    return out


def split_by_color(means, rgb, labels, radius, p: CandidateParams, depth: int = 2) -> np.ndarray:
    """Split clusters whose colour halves are spatially coherent (touching objects)."""
    out = labels.copy()
    next_id = int(out.max()) + 1
    queue = [(k, depth) for k in range(1, int(out.max()) + 1)]
    min_size = max(p.min_cluster_size * 10, int(p.min_cluster_fraction * len(means) * 5))
    while queue:
        k, d = queue.pop()
        idx = np.flatnonzero(out == k)
        if idx.size < min_size or d == 0:
            continue
        part = _coherent_color_split(means[idx], rgb[idx], radius, p)
        if part is None:
            continue
        out[idx[part]] = next_id
        queue += [(k, d - 1), (next_id, d - 1)]
        next_id += 1
    # re-order by size
    comp = np.where(out > 0, out, -1)
    return _relabel_by_size(comp)


def color_features(rgb: np.ndarray) -> np.ndarray:
    """Opponent chroma (shading-insensitive) plus down-weighted luminance.

    Lit and shadowed sides of one object differ mostly in luminance; two
    objects of different paint differ in chroma.
    """
    rgb = np.asarray(rgb, np.float64)
    total = rgb.sum(axis=1, keepdims=True)
    chroma = rgb / (total + 0.15) - 1.0 / 3.0  # the 0.15 keeps near-black noise from dominating
    return np.concatenate([chroma, 0.1 * total], axis=1)


def _coherent_color_split(pts, rgb, radius, p: CandidateParams):
    rng = np.random.default_rng(0)
    feats = color_features(rgb)
    sub = rng.choice(len(pts), size=min(len(pts), 20000), replace=False)
    if float(np.ptp(feats[sub, :3], axis=0).max()) < p.split_min_chroma:
        return None  # one colour: nothing to split
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore")
        centroids, _ = kmeans2(feats[sub], 2, minit="++", seed=1, iter=20)
    if np.linalg.norm(centroids[0, :3] - centroids[1, :3]) < p.split_min_chroma:
        return None
    assign = np.argmin(((feats[:, None, :] - centroids[None]) ** 2).sum(-1), axis=1).astype(bool)
    frac = assign.mean()
    if min(frac, 1 - frac) < p.split_min_part:
        return None
    rows, cols = knn_edges(pts, radius, k=8)
    if rows.size == 0:
        return None
    # Two rounds of neighbour majority vote: colour noise at the seam is not a cut,
    # while a speckled texture stays mixed.
    deg = np.bincount(rows, minlength=len(pts)) + 1
    for _ in range(2):
        votes = np.bincount(rows, weights=assign[cols].astype(np.float64), minlength=len(pts)) + assign
        assign = votes * 2 > deg
    frac = assign.mean()
    if min(frac, 1 - frac) < p.split_min_part:
        return None
    a, b = assign[rows], assign[cols]
    cut = int(np.sum(a != b))
    within = min(int(np.sum(a & b)), int(np.sum(~a & ~b)))
    if within == 0 or cut / within > p.split_max_cut:
        return None
    return assign


def _absorb_crumbs(means, labels, min_size, reach) -> np.ndarray:
    """Clusters under ``min_size`` join the nearest big cluster within ``reach``, else become 0."""
    counts = np.bincount(labels, minlength=1)
    big = np.flatnonzero(counts >= min_size)
    big = big[big > 0]
    small = (labels > 0) & (counts[labels] < min_size)
    out = labels.copy()
    if not small.any():
        return out
    if big.size == 0:
        out[small] = 0
        return _relabel_by_size(np.where(out > 0, out, -1))
    is_big = np.isin(labels, big)
    tree = cKDTree(means[is_big])
    d, j = tree.query(means[small], k=1, distance_upper_bound=reach)
    ok = np.isfinite(d)
    big_labels = labels[is_big]
    new = np.zeros(int(small.sum()), np.int32)
    new[ok] = big_labels[j[ok]]
    # A crumb joins as a whole: the label most of its points reached.
    crumb_ids = labels[small]
    for cid in np.unique(crumb_ids):
        sel = crumb_ids == cid
        votes = new[sel]
        votes = votes[votes > 0]
        new[sel] = np.bincount(votes).argmax() if votes.size else 0
    out[small] = new
    return _relabel_by_size(np.where(out > 0, out, -1))


def _attach(means, labels, which, reach) -> np.ndarray:
    """Unlabelled Gaussians in ``which`` take the label of the nearest labelled one within ``reach``."""
    out = labels.copy()
    src = labels > 0
    if not src.any() or not which.any():
        return out
    d, j = cKDTree(means[src]).query(means[which], k=1, distance_upper_bound=reach)
    ok = np.isfinite(d)
    vals = np.zeros(int(which.sum()), np.int32)
    vals[ok] = labels[src][j[ok]]
    out[which] = vals
    return out


def _legs_to_supports(means, labels, support_masks, planes, radius):
    """Clusters that belong to a support rather than stand on it join it.

    Two cases, both inside the support's xy extent: pieces that hang under
    or lie in the slab (table legs, a mat's rim), and wide flat leftovers on
    its top (grass tufts, a mat's texture) whose height is small beside their
    width and whose width is a good part of the support's.
    """
    if not support_masks:
        return labels, support_masks
    out = labels.copy()
    masks = [m.copy() for m in support_masks]
    extents = [(means[m, :2].min(0), means[m, :2].max(0)) for m in masks]
    for k in range(1, int(labels.max(initial=0)) + 1):
        idx = np.flatnonzero(labels == k)
        if idx.size == 0:
            continue
        pts = means[idx]
        for si, (m, plane) in enumerate(zip(masks, planes)):
            a, b, c, bottom, top = plane
            s_lo, s_hi = extents[si]
            inside = np.all((pts[:, :2] >= s_lo - radius) & (pts[:, :2] <= s_hi + radius), axis=1).mean()
            if inside < 0.95:
                continue
            h = pts[:, 2] - (pts[:, 0] * a + pts[:, 1] * b + c)
            h_lo, h_hi = np.percentile(h, [2, 98])
            if h.max() < bottom - 3 * radius or h_lo > top + 3 * radius:
                continue  # does not touch the slab
            below = np.percentile(h, 90) <= top + radius
            width = float(np.max(np.percentile(pts[:, :2], 98, axis=0) - np.percentile(pts[:, :2], 2, axis=0)))
            s_width = float(np.max(s_hi - s_lo))
            flat_wide = (h_hi - h_lo) < 0.3 * width and width >= 0.25 * s_width
            if below or flat_wide:
                masks[si][idx] = True
                out[idx] = 0
                break
    return _relabel_by_size(np.where(out > 0, out, -1)), masks


def _reclaim_bases(means, rgb, labels, support_masks, radius):
    """Slab Gaussians touching a candidate and coloured like it rather than like the support
    go back to the candidate: the base of an object resting on a table lies in the table's
    top layer, but its colour says whose it is."""
    if not support_masks or labels.max(initial=0) == 0:
        return labels, support_masks
    out = labels.copy()
    masks = [m.copy() for m in support_masks]
    feats = color_features(rgb)
    obj = labels > 0
    tree = cKDTree(means[obj])
    obj_labels = labels[obj]
    for m in masks:
        idx = np.flatnonzero(m)
        d, j = tree.query(means[idx], k=1, distance_upper_bound=radius, workers=-1)
        near = np.isfinite(d)
        if not near.any():
            continue
        idx, j = idx[near], j[near]
        # Compare with the local colours: the nearest object Gaussian vs the support's mean.
        support_col = np.median(feats[m], axis=0)
        # A support's own colour spread (a speckled mat) is not evidence of another object.
        spread = np.percentile(np.linalg.norm(feats[m] - support_col, axis=1), 90)
        obj_col = feats[np.flatnonzero(obj)[j]]
        to_support = np.linalg.norm(feats[idx] - support_col, axis=1)
        closer = (np.linalg.norm(feats[idx] - obj_col, axis=1) * 1.5 < to_support) & (to_support > spread)
        take = idx[closer]
        out[take] = obj_labels[j[closer]]
        m[take] = False
    return out, masks


# --- assembly -----------------------------------------------------------------------------------

def _assemble(cloud: GaussianCloud, labels, supports, floaters, radius) -> CandidateSet:
    rgb = cloud.base_rgb()
    cands = []
    for k in range(1, int(labels.max(initial=0)) + 1):
        m = labels == k
        cnt = int(m.sum())
        if cnt == 0:
            continue
        pts = cloud.means[m].astype(np.float64)
        col = _mean_color(rgb[m], cloud.opacities[m])
        cands.append(Candidate(
            id=len(cands) + 1, mask=m, count=cnt,
            bbox_min=_r(pts.min(0)), bbox_max=_r(pts.max(0)), center=_r(pts.mean(0)),
            rgb=_r(col, 3), color=dominant_color_name(rgb[m], cloud.opacities[m])))
    sups = []
    for i, (m, plane) in enumerate(supports):
        if not m.any():
            continue
        pts = cloud.means[m].astype(np.float64)
        a, b, c, bottom, top = plane
        ctr = pts.mean(0)
        normal = np.array([-a, -b, 1.0])
        normal /= np.linalg.norm(normal)
        col = _mean_color(rgb[m], cloud.opacities[m])
        sups.append(SupportSurface(
            id=i + 1, mask=m, count=int(m.sum()), height=round(float(a * ctr[0] + b * ctr[1] + c + top), 6),
            normal=_r(normal), bbox_min=_r(pts.min(0)), bbox_max=_r(pts.max(0)), rgb=_r(col, 3),
            color=color_name(col), plane=tuple(float(v) for v in plane)))
    return CandidateSet(cands, sups, np.asarray(floaters, bool), labels.astype(np.int32), float(radius))


def _mean_color(rgb: np.ndarray, opac: np.ndarray) -> np.ndarray:
    w = np.asarray(opac, np.float64) + 1e-6
    return (rgb.astype(np.float64) * w[:, None]).sum(0) / w.sum()


def _r(v, nd: int = 6) -> list[float]:
    return [round(float(x), nd) for x in v]
