"""Surfaces covered with flat Gaussians, for procedurally generated scenes.

A surface is a parametric map f(u, v) -> points. ``sample_surface`` places
points about ``spacing`` apart (systematic sampling over a fine grid weighted
by area, jittered inside each cell), with the tangent along u and the normal
from the partial derivatives. ``SurfaceSamples`` then become Gaussians that
lie in the tangent plane (thin axis along the normal), big enough to overlap
their neighbours so the surface has no holes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from pvfx_mcp.scene.model import SH_C0, GaussianCloud

@dataclass
class SurfaceSamples:
    points: np.ndarray  # (n, 3)
    normals: np.ndarray  # (n, 3) unit
    tangents: np.ndarray  # (n, 3) unit, perpendicular to the normal
    spacing: float
    uv: np.ndarray  # (n, 2) parameters, for texturing

    def transformed(self, rotation: np.ndarray, translation) -> "SurfaceSamples":
        r = np.asarray(rotation, np.float64)
        return SurfaceSamples(
            self.points @ r.T + np.asarray(translation, np.float64),
            self.normals @ r.T,
            self.tangents @ r.T,
            self.spacing,
            self.uv,
        )

    def __len__(self) -> int:
        return len(self.points)


def sample_surface(
    fn,
    u_range: tuple[float, float],
    v_range: tuple[float, float],
    spacing: float,
    rng: np.random.Generator,
    keep=None,
    grid: int | None = None,
) -> SurfaceSamples:
    """About area / spacing^2 points on the surface ``fn``; ``keep(u, v)`` trims it.

    The sampling grid has cells at most half a spacing long along each parameter
    (estimated from the surface's lengths along u and v), so the jitter inside
    a cell cannot clump points or leave holes.
    """
    u0, u1 = u_range
    v0, v1 = v_range
    if grid is None:
        gu, gv = _grid_size(fn, u_range, v_range, spacing)
    else:
        gu = gv = grid
    du, dv = (u1 - u0) / gu, (v1 - v0) / gv
    uc, vc = np.meshgrid(u0 + (np.arange(gu) + 0.5) * du, v0 + (np.arange(gv) + 0.5) * dv, indexing="ij")
    uc, vc = uc.ravel(), vc.ravel()
    pu = (fn(uc + 0.5 * du, vc) - fn(uc - 0.5 * du, vc))  # per-cell edge vectors
    pv = (fn(uc, vc + 0.5 * dv) - fn(uc, vc - 0.5 * dv))
    area = np.linalg.norm(np.cross(pu, pv), axis=1)
    if keep is not None:
        area = area * keep(uc, vc)
    total = area.sum()
    n = max(int(round(total / spacing**2)), 1)
    # Systematic sampling along the cumulative area: evenly spread, no clumps.
    cum = np.cumsum(area)
    thresholds = (rng.random() + np.arange(n)) * (total / n)
    cell = np.minimum(np.searchsorted(cum, thresholds), len(cum) - 1)
    u = uc[cell] + (rng.random(n) - 0.5) * du
    v = vc[cell] + (rng.random(n) - 0.5) * dv
    eps_u, eps_v = du * 0.25, dv * 0.25
    points = fn(u, v)
    tu = fn(u + eps_u, v) - fn(u - eps_u, v)
    tv = fn(u, v + eps_v) - fn(u, v - eps_v)
    normals = np.cross(tu, tv)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-15)
    tangents = tu - normals * (tu * normals).sum(1, keepdims=True)
    tangents /= np.maximum(np.linalg.norm(tangents, axis=1, keepdims=True), 1e-15)
    return SurfaceSamples(points, normals, tangents, spacing, np.stack([u, v], 1))


def _grid_size(fn, u_range, v_range, spacing: float, max_cells: int = 2048) -> tuple[int, int]:
    """Cells per parameter so each cell is at most spacing / 2 along the longest u or v line."""
    t = (np.arange(16) + 0.5) / 16
    uu, vv = np.meshgrid(u_range[0] + t * (u_range[1] - u_range[0]), v_range[0] + t * (v_range[1] - v_range[0]),
                         indexing="ij")
    pts = fn(uu.ravel(), vv.ravel()).reshape(16, 16, 3)
    len_u = np.linalg.norm(np.diff(pts, axis=0), axis=2).sum(axis=0).max() * 16 / 15  # along u, worst v
    len_v = np.linalg.norm(np.diff(pts, axis=1), axis=2).sum(axis=1).max() * 16 / 15
    return tuple(int(np.clip(np.ceil(2 * length / spacing), 8, max_cells)) for length in (len_u, len_v))


def concat(parts: list[SurfaceSamples]) -> SurfaceSamples:
    return SurfaceSamples(
        np.concatenate([p.points for p in parts]),
        np.concatenate([p.normals for p in parts]),
        np.concatenate([p.tangents for p in parts]),
        float(np.mean([p.spacing for p in parts])),
        np.concatenate([p.uv for p in parts]),
    )


# ---- shapes (each a parametric map; normals point outward) -----------------


def rectangle(center, u_axis, v_axis, half_u, half_v, spacing, rng) -> SurfaceSamples:
    c, a, b = (np.asarray(x, np.float64) for x in (center, u_axis, v_axis))
    return sample_surface(
        lambda u, v: c + u[:, None] * a + v[:, None] * b, (-half_u, half_u), (-half_v, half_v),
        spacing, rng,
    )


_FACES = {  # outward normal -> (u axis, v axis) with u x v = normal
    "+x": ((0, 1, 0), (0, 0, 1)), "-x": ((0, 0, 1), (0, 1, 0)),
    "+y": ((0, 0, 1), (1, 0, 0)), "-y": ((1, 0, 0), (0, 0, 1)),
    "+z": ((1, 0, 0), (0, 1, 0)), "-z": ((0, 1, 0), (1, 0, 0)),
}


def box(center, half, spacing, rng, faces=("+x", "-x", "+y", "-y", "+z", "-z")) -> SurfaceSamples:
    c, h = np.asarray(center, np.float64), np.asarray(half, np.float64)
    parts = []
    for face in faces:
        axis = "xyz".index(face[1])
        sign = 1.0 if face[0] == "+" else -1.0
        u_axis, v_axis = (np.array(x, np.float64) for x in _FACES[face])
        offset = np.zeros(3)
        offset[axis] = sign * h[axis]
        parts.append(
            rectangle(c + offset, u_axis, v_axis, float(h @ np.abs(u_axis)), float(h @ np.abs(v_axis)), spacing, rng)
        )
    return concat(parts)


def revolution(radius_fn, z0, z1, spacing, rng, center=(0, 0, 0), inward=False) -> SurfaceSamples:
    """Surface of revolution about the z axis: radius_fn(z) at height z (u = z, v = angle)."""
    c = np.asarray(center, np.float64)

    def fn(z, t):
        r = radius_fn(z)
        return c + np.stack([r * np.cos(t), r * np.sin(t), z], 1)

    # (u = z, v = angle): du x dv points inward, so flip for the outer side.
    s = sample_surface(fn, (z0, z1), (0.0, 2 * np.pi), spacing, rng)
    if not inward:
        s.normals = -s.normals
    return s


def disc(center, radius, spacing, rng, normal_sign=1.0, inner=0.0) -> SurfaceSamples:
    c = np.asarray(center, np.float64)

    def fn(r, t):
        return c + np.stack([r * np.cos(t), r * np.sin(t) * normal_sign, np.zeros_like(r)], 1)

    return sample_surface(fn, (inner, radius), (0.0, 2 * np.pi), spacing, rng)


def sphere(center, radius, spacing, rng) -> SurfaceSamples:
    """Fibonacci lattice: the most even covering of a sphere."""
    c = np.asarray(center, np.float64)
    n = max(int(4 * np.pi * radius**2 / spacing**2), 8)
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = i * np.pi * (3 - np.sqrt(5)) + rng.random() * 2 * np.pi
    rr = np.sqrt(1 - z * z)
    normals = np.stack([rr * np.cos(phi), rr * np.sin(phi), z], 1)
    ref = np.where(np.abs(normals[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    tangents = np.cross(ref, normals)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    uv = np.stack([z, np.mod(phi, 2 * np.pi)], 1)
    return SurfaceSamples(c + radius * normals, normals, tangents, spacing, uv)


def torus(center, major, minor, spacing, rng, arc=(0.0, 2 * np.pi)) -> SurfaceSamples:
    """Torus about the z axis (u = angle around z, v = angle around the tube)."""
    c = np.asarray(center, np.float64)

    def fn(p, q):
        ring = major + minor * np.cos(q)
        return c + np.stack([ring * np.cos(p), ring * np.sin(p), minor * np.sin(q)], 1)

    s = sample_surface(fn, arc, (0.0, 2 * np.pi), spacing, rng)
    outward = s.points - (c + major * np.stack([np.cos(s.uv[:, 0]), np.sin(s.uv[:, 0]), np.zeros(len(s))], 1))
    flip = (outward * s.normals).sum(1) < 0
    s.normals[flip] = -s.normals[flip]
    return s


# ---- Gaussians --------------------------------------------------------------


def gaussians_from_samples(
    s: SurfaceSamples,
    rgb: np.ndarray,
    rng: np.random.Generator,
    opacity: float = 0.97,
    size: float = 0.62,
    thickness: float = 0.08,
) -> GaussianCloud:
    """Flat Gaussians on the samples: sigma ~ size * spacing in-plane, thin along the normal."""
    n = len(s)
    t1 = s.tangents
    t2 = np.cross(s.normals, t1)  # right-handed (t1, t2, normal)
    mats = np.stack([t1, t2, s.normals], axis=2)
    xyzw = Rotation.from_matrix(mats).as_quat()
    quats = np.concatenate([xyzw[:, 3:4], xyzw[:, :3]], axis=1)
    jitter = rng.uniform(0.85, 1.15, size=(n, 2))
    scales = np.empty((n, 3))
    scales[:, :2] = size * s.spacing * jitter
    scales[:, 2] = thickness * s.spacing
    rgb = np.clip(np.asarray(rgb, np.float64), 0.0, 1.0)
    opac = np.clip(opacity + rng.normal(0.0, 0.01, n), 0.05, 0.995)
    return GaussianCloud(
        means=s.points.astype(np.float32),
        quats=quats.astype(np.float32),
        scales=scales.astype(np.float32),
        opacities=opac.astype(np.float32),
        sh=((rgb - 0.5) / SH_C0).astype(np.float32)[:, None, :],
    )


def merge_clouds(clouds: list[GaussianCloud]) -> GaussianCloud:
    keys = set.intersection(*(set(c.extra) for c in clouds)) if clouds else set()
    return GaussianCloud(
        means=np.concatenate([c.means for c in clouds]),
        quats=np.concatenate([c.quats for c in clouds]),
        scales=np.concatenate([c.scales for c in clouds]),
        opacities=np.concatenate([c.opacities for c in clouds]),
        sh=np.concatenate([c.sh for c in clouds]),
        extra={k: np.concatenate([c.extra[k] for c in clouds]) for k in sorted(keys)},
    )


def smooth_noise(points: np.ndarray, rng: np.random.Generator, scale: float, octaves: int = 3) -> np.ndarray:
    """Cheap smooth noise in about [-1, 1]: sums of random plane waves."""
    out = np.zeros(len(points))
    amp, total = 1.0, 0.0
    for o in range(octaves):
        for _ in range(3):
            k = rng.normal(size=3)
            k *= (2 ** o) / (scale * np.linalg.norm(k))
            out += amp * np.sin(points @ k * 2 * np.pi + rng.random() * 2 * np.pi)
            total += amp
        amp *= 0.5
    return out / total * 1.7


def lambert(normals: np.ndarray, two_sided: bool = False, ambient: float = 0.5) -> np.ndarray:
    """Baked lighting from above, front-left: captures have their lighting baked in too."""
    light = np.array([0.45, 0.35, 1.0])
    light /= np.linalg.norm(light)
    d = normals @ light
    d = np.abs(d) if two_sided else np.maximum(d, 0.0)
    return ambient + (1.0 - ambient) * d
