"""Refining a selection: grow/shrink by distance, outliers, largest part, colour, pixel picks.

All functions take the canonical ``GaussianCloud`` and a boolean mask and return
a new mask; distances are in scene units. Box add/remove is
``masks.combine(mask, masks.select_box(...), "union"/"subtract")``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene.model import GaussianCloud
from pvfx_mcp.selection.candidates import knn_edges
from pvfx_mcp.selection.masks import as_mask


def _distance(value, name: str = "distance") -> float:
    try:
        d = float(value)
    except (TypeError, ValueError):
        raise InvalidArgument(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(d) or d < 0:
        raise InvalidArgument(f"{name} must be a finite number >= 0, got {value!r}")
    return d


def _near(cloud: GaussianCloud, candidates: np.ndarray, targets: np.ndarray, d: float) -> np.ndarray:
    """Indices (from ``candidates``) of the Gaussians within ``d`` of any ``targets`` centre."""
    dist, _ = cKDTree(cloud.means[targets]).query(cloud.means[candidates], k=1,
                                                  distance_upper_bound=d * (1 + 1e-9), workers=-1)
    return candidates[np.isfinite(dist)]


def grow(cloud: GaussianCloud, mask, distance: float) -> np.ndarray:
    """Add every Gaussian whose centre is within ``distance`` of a selected centre."""
    mask = as_mask(mask, cloud.n)
    d = _distance(distance)
    if not mask.any() or mask.all() or d == 0:
        return mask.copy()
    out = mask.copy()
    out[_near(cloud, np.flatnonzero(~mask), mask, d)] = True
    return out


def shrink(cloud: GaussianCloud, mask, distance: float) -> np.ndarray:
    """Remove every selected Gaussian within ``distance`` of an unselected one (erosion)."""
    mask = as_mask(mask, cloud.n)
    d = _distance(distance)
    if not mask.any() or mask.all() or d == 0:
        return mask.copy()
    out = mask.copy()
    out[_near(cloud, np.flatnonzero(mask), ~mask, d)] = False
    return out


def drop_outliers(cloud: GaussianCloud, mask, k: int = 8, std_ratio: float = 2.0,
                  keep_overlapping: bool = True) -> np.ndarray:
    """Statistical outlier removal: drop selected Gaussians whose mean distance to their
    k nearest selected neighbours exceeds mean + std_ratio * std over the selection, except (with
    ``keep_overlapping``) large splats whose 3-sigma extent reaches the rest of the selection."""
    mask = as_mask(mask, cloud.n)
    std_ratio = _distance(std_ratio, "std_ratio")
    if int(k) < 1:
        raise InvalidArgument(f"k must be >= 1, got {k}")
    sel = np.flatnonzero(mask)
    if sel.size <= int(k) + 1:
        return mask.copy()
    pts = cloud.means[sel]
    d, _ = cKDTree(pts).query(pts, k=int(k) + 1, workers=-1)
    mean_d = d[:, 1:].mean(axis=1)
    limit = mean_d.mean() + std_ratio * mean_d.std()
    flagged = mean_d > limit
    if keep_overlapping and flagged.any() and (~flagged).any():
        # A large soft splat sits far from its neighbours' centres but covers the object's surface: it
        # carries the object's look. Kept when its 3-sigma extent reaches a kept centre.
        reach = 3.0 * np.asarray(cloud.scales[sel[flagged]], np.float64).max(axis=1)
        gap, _ = cKDTree(pts[~flagged]).query(pts[flagged], k=1, workers=-1)
        flagged[np.flatnonzero(flagged)[gap <= reach]] = False
    out = mask.copy()
    out[sel[flagged]] = False
    return out


def default_link_radius(cloud: GaussianCloud, mask) -> float:
    """3x the median 8th-neighbour spacing inside the selection (what candidates use)."""
    pts = cloud.means[as_mask(mask, cloud.n)]
    if len(pts) < 10:
        return 0.0
    rng = np.random.default_rng(0)
    sample = pts[rng.choice(len(pts), size=min(len(pts), 4000), replace=False)]
    d, _ = cKDTree(pts).query(sample, k=9)
    return float(np.median(d[:, -1])) * 3.0


def connected_parts(cloud: GaussianCloud, mask, radius: float | None = None) -> np.ndarray:
    """(N,) int32 part ids over the selection (1 = largest), 0 outside it."""
    mask = as_mask(mask, cloud.n)
    sel = np.flatnonzero(mask)
    out = np.zeros(cloud.n, np.int32)
    if sel.size == 0:
        return out
    r = default_link_radius(cloud, mask) if radius is None else _distance(radius, "radius")
    if r <= 0 or sel.size < 2:
        out[sel] = 1
        return out
    rows, cols = knn_edges(cloud.means[sel], r, k=10)
    g = csr_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(sel.size, sel.size))
    _, comp = connected_components(g, directed=True, connection="weak")
    counts = np.bincount(comp)
    rank = np.empty(len(counts), np.int32)
    rank[np.argsort(-counts, kind="stable")] = np.arange(1, len(counts) + 1)
    out[sel] = rank[comp]
    return out


def keep_largest_part(cloud: GaussianCloud, mask, radius: float | None = None) -> np.ndarray:
    """The largest connected part of the selection (radius graph, default spacing from the selection)."""
    return connected_parts(cloud, mask, radius) == 1


COLOR_SPACES = ("chroma", "rgb")


def select_color(cloud: GaussianCloud, reference_rgb, tolerance: float = 0.1, within=None,
                 space: str = "chroma") -> np.ndarray:
    """Gaussians whose base colour is within ``tolerance`` of ``reference_rgb`` (RGB in [0, 1]).

    ``space="chroma"`` (default) compares shading-insensitive chromaticity, so the lit
    and shadowed sides of a red ball both count as red; ``"rgb"`` is plain Euclidean RGB.
    """
    from pvfx_mcp.selection.candidates import color_features

    ref = np.asarray(reference_rgb, dtype=np.float64).reshape(-1)
    if ref.shape != (3,) or not np.all(np.isfinite(ref)):
        raise InvalidArgument(f"reference colour must be 3 finite numbers in [0, 1], got {reference_rgb!r}")
    if space not in COLOR_SPACES:
        raise InvalidArgument(f"unknown colour space {space!r}; use one of {', '.join(COLOR_SPACES)}")
    tol = _distance(tolerance, "tolerance")
    rgb = cloud.base_rgb().astype(np.float64)
    if space == "chroma":
        d = np.linalg.norm(color_features(rgb)[:, :3] - color_features(ref[None])[0, :3], axis=1)
    else:
        d = np.linalg.norm(rgb - ref, axis=1)
    out = d <= tol
    if within is not None:
        out &= as_mask(within, cloud.n, "region")
    return out


def color_of(cloud: GaussianCloud, gaussian_id: int) -> np.ndarray:
    gid = int(gaussian_id)
    if not 0 <= gid < cloud.n:
        raise InvalidArgument(f"Gaussian id {gaussian_id} out of range 0..{cloud.n - 1}")
    return cloud.base_rgb()[gid]


# --- pixel picks ------------------------------------------------------------------------------

@dataclass
class PixelHit:
    gaussian_id: int  # the Gaussian that dominates the pixel
    depth: float  # camera-space depth of that Gaussian
    position: list[float]  # its centre (canonical)


def pixel_hit(cloud: GaussianCloud, camera, u: float, v: float, top_id=None, sh_dir_transform=None) -> PixelHit | None:
    """The Gaussian that dominates pixel (u, v) of ``camera`` (renders unless ``top_id`` is given).

    Returns None when the pixel shows only background.
    """
    uu, vv = _pixel(camera, u, v)
    if top_id is None:
        top_id = _render_top_id(cloud, camera, sh_dir_transform)
    top = np.asarray(top_id.cpu().numpy() if hasattr(top_id, "cpu") else top_id)
    gid = int(top[vv, uu])
    if gid < 0:
        return None
    cam_pt = camera.viewmat[:3, :3] @ cloud.means[gid].astype(np.float64) + camera.viewmat[:3, 3]
    return PixelHit(gid, float(cam_pt[2]), [float(x) for x in cloud.means[gid]])


def pick_pixel(cloud: GaussianCloud, camera, u: float, v: float, radius_px: float = 4.0,
               depth_tolerance: float | None = None, top_id=None, sh_dir_transform=None) -> np.ndarray:
    """Gaussians under pixel (u, v): the dominating one plus those that project within
    ``radius_px`` of the pixel and lie within ``depth_tolerance`` (scene units, default
    2% of the scene's diagonal) of its depth. Empty when the pixel shows background."""
    radius_px = _distance(radius_px, "radius_px")
    hit = pixel_hit(cloud, camera, u, v, top_id, sh_dir_transform)
    out = np.zeros(cloud.n, bool)
    if hit is None:
        return out
    if depth_tolerance is None:
        lo, hi = cloud.bbox()
        depth_tolerance = 0.02 * float(np.linalg.norm(hi - lo))
    tol = _distance(depth_tolerance, "depth_tolerance")
    pc = cloud.means.astype(np.float64) @ camera.viewmat[:3, :3].T + camera.viewmat[:3, 3]
    z = pc[:, 2]
    front = z > 1e-6
    px = np.where(front, camera.fx * pc[:, 0] / np.where(front, z, 1) + camera.cx, np.inf)
    py = np.where(front, camera.fy * pc[:, 1] / np.where(front, z, 1) + camera.cy, np.inf)
    near = ((px - u) ** 2 + (py - v) ** 2 <= radius_px ** 2) & (np.abs(z - hit.depth) <= tol)
    out[near] = True
    out[hit.gaussian_id] = True
    return out


def _pixel(camera, u, v) -> tuple[int, int]:
    try:
        uf, vf = float(u), float(v)
    except (TypeError, ValueError):
        raise InvalidArgument(f"pixel must be two numbers, got ({u!r}, {v!r})") from None
    if not (np.isfinite(uf) and np.isfinite(vf)) or not (0 <= uf < camera.width and 0 <= vf < camera.height):
        raise InvalidArgument(f"pixel ({u}, {v}) is outside the {camera.width}x{camera.height} view")
    return int(uf), int(vf)


def _render_top_id(cloud: GaussianCloud, camera, sh_dir_transform=None):
    from pvfx_mcp.view import render_gaussians

    out = render_gaussians(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh, camera,
                           sh_dir_transform=sh_dir_transform, need_top=True)
    return out.top_id
