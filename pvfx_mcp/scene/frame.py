"""The canonical frame: +z up, +x forward, +y left, scene units as stored.

``CanonicalFrame`` maps a file's coordinates to the canonical frame by a proper
rotation followed by an optional translation:

    canonical = rotation @ file_point + offset

The rotation brings the file's up axis to +z and, when the object's facing is
stated (``forward``, a file axis perpendicular to up), that axis to +x, so the
object's front is seen in the ``front`` view. Without ``forward`` it is the
minimal rotation that brings up to +z (180 degrees about x for up = -z), and
``forward_axis`` reports which file axis that makes +x.

Centring (``center``): ``"bbox"`` (or ``True``) moves the bounding-box centre
of the Gaussian means to the origin; ``"bottom"`` moves the centre of the
bbox's bottom face there (the scene then stands on z = 0). Means, quaternions
(composed with the frame rotation) and normals move; scales, opacities and SH
coefficients do not: SH stays in the file frame and the renderer turns view
directions back with ``sh_dir_transform`` (canonical -> file rotation).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene.model import GaussianCloud

if TYPE_CHECKING:
    from pvfx_mcp.scene.orientation import UpDetection

AXES = ("+x", "-x", "+y", "-y", "+z", "-z")
CENTER_MODES = ("none", "bbox", "bottom")


def axis_vector(axis: str) -> np.ndarray:
    """'+y' -> (0, 1, 0); accepts 'y' for '+y' and any case."""
    a = normalize_axis_name(axis)
    v = np.zeros(3)
    v["xyz".index(a[1])] = 1.0 if a[0] == "+" else -1.0
    return v


def normalize_axis_name(axis: str, what: str = "up") -> str:
    a = str(axis).strip().lower()
    if len(a) == 1:
        a = "+" + a
    if a not in AXES:
        raise InvalidArgument(f"unknown {what} axis {axis!r}; use one of {', '.join(AXES)}")
    return a


def rotation_for_up(axis: str) -> np.ndarray:
    """Proper 3x3 rotation (file -> canonical) taking the file's ``axis`` to +z.

    The minimal rotation (about the axis perpendicular to both); for -z it is
    180 degrees about x. Entries are exactly 0 or +-1.
    """
    u = axis_vector(axis)
    z = np.array([0.0, 0.0, 1.0])
    if u[2] == 1.0:
        return np.eye(3)
    if u[2] == -1.0:
        return np.diag([1.0, -1.0, -1.0])
    k = np.cross(u, z)  # unit: u is perpendicular to z
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + kx + kx @ kx  # Rodrigues at 90 degrees: I + sin*K + (1 - cos)*K^2


def rotation_for(up: str, forward: str | None = None) -> np.ndarray:
    """File -> canonical rotation: ``up`` to +z and ``forward`` (perpendicular to it) to +x."""
    if forward is None:
        return rotation_for_up(up)
    u, f = axis_vector(up), axis_vector(forward)
    if abs(u @ f) > 0.5:
        raise InvalidArgument(
            f"forward {normalize_axis_name(forward)!r} is not perpendicular to up {normalize_axis_name(up)!r}; "
            f"use one of {', '.join(perpendicular_axes(up))}")
    return np.stack([f, np.cross(u, f), u])  # rows: canonical x, y (= z cross x), z in file coordinates


def perpendicular_axes(axis: str) -> list[str]:
    """The four file axes a ``forward`` may be when ``axis`` is up."""
    a = normalize_axis_name(axis)
    return [b for b in AXES if b[1] != a[1]]


def axis_of(v: np.ndarray) -> str:
    """'+x' ... '-z' for an axis-aligned vector."""
    i = int(np.argmax(np.abs(v)))
    return ("+" if v[i] > 0 else "-") + "xyz"[i]


def quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of a proper rotation matrix (Shepperd's method), float64."""
    m = np.asarray(r, dtype=np.float64)
    tr = np.trace(m)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q / np.linalg.norm(q)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b for (w, x, y, z); a may be (4,) and b (N, 4)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_left_matrix(a: np.ndarray) -> np.ndarray:
    """4x4 M with quat_multiply(a, b) == b @ M.T for (w, x, y, z) quaternions."""
    w, x, y, z = np.asarray(a, np.float64)
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def rotate_cloud(cloud: GaussianCloud, rotation: np.ndarray, offset: np.ndarray) -> GaussianCloud:
    """Cloud with means -> R @ m + offset and orientations composed with R."""
    r = np.asarray(rotation, np.float64)
    off = np.asarray(offset, np.float64)
    identity = np.array_equal(r, np.eye(3))
    if identity:
        quats = cloud.quats.copy()
        means = cloud.means.astype(np.float64)
    else:
        # q' = q_r * q as one 4x4 product in float32. einsum, not matmul: BLAS is ~10x slower on an
        # (N, 4) x (4, 4) product here, and a 3M-Gaussian scene should turn in a fraction of a second.
        left = quat_left_matrix(quat_from_matrix(r)).astype(np.float32)
        quats = np.einsum("ij,nj->ni", left, cloud.quats.astype(np.float32, copy=False))
        quats /= np.linalg.norm(quats, axis=1, keepdims=True)
        means = np.einsum("ij,nj->ni", r, cloud.means.astype(np.float64))
    means = means + off if np.any(off) else means
    extra = dict(cloud.extra)
    if not identity and all(k in extra for k in ("nx", "ny", "nz")):
        normals = np.einsum("ij,nj->ni", r, np.stack([extra[k] for k in ("nx", "ny", "nz")], axis=1).astype(np.float64))
        for i, k in enumerate(("nx", "ny", "nz")):
            extra[k] = normals[:, i].astype(extra[k].dtype)
    return replace(cloud, means=means.astype(np.float32), quats=quats, extra=extra)


@dataclass
class CanonicalFrame:
    """File frame -> canonical frame (+z up, +x forward, +y left)."""

    up_axis: str = "+z"  # the file's axis that points up
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))  # file -> canonical
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))  # added after rotating
    confidence: float = 1.0  # 0..1; 1 when the user stated the axis
    method: str = "user"  # "user" | "detected" | "builtin"
    cue: str = "stated by the user"
    center: str = "none"  # "none" | "bbox" | "bottom"
    forward_stated: bool = False  # True when the object's facing was given (forward=)
    # What detection found (every candidate and cue) when the axis was detected; None when stated.
    detection: "UpDetection | None" = field(default=None, repr=False, compare=False)

    @classmethod
    def for_up(
        cls,
        up_axis: str,
        confidence: float = 1.0,
        method: str = "user",
        cue: str = "stated by the user",
        forward: str | None = None,
    ) -> "CanonicalFrame":
        axis = normalize_axis_name(up_axis)
        fwd = normalize_axis_name(forward, "forward") if forward is not None else None
        return cls(axis, rotation_for(axis, fwd), np.zeros(3), float(confidence), method, cue,
                   forward_stated=fwd is not None)

    @property
    def forward_axis(self) -> str:
        """The file axis that canonical +x (the front) comes from."""
        return axis_of(self.rotation[0])

    def file_axis_of(self, canonical_direction: str) -> str:
        """The file axis that a canonical direction ('+x', '-y', ...) comes from."""
        return axis_of(self.rotation.T @ axis_vector(canonical_direction))

    def centred_on(self, file_means: np.ndarray, mode: str | bool) -> "CanonicalFrame":
        """Same rotation, with the offset that centres these (file-frame) means."""
        mode = center_mode(mode)
        if mode == "none":
            return replace(self, offset=np.zeros(3), center="none")
        pts = np.einsum("ij,nj->ni", self.rotation, file_means.astype(np.float64))
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        target = (lo + hi) / 2
        if mode == "bottom":
            target[2] = lo[2]
        return replace(self, offset=-target, center=mode)

    @property
    def sh_dir_transform(self) -> np.ndarray:
        """Canonical -> file rotation for view directions (what the renderer takes)."""
        return self.rotation.T.copy()

    def points_to_canonical(self, p: np.ndarray) -> np.ndarray:
        return np.asarray(p, np.float64) @ self.rotation.T + self.offset

    def points_to_file(self, p: np.ndarray) -> np.ndarray:
        return (np.asarray(p, np.float64) - self.offset) @ self.rotation

    def to_canonical(self, cloud: GaussianCloud) -> GaussianCloud:
        return rotate_cloud(cloud, self.rotation, self.offset)

    def to_file(self, cloud: GaussianCloud) -> GaussianCloud:
        """Back to the file's own frame (for exports)."""
        r_inv = self.rotation.T
        shifted = rotate_cloud(cloud, np.eye(3), -self.offset)
        return rotate_cloud(shifted, r_inv, np.zeros(3))

    def to_dict(self) -> dict:
        return {
            "up_axis": self.up_axis,
            "forward_axis": self.forward_axis,
            "forward_stated": self.forward_stated,
            "confidence": round(float(self.confidence), 3),
            "method": self.method,
            "cue": self.cue,
            "center": self.center,
            "rotation": self.rotation.tolist(),
            "offset": [float(v) for v in self.offset],
        }


def center_mode(mode: str | bool | None) -> str:
    if mode is True:
        return "bbox"
    if mode in (False, None):
        return "none"
    m = str(mode).lower()
    if m not in CENTER_MODES:
        raise InvalidArgument(f"unknown centring {mode!r}; use one of {', '.join(CENTER_MODES)}")
    return m
