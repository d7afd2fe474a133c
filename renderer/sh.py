"""Spherical-harmonics colour, degrees 0-3 (Inria 3DGS constants and signs)."""

from __future__ import annotations

import torch

SH_C0 = 0.28209479177387814
SH_C1 = 0.4886025119029199
SH_C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
SH_C3 = (-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154,
         -0.4570457994644658, 1.445305721320277, -0.5900435899266435)


def sh_degree(k: int) -> int:
    for d in range(4):
        if (d + 1) ** 2 == k:
            return d
    raise ValueError(f"sh has {k} coefficients per channel; expected 1, 4, 9 or 16 (degree 0-3)")


def sh_bases(dirs: torch.Tensor, degree: int) -> torch.Tensor:
    """(N,3) unit directions -> (N, (degree+1)^2) real SH basis values."""
    n = dirs.shape[0]
    out = [torch.full((n,), SH_C0, dtype=dirs.dtype, device=dirs.device)]
    if degree >= 1:
        x, y, z = dirs.unbind(-1)
        out += [-SH_C1 * y, SH_C1 * z, -SH_C1 * x]
    if degree >= 2:
        xx, yy, zz, xy, yz, xz = x * x, y * y, z * z, x * y, y * z, x * z
        out += [SH_C2[0] * xy, SH_C2[1] * yz, SH_C2[2] * (2 * zz - xx - yy), SH_C2[3] * xz, SH_C2[4] * (xx - yy)]
    if degree >= 3:
        out += [
            SH_C3[0] * y * (3 * xx - yy),
            SH_C3[1] * xy * z,
            SH_C3[2] * y * (4 * zz - xx - yy),
            SH_C3[3] * z * (2 * zz - 3 * xx - 3 * yy),
            SH_C3[4] * x * (4 * zz - xx - yy),
            SH_C3[5] * z * (xx - yy),
            SH_C3[6] * x * (xx - 3 * yy),
        ]
    return torch.stack(out, -1)


def sh_to_rgb(sh: torch.Tensor, dirs: torch.Tensor | None, base_rgb: torch.Tensor | None = None,
              band_gain: torch.Tensor | None = None) -> torch.Tensor:
    """(N,K,3) raw SH + (N,3) unit view directions -> (N,3) colour, C0*dc + ... + 0.5, clamped >= 0.

    ``base_rgb`` (N,3) replaces the view-independent part C0*dc + 0.5 and ``band_gain`` (N,)
    scales the view-dependent bands: a recoloured splat (see pvfx_mcp.animation.apply) without
    building its SH block.
    """
    degree = sh_degree(sh.shape[1])
    if base_rgb is None and band_gain is None:
        if degree == 0:
            return (SH_C0 * sh[:, 0, :] + 0.5).clamp_min(0.0)
        return (torch.einsum("nk,nkc->nc", sh_bases(dirs, degree), sh) + 0.5).clamp_min(0.0)
    base = SH_C0 * sh[:, 0, :] + 0.5 if base_rgb is None else base_rgb
    if degree == 0:
        return base.clamp_min(0.0)
    bands = torch.einsum("nk,nkc->nc", sh_bases(dirs, degree)[:, 1:], sh[:, 1:])
    if band_gain is not None:
        bands = bands * band_gain[:, None]
    return (base + bands).clamp_min(0.0)
