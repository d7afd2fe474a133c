"""EWA projection of 3D Gaussians to screen-space ellipses (float32 torch).

Conventions (see ../shared/notes/rendering.md): quaternions w,x,y,z are
normalised here, the Jacobian clamps x/z and y/z like gsplat, 0.3 px^2 is
added to the 2D covariance (low-pass dilation), near plane z > 0.01.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .camera import fov_limits

NEAR_PLANE = 0.01
EPS2D = 0.3
MIN_ALPHA = 1.0 / 255.0


def quat_scale_to_covar(quats: torch.Tensor, scales: torch.Tensor) -> torch.Tensor:
    """(N,4) w,x,y,z + (N,3) linear scales -> (N,3,3) covariance R S S R^T."""
    q = quats / quats.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    rot = torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(-1, 3, 3)
    m = rot * scales[:, None, :]
    return m @ m.transpose(1, 2)


def covariance6(quats: torch.Tensor, scales: torch.Tensor) -> torch.Tensor:
    """(N,4) w,x,y,z + (N,3) scales -> (N,6) world covariance xx, xy, xz, yy, yz, zz: what a scene's
    Gaussians share across cameras (a caller drawing one cloud through many cameras keeps it)."""
    m = quat_scale_to_covar(quats, scales)
    return torch.stack([m[:, 0, 0], m[:, 0, 1], m[:, 0, 2], m[:, 1, 1], m[:, 1, 2], m[:, 2, 2]], -1).contiguous()


_PAIRS = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _rotation_map(rot: torch.Tensor) -> torch.Tensor:
    """(6,6) L with cov6(R S R^T) = cov6(S) @ L^T for symmetric S (entries in ``_PAIRS`` order)."""
    L = torch.zeros(6, 6, dtype=rot.dtype, device=rot.device)
    for r, (a, b) in enumerate(_PAIRS):
        for c, (i, j) in enumerate(_PAIRS):
            L[r, c] = rot[a, i] * rot[b, j] + (rot[a, j] * rot[b, i] if i != j else 0.0)
    return L


def _project_cov6(means_c, cov6, rot, K, width: int, height: int, limits=None):
    """2D means and covariance (xx, xy, yy) from world covariances (N,6): the camera-space covariance
    G = R Sigma R^T is one (N,6) x (6,6) product, then J G J^T with J's rows (sx, 0, -sx jx), (0, sy, -sy jy)."""
    means2d, jx, jy, sx, sy = _jacobian_terms(means_c, K, width, height, limits)
    g00, g01, g02, g11, g12, g22 = (cov6 @ _rotation_map(rot).T).unbind(-1)
    sxx = sx * sx * (g00 - 2.0 * jx * g02 + jx * jx * g22)
    sxy = sx * sy * (g01 - jx * g12 - jy * g02 + jx * jy * g22)
    syy = sy * sy * (g11 - 2.0 * jy * g12 + jy * jy * g22)
    return means2d, sxx, sxy, syy


@dataclass
class Projected:
    """Screen-space Gaussians, one row per kept input Gaussian."""

    index: torch.Tensor  # (V,) int64 index into the input arrays
    means2d: torch.Tensor  # (V, 2) pixels
    cov2d: torch.Tensor  # (V, 3) dilated covariance xx, xy, yy
    conic: torch.Tensor  # (V, 3) inverse of cov2d: a, b, c  (q = a dx^2 + 2 b dx dy + c dy^2)
    depth: torch.Tensor  # (V,) camera z
    opacity: torch.Tensor  # (V,)
    # Visible where q <= q_max (o * exp(-q/2) >= 1/255): the opacity-aware footprint.
    q_max: torch.Tensor  # (V,)


def camera_space(means: torch.Tensor, viewmat: torch.Tensor) -> torch.Tensor:
    return means @ viewmat[:3, :3].T + viewmat[:3, 3]


def _jacobian_rows(means_c, rot, K, width: int, height: int, limits=None):
    """2D means (N,2) and the rows a0, a1 of J R_cam as three (N,) components each, J the perspective
    Jacobian (1-D tensors throughout: ops over a trailing axis of 3 are several times slower).

    The Jacobian clamps x/z and y/z to 1.3x the field of view (gsplat), which keeps far
    off-screen Gaussians from exploding. Rows of J R_cam: (fx/z) (r0 - jx r2) and
    (fy/z) (r1 - jy r2), r_i the camera rotation rows.
    """
    means2d, jx, jy, sx, sy = _jacobian_terms(means_c, K, width, height, limits)
    a0 = tuple(sx * (rot[0, k] - jx * rot[2, k]) for k in range(3))
    a1 = tuple(sy * (rot[1, k] - jy * rot[2, k]) for k in range(3))
    return means2d, a0, a1


def _jacobian_terms(means_c, K, width: int, height: int, limits=None):
    """2D means (N,2), the clamped jx = x/z, jy = y/z and sx = fx/z, sy = fy/z (each (N,)). ``limits``: the
    clamp's (x lo, x hi, y lo, y hi) (``Camera.jacobian_limits``; None: 1.3x this image's field of view)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    tx, ty, tz = means_c.unbind(-1)
    inv_z = 1.0 / tz
    if limits is None:
        limits = fov_limits(float(fx), float(fy), float(cx), float(cy), width, height)
    jx = torch.clamp(tx * inv_z, limits[0], limits[1])
    jy = torch.clamp(ty * inv_z, limits[2], limits[3])
    sx, sy = fx * inv_z, fy * inv_z
    return torch.stack([sx * tx + cx, sy * ty + cy], -1), jx, jy, sx, sy


def project_covariances(means_c: torch.Tensor, covars_c: torch.Tensor, K: torch.Tensor, width: int, height: int):
    """Perspective EWA: camera-space means/covariances -> 2D means (N,2) and undilated covariances (N,2,2)."""
    eye = torch.eye(3, dtype=means_c.dtype, device=means_c.device)
    means2d, a0, a1 = _jacobian_rows(means_c, eye, K, width, height)
    sxx, sxy, syy = _sandwich(a0, a1, covars_c)
    return means2d, torch.stack([sxx, sxy, sxy, syy], -1).reshape(-1, 2, 2)


def _sandwich(a0, a1, cov):
    """(a0 cov a0, a0 cov a1, a1 cov a1) for rows a0, a1 (three (N,) components) and covariances (N,3,3)."""
    c = [[cov[:, i, j] for j in range(3)] for i in range(3)]
    u0 = [a0[0] * c[0][j] + a0[1] * c[1][j] + a0[2] * c[2][j] for j in range(3)]  # a0^T cov
    u1 = [a1[0] * c[0][j] + a1[1] * c[1][j] + a1[2] * c[2][j] for j in range(3)]
    dot = lambda u, a: u[0] * a[0] + u[1] * a[1] + u[2] * a[2]  # noqa: E731
    return dot(u0, a0), dot(u0, a1), dot(u1, a1)


def _project_quat_scale(means_c, quats, scales, rot, K, width: int, height: int, limits=None):
    """2D means and covariance (xx, xy, yy) of Sigma = R_q S S R_q^T without (N,3,3) matmuls.

    cov2d = T T^T with T = J R_cam R_q S (2x3), built column by column from (N,) components.
    """
    means2d, a0, a1 = _jacobian_rows(means_c, rot, K, width, height, limits)
    q = quats / quats.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    s0, s1, s2 = scales.unbind(-1)
    # Columns of R_q (the Gaussian's axes), each scaled by its length.
    cols = (
        ((1 - 2 * (y * y + z * z)) * s0, 2 * (x * y + w * z) * s0, 2 * (x * z - w * y) * s0),
        (2 * (x * y - w * z) * s1, (1 - 2 * (x * x + z * z)) * s1, 2 * (y * z + w * x) * s1),
        (2 * (x * z + w * y) * s2, 2 * (y * z - w * x) * s2, (1 - 2 * (x * x + y * y)) * s2),
    )
    sxx = sxy = syy = 0.0
    for col in cols:
        t0 = a0[0] * col[0] + a0[1] * col[1] + a0[2] * col[2]
        t1 = a1[0] * col[0] + a1[1] * col[1] + a1[2] * col[2]
        sxx = sxx + t0 * t0
        sxy = sxy + t0 * t1
        syy = syy + t1 * t1
    return means2d, sxx, sxy, syy


def project(means: torch.Tensor, opacities: torch.Tensor, camera_viewmat: torch.Tensor, K: torch.Tensor,
            width: int, height: int, quats=None, scales=None, covars=None, include=None, cov6=None,
            limits=None) -> Projected:
    """Cull (near plane, opacity, conservative frustum, ``include`` (N,) bool), then EWA-project the survivors.
    ``cov6``: ``covariance6(quats, scales)`` kept by the caller (the same projection, fewer operations).
    ``limits``: the Jacobian clamp's bounds (``Camera.jacobian_limits``; None: this image's own)."""
    means_c = camera_space(means, camera_viewmat)
    z = means_c[:, 2]
    keep = (z > NEAR_PLANE) & (opacities >= MIN_ALPHA)
    if include is not None:
        keep &= include
    # Conservative frustum test before the covariance work: a Gaussian's 3.33-sigma
    # ball (largest axis) must reach the image. sqrt(trace) bounds the largest sigma.
    if covars is not None:
        sigma_max = torch.diagonal(covars, dim1=1, dim2=2).sum(-1).clamp_min(0).sqrt()
    else:
        sigma_max = scales.abs().amax(-1)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    zc = z.clamp_min(NEAR_PLANE)
    r3 = 3.4 * sigma_max + 1e-6
    # Image-plane half extents grow like (|x| + r) / (z - r) for a sphere of radius r.
    denom = (zc - r3).clamp_min(NEAR_PLANE)
    px_lo = fx * (means_c[:, 0] - r3) / torch.where(means_c[:, 0] - r3 > 0, zc + r3, denom) + cx
    px_hi = fx * (means_c[:, 0] + r3) / torch.where(means_c[:, 0] + r3 > 0, denom, zc + r3) + cx
    py_lo = fy * (means_c[:, 1] - r3) / torch.where(means_c[:, 1] - r3 > 0, zc + r3, denom) + cy
    py_hi = fy * (means_c[:, 1] + r3) / torch.where(means_c[:, 1] + r3 > 0, denom, zc + r3) + cy
    keep &= (px_hi > -2) & (px_lo < width + 2) & (py_hi > -2) & (py_lo < height + 2)
    index = keep.nonzero().squeeze(1)
    # Where every Gaussian is kept (a whole scene framed), the gathers would only copy: skip them.
    pick = (lambda t: t) if index.numel() == means.shape[0] else (lambda t: t.index_select(0, index))  # noqa: E731

    means_c = pick(means_c)
    rot = camera_viewmat[:3, :3]
    if covars is not None:
        # World covariances: J R_cam Sigma R_cam^T J^T, with the camera rotation folded into J's rows.
        means2d, a0, a1 = _jacobian_rows(means_c, rot, K, width, height, limits)
        sxx, sxy, syy = _sandwich(a0, a1, pick(covars))
    elif cov6 is not None:
        means2d, sxx, sxy, syy = _project_cov6(means_c, pick(cov6), rot, K, width, height, limits)
    else:
        means2d, sxx, sxy, syy = _project_quat_scale(means_c, pick(quats), pick(scales), rot, K, width, height,
                                                     limits)
    sxx = sxx + EPS2D
    syy = syy + EPS2D
    det = (sxx * syy - sxy * sxy).clamp_min(1e-10)
    conic = torch.stack([syy / det, -sxy / det, sxx / det], -1)
    op = pick(opacities)
    q_max = 2.0 * torch.log(op * 255.0)
    ok = (det > 1e-10) & (q_max > 0)
    if not bool(ok.all()):
        sel = ok.nonzero().squeeze(1)
        index, means2d, conic, op, q_max, means_c = index[sel], means2d[sel], conic[sel], op[sel], q_max[sel], means_c[sel]
        sxx, sxy, syy = sxx[sel], sxy[sel], syy[sel]
    return Projected(index=index, means2d=means2d, cov2d=torch.stack([sxx, sxy, syy], -1), conic=conic,
                     depth=means_c[:, 2], opacity=op, q_max=q_max)
