"""Pinhole cameras (OpenCV axes) and the view helpers the rest of pvfx speaks.

A ``Camera`` is intrinsics plus a 4x4 world-to-camera matrix with x right,
y down, z forward; pixel centres sit at +0.5. Views are built in the pvfx
canonical frame (+z up, +x forward, +y left): azimuth 0 puts the camera on +x
looking back at the target, azimuth 90 on +y, elevation positive is above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

# (azimuth_deg, elevation_deg) around the target, canonical frame.
_SIDE_ELEVATION = 20.0
NAMED_VIEWS: dict[str, tuple[float, float]] = {
    "front": (0.0, _SIDE_ELEVATION),
    "front-left": (45.0, _SIDE_ELEVATION),
    "left": (90.0, _SIDE_ELEVATION),
    "back-left": (135.0, _SIDE_ELEVATION),
    "back": (180.0, _SIDE_ELEVATION),
    "back-right": (225.0, _SIDE_ELEVATION),
    "right": (270.0, _SIDE_ELEVATION),
    "front-right": (315.0, _SIDE_ELEVATION),
    # Not exactly 90: the up vector stays well defined (image top = -x, the back).
    "top": (0.0, 89.9),
}

_JSON_KEYS = ("fx", "fy", "cx", "cy", "width", "height", "viewmat")


def fov_limits(fx: float, fy: float, cx: float, cy: float, width: int, height: int) -> tuple[float, ...]:
    """(x lo, x hi, y lo, y hi): 1.3x an image's field of view in x/z and y/z (the EWA Jacobian's clamp)."""
    tx, ty = 0.3 * 0.5 * width / fx, 0.3 * 0.5 * height / fy
    return (-(cx / fx + tx), (width - cx) / fx + tx, -(cy / fy + ty), (height - cy) / fy + ty)


@dataclass
class Camera:
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    viewmat: np.ndarray  # (4, 4) float64, world -> camera, OpenCV axes
    # x/z and y/z bounds of the perspective Jacobian's clamp (``projection``) when they are not this
    # camera's own: a band of a taller image (``band``) clamps as the whole image does, so its pixels
    # are the whole render's.
    fov_limits: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        self.viewmat = np.asarray(self.viewmat, dtype=np.float64).reshape(4, 4)
        self.width = int(self.width)
        self.height = int(self.height)
        self.fx, self.fy, self.cx, self.cy = (float(v) for v in (self.fx, self.fy, self.cx, self.cy))
        if self.fov_limits is not None:
            self.fov_limits = tuple(float(v) for v in self.fov_limits)

    @property
    def position(self) -> np.ndarray:
        """Camera centre in world coordinates, (3,)."""
        rot, t = self.viewmat[:3, :3], self.viewmat[:3, 3]
        return -rot.T @ t

    @property
    def jacobian_limits(self) -> tuple[float, float, float, float]:
        """(x lo, x hi, y lo, y hi) that x/z and y/z are clamped to in the EWA Jacobian: 1.3x the field of
        view, as gsplat (far off-screen Gaussians do not explode)."""
        if self.fov_limits is not None:
            return self.fov_limits
        return fov_limits(self.fx, self.fy, self.cx, self.cy, self.width, self.height)

    def band(self, y0: int, y1: int) -> "Camera":
        """Rows ``y0`` to ``y1`` (exclusive) of this camera's image, as a camera of its own: rendered, it
        gives exactly those rows of the whole render (the same projection, clamps included)."""
        y0, y1 = int(y0), int(y1)
        if not 0 <= y0 < y1 <= self.height:
            raise ValueError(f"band rows {y0}..{y1} are not inside 0..{self.height}")
        return replace(self, cy=self.cy - y0, height=y1 - y0, viewmat=self.viewmat.copy(),
                       fov_limits=self.jacobian_limits)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def with_size(self, width: int, height: int) -> "Camera":
        """Same view at another resolution (intrinsics rescaled per axis)."""
        sx, sy = width / self.width, height / self.height
        return Camera(self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy, width, height, self.viewmat.copy())

    def to_json(self) -> dict:
        return {
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "width": self.width,
            "height": self.height,
            "viewmat": self.viewmat.tolist(),
        }

    @classmethod
    def from_json(cls, data: dict) -> "Camera":
        if not isinstance(data, dict):
            raise ValueError(f"camera JSON must be an object with keys {list(_JSON_KEYS)}, got {type(data).__name__}")
        missing = [k for k in _JSON_KEYS if k not in data]
        if missing:
            raise ValueError(f"camera JSON is missing {missing}; expected keys {list(_JSON_KEYS)}")
        vals = {}
        for k in ("fx", "fy", "cx", "cy"):
            v = data[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"camera JSON '{k}' must be a finite number, got {v!r}")
            vals[k] = float(v)
        if vals["fx"] <= 0 or vals["fy"] <= 0:
            raise ValueError(f"camera focal lengths must be > 0, got fx={vals['fx']}, fy={vals['fy']}")
        for k in ("width", "height"):
            v = data[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v) or not 1 <= v <= 16384:
                raise ValueError(f"camera JSON '{k}' must be an integer in 1..16384, got {v!r}")
            vals[k] = int(v)
        try:
            vm = np.array(data["viewmat"], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"camera JSON 'viewmat' must be a 4x4 nested list of numbers ({exc})") from None
        if vm.shape != (4, 4) or not np.all(np.isfinite(vm)):
            raise ValueError(f"camera JSON 'viewmat' must be a finite 4x4 nested list, got shape {vm.shape}")
        rot = vm[:3, :3]
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-4) or not np.allclose(vm[3], [0, 0, 0, 1], atol=1e-6):
            raise ValueError("camera JSON 'viewmat' must be a rigid world-to-camera transform (rotation + translation, last row 0 0 0 1)")
        return cls(viewmat=vm, **vals)


def _normalize(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise ValueError("zero-length vector (eye == target?)")
    return v / n


def _intrinsics(width: int, height: int, fov_deg: float) -> tuple[float, float, float, float]:
    """fov_deg is the vertical field of view; square pixels, centred principal point."""
    if not 1.0 <= fov_deg <= 170.0:
        raise ValueError(f"fov_deg must be in [1, 170], got {fov_deg}")
    f = 0.5 * height / math.tan(math.radians(fov_deg) / 2)
    return f, f, width / 2.0, height / 2.0


def look_at(eye, target, up=(0.0, 0.0, 1.0), width: int = 512, height: int = 512, fov_deg: float = 40.0) -> Camera:
    eye = np.asarray(eye, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    up = _normalize(np.asarray(up, dtype=np.float64))
    forward = _normalize(target - eye)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:  # looking along up: pick any perpendicular
        alt = np.array([1.0, 0.0, 0.0]) if abs(forward[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        right = np.cross(forward, alt)
    right = _normalize(right)
    down = np.cross(forward, right)
    viewmat = np.eye(4)
    viewmat[:3, :3] = np.stack([right, down, forward])
    viewmat[:3, 3] = -viewmat[:3, :3] @ eye
    fx, fy, cx, cy = _intrinsics(width, height, fov_deg)
    return Camera(fx, fy, cx, cy, width, height, viewmat)


def _orbit_basis(up) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, left, up) axes of the orbit: azimuth 0 along forward, 90 along left."""
    up = _normalize(np.asarray(up, dtype=np.float64))
    ref = np.array([1.0, 0.0, 0.0])
    if abs(ref @ up) > 0.99:
        ref = np.array([0.0, 1.0, 0.0])
    fwd = _normalize(ref - (ref @ up) * up)
    left = np.cross(up, fwd)
    return fwd, left, up


def _orbit_dir(azimuth_deg: float, elevation_deg: float, up) -> tuple[np.ndarray, np.ndarray]:
    fwd, left, upv = _orbit_basis(up)
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    d = math.cos(el) * (math.cos(az) * fwd + math.sin(az) * left) + math.sin(el) * upv
    return d, upv


def orbit_camera(target, azimuth_deg: float, elevation_deg: float, distance: float, up=(0.0, 0.0, 1.0),
                 width: int = 512, height: int = 512, fov_deg: float = 40.0) -> Camera:
    if not distance > 0:
        raise ValueError(f"orbit distance must be > 0, got {distance}")
    target = np.asarray(target, dtype=np.float64)
    d, upv = _orbit_dir(azimuth_deg, elevation_deg, up)
    return look_at(target + distance * d, target, upv, width, height, fov_deg)


def frame_bbox_camera(bbox_min, bbox_max, azimuth_deg: float, elevation_deg: float, width: int = 512,
                      height: int = 512, fov_deg: float = 40.0, margin: float = 1.1, up=(0.0, 0.0, 1.0)) -> Camera:
    """Orbit camera aimed at the box centre, as close as it can be with every corner in frame."""
    lo = np.asarray(bbox_min, dtype=np.float64)
    hi = np.asarray(bbox_max, dtype=np.float64)
    if lo.shape != (3,) or hi.shape != (3,) or np.any(hi < lo):
        raise ValueError(f"bbox must be two 3-vectors with min <= max, got {lo} and {hi}")
    centre = (lo + hi) / 2
    extent = np.maximum(hi - lo, 1e-6)
    # Camera axes at unit distance tell us the corners' offsets in camera space.
    probe = orbit_camera(centre, azimuth_deg, elevation_deg, 1.0, up, width, height, fov_deg)
    rot = probe.viewmat[:3, :3]
    corners = centre + (np.array([[i, j, k] for i in (-.5, .5) for j in (-.5, .5) for k in (-.5, .5)]) * extent)
    off = (corners - centre) @ rot.T  # (8, 3) offsets along right, down, forward
    tan_x = (width / 2) / probe.fx / margin
    tan_y = (height / 2) / probe.fy / margin
    # Corner at depth d + off_z must satisfy |off_x| <= tan_x (d + off_z): d >= |off_x|/tan_x - off_z.
    need = np.maximum(np.abs(off[:, 0]) / tan_x, np.abs(off[:, 1]) / tan_y) - off[:, 2]
    dist = max(float(need.max()), float(np.linalg.norm(extent)) * 0.5 + 0.05)
    return orbit_camera(centre, azimuth_deg, elevation_deg, dist, up, width, height, fov_deg)


def named_view_camera(name: str, bbox_min, bbox_max, width: int = 512, height: int = 512, fov_deg: float = 40.0,
                      up=(0.0, 0.0, 1.0)) -> Camera:
    if name not in NAMED_VIEWS:
        raise ValueError(f"unknown view {name!r}; valid names: {', '.join(NAMED_VIEWS)}")
    az, el = NAMED_VIEWS[name]
    return frame_bbox_camera(bbox_min, bbox_max, az, el, width, height, fov_deg, up=up)
