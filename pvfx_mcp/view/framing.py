"""Framing: what a view looks at (robust bounds, where an animation goes) and the cameras that frame it.

The one place for bounds and view cameras: every image pvfx makes (overviews,
selection previews, set-of-marks, animation sheets, exports, the CLI) frames
through here, so a pixel picked in one image maps back through the same camera.
"""

from __future__ import annotations

import numpy as np

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.renderer import NAMED_VIEWS, Camera, frame_bbox_camera, orbit_camera

VIEW_NAMES = tuple(NAMED_VIEWS)
FRAME_MARGIN = 1.2  # a little room around what is framed (leaves and tips are not cut)
MARKS_MARGIN = 1.1  # set-of-marks and selection previews add their own context padding
# Percentiles over at most this many points (a fixed subsample): framing a 3M-Gaussian scene
# must not sort 3M x 3 floats per view, and 200k samples pin a percentile far below a pixel.
BOUNDS_SAMPLE = 200_000


def check_view(view: str) -> None:
    if view not in NAMED_VIEWS:
        raise InvalidArgument(f"unknown view {view!r}; views: {', '.join(VIEW_NAMES)}")


def _sample(points: np.ndarray, limit: int = BOUNDS_SAMPLE) -> np.ndarray:
    if len(points) <= limit:
        return points
    step = int(np.ceil(len(points) / limit))
    return points[::step]


def robust_bounds(points: np.ndarray, q: float = 0.5, min_points: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """The box between the q-th and (100-q)-th percentiles per axis: a few stray Gaussians (floaters)
    would otherwise shrink every view. Fewer than ``min_points``: the plain box."""
    points = np.asarray(points)
    if len(points) < min_points:
        return points.min(axis=0), points.max(axis=0)
    s = _sample(points)
    return np.percentile(s, q, axis=0), np.percentile(s, 100.0 - q, axis=0)


MOTION_Q = 2.0  # per-frame percentiles framed: the 2-98th (a few far pieces of debris do not shrink the rest)


def motion_bounds(rest: np.ndarray, moved: list[np.ndarray], q: float = MOTION_Q) -> tuple[np.ndarray, np.ndarray]:
    """What to frame for an animation: the union over the clip of where the animated selection goes.

    Each sampled frame contributes the box between its q-th and (100-q)-th percentiles per axis, so a
    selection that rises, tips or spreads (smoke) stays in frame at every time, while the few far-flung
    pieces of an explosion or stray Gaussians of a loose selection do not shrink it to a speck.
    """
    lo, hi = robust_bounds(rest)
    if moved:
        per = max(200, BOUNDS_SAMPLE // len(moved))
        for m in moved:
            pts = _sample(np.asarray(m), per)
            if len(pts) < 20:
                continue
            flo, fhi = robust_bounds(pts, q=q, min_points=200)
            lo, hi = np.minimum(lo, flo), np.maximum(hi, fhi)
    return lo, hi


def in_frame_share(points: np.ndarray, cam: Camera, limit: int = BOUNDS_SAMPLE) -> float:
    """Share of (a sample of) ``points`` in front of ``cam`` and inside its image: 1.0 = all in view."""
    pts = _sample(np.asarray(points), limit).astype(np.float64)  # sample first: 3M centres in float64 are 72 MB
    if not len(pts):
        return 1.0
    c = pts @ cam.viewmat[:3, :3].T + cam.viewmat[:3, 3]
    z = c[:, 2]
    front = z > 1e-6
    zs = np.where(front, z, 1.0)
    u, v = cam.fx * c[:, 0] / zs + cam.cx, cam.fy * c[:, 1] / zs + cam.cy
    inside = front & (u >= 0) & (u <= cam.width) & (v >= 0) & (v <= cam.height)
    return float(inside.mean())


def framing_margin(margin: float | None = None, zoom: float | None = None) -> float:
    """The camera's margin factor from a user's ``margin`` (room around what is framed, as a fraction of it;
    default 0.2) and ``zoom`` (> 1 closer, < 1 farther)."""
    m = FRAME_MARGIN - 1.0 if margin is None else float(margin)
    z = 1.0 if zoom is None else float(zoom)
    if not (np.isfinite(m) and 0.0 <= m <= 4.0):
        raise InvalidArgument(f"margin must be between 0 and 4 (a fraction of what is framed), got {margin}")
    if not (np.isfinite(z) and 0.1 <= z <= 10.0):
        raise InvalidArgument(f"zoom must be between 0.1 and 10 (> 1 closer), got {zoom}")
    return (1.0 + m) / z


def view_camera(view: str, lo, hi, width: int, height: int | None = None, margin: float = FRAME_MARGIN,
                fov_deg: float = 40.0) -> Camera:
    """The named view (canonical frame) as close as it can be with the box [lo, hi] in frame."""
    check_view(view)
    az, el = NAMED_VIEWS[view]
    return frame_bbox_camera(lo, hi, az, el, width, height or width, fov_deg=fov_deg, margin=margin)


def framed_camera(azimuth_deg: float, elevation_deg: float, lo, hi, width: int, height: int,
                  margin: float = MARKS_MARGIN, fov_deg: float = 40.0) -> Camera:
    """Any orbit angle, as close as it can be with the box [lo, hi] in frame."""
    return frame_bbox_camera(lo, hi, azimuth_deg, elevation_deg, width, height, fov_deg=fov_deg, margin=margin)


def orbit_at(target, azimuth_deg: float, elevation_deg: float, distance: float, width: int, height: int,
             fov_deg: float = 40.0) -> Camera:
    """An orbit camera at an explicit distance from ``target``."""
    return orbit_camera(target, azimuth_deg, elevation_deg, distance, width=width, height=height, fov_deg=fov_deg)


def orbit_path(target, distance: float, elevation_deg: float, n_frames: int, turns: float = 1.0,
               start_azimuth_deg: float = 0.0, width: int = 512, height: int = 512, fov_deg: float = 40.0,
               up=(0.0, 0.0, 1.0)) -> list[Camera]:
    """One camera per frame circling ``target`` (azimuth 0 = front, 90 = left). The last frame stops one
    step short of ``turns`` full circles, so a looping video does not repeat a frame."""
    if n_frames < 1:
        raise InvalidArgument(f"n_frames must be >= 1, got {n_frames}")
    step = 360.0 * float(turns) / n_frames
    return [orbit_camera(target, start_azimuth_deg + i * step, elevation_deg, distance, up, width, height, fov_deg)
            for i in range(n_frames)]


def orbit_framing(lo, hi, view: str) -> tuple[np.ndarray, float, float, float]:
    """(target, distance, elevation, start azimuth) of an orbit that keeps the box in frame from the view."""
    check_view(view)
    centre = (np.asarray(lo) + np.asarray(hi)) / 2
    radius = float(np.linalg.norm(np.asarray(hi) - np.asarray(lo))) / 2 + 1e-6
    az0, el = NAMED_VIEWS[view]
    return centre, radius / np.tan(np.radians(20.0)) * 1.05, el, az0
