"""Test-only oracles: gsplat's torch projection/SH and a brute-force compositor.

The compositor visits every Gaussian (depth order) at every pixel, exactly as
Inria's CUDA kernel does per pixel: alpha = min(0.99, o exp(power)), skip
alpha < 1/255 or power > 0, stop before a Gaussian that would take T below 1e-4.
"""

from __future__ import annotations

import numpy as np
import torch
from gsplat.cuda._torch_impl import _fully_fused_projection, _quat_scale_to_covar_preci, _spherical_harmonics


def gsplat_project(means, quats, scales, camera):
    covars, _ = _quat_scale_to_covar_preci(quats, scales, compute_preci=False)
    viewmat = torch.as_tensor(camera.viewmat, dtype=torch.float32)[None]
    K = torch.as_tensor(camera.K, dtype=torch.float32)[None]
    radii, means2d, depths, conics, _ = _fully_fused_projection(
        means, covars, viewmat, K, camera.width, camera.height, eps2d=0.3, near_plane=0.01
    )
    return radii[0], means2d[0], depths[0], conics[0]


def gsplat_colors(means, sh, camera):
    degree = int(round(sh.shape[1] ** 0.5)) - 1
    dirs = means - torch.as_tensor(camera.position, dtype=torch.float32)
    return (_spherical_harmonics(degree, dirs, sh) + 0.5).clamp_min(0.0)


def brute_force_render(means, quats, scales, opacities, sh, camera, background=(0.0, 0.0, 0.0)):
    """-> rgb (H,W,3), alpha (H,W), depth (H,W), top_id (H,W) by every-pixel x every-Gaussian compositing."""
    means, quats, scales, opacities, sh = (torch.as_tensor(np.asarray(x), dtype=torch.float32)
                                           for x in (means, quats, scales, opacities, sh))
    quats = quats / quats.norm(dim=-1, keepdim=True)
    _, m2d, depths, conics = gsplat_project(means, quats, scales, camera)
    colors = gsplat_colors(means, sh, camera)
    H, W = camera.height, camera.width
    ys, xs = torch.meshgrid(torch.arange(H) + 0.5, torch.arange(W) + 0.5, indexing="ij")
    px, py = xs.reshape(-1), ys.reshape(-1)
    valid = depths > 0.01  # every pixel is evaluated: no radius culling in the oracle
    order = [int(i) for i in torch.argsort(depths) if valid[i]]
    T = torch.ones(H * W)
    done = torch.zeros(H * W, dtype=torch.bool)
    rgb = torch.zeros(H * W, 3)
    dsum = torch.zeros(H * W)
    best_w = torch.zeros(H * W)
    top = torch.full((H * W,), -1, dtype=torch.long)
    for i in order:
        a, b, c = conics[i]
        dx, dy = px - m2d[i, 0], py - m2d[i, 1]
        power = -0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy
        alpha = torch.clamp(opacities[i] * torch.exp(power), max=0.99)
        use = (~done) & (power <= 0) & (alpha >= 1 / 255)
        test_t = T * (1 - alpha)
        stop = use & (test_t < 1e-4)
        done |= stop
        use &= ~stop
        w = torch.where(use, alpha * T, 0.0)
        rgb += w[:, None] * colors[i]
        dsum += w * depths[i]
        better = w > best_w
        best_w = torch.where(better, w, best_w)
        top = torch.where(better, i, top)
        T = torch.where(use, test_t, T)
    alpha_img = 1 - T
    rgb = (rgb + T[:, None] * torch.tensor(background, dtype=torch.float32)).clamp(0, 1)
    depth = torch.where(alpha_img > 1e-6, dsum / alpha_img.clamp_min(1e-6), 0.0)
    return rgb.reshape(H, W, 3), alpha_img.reshape(H, W), depth.reshape(H, W), top.reshape(H, W)
