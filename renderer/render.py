"""render(): project, colour, depth-sort, bin into tiles, composite. Inputs numpy or torch; float32 throughout."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .binning import bin_splats
from .camera import Camera
from .composite import compile_enabled, composite
from .splats import Splats, float_tensor, gaussian_inputs, prepare
from .timing import stage

@dataclass
class RenderOutput:
    rgb: torch.Tensor  # (H, W, 3) float32 in [0, 1], background blended
    alpha: torch.Tensor  # (H, W) accumulated opacity, 1 - T_final
    depth: torch.Tensor  # (H, W) expected camera z of the splats (sum w z / sum w), 0 where empty
    top_id: torch.Tensor  # (H, W) int64 input index of the largest-weight Gaussian, -1 where none


def composite_splats(splats: Splats, width: int, height: int, need_top: bool = True, use_compile: bool = False,
                     contribution: torch.Tensor | None = None, per_splat: torch.Tensor | None = None):
    """-> (rgb premultiplied (H,W,3), T_final (H,W), depth_sum (H,W), top splat row (H,W) or -1).

    ``contribution`` (N,): each input row's weight summed over the pixels is added to it; ``per_splat``
    (splats.n,): the same by splat (rows as prepared).
    """
    with stage("binning"):
        bins = bin_splats(splats, width, height)
    with stage("compositing"):
        if per_splat is None and contribution is not None:
            per_splat = torch.zeros(splats.n, device=splats.depth.device)
        out = composite(bins, splats.means2d, splats.conic, splats.opacity, splats.colors, splats.depth, width,
                        height, use_compile=use_compile, need_top=need_top, contribution=per_splat)
        if contribution is not None:
            contribution.index_add_(0, splats.index, per_splat)
        return out


def nothing_drawn(width: int, height: int, device):
    """``composite_splats``' result where no splat is drawn: (rgb 0, T_final 1, depth_sum 0, top -1)."""
    zeros = torch.zeros(height, width, device=device)
    return torch.zeros(height, width, 3, device=device), zeros + 1.0, zeros, zeros.long() - 1


def finish(rgb, t_final, depth_sum, top, index, background, device, top_is_id: bool = False) -> RenderOutput:
    """Blend the background, normalise depth, map the dominant splat row to the input index
    (``top_is_id``: ``top`` already holds ids)."""
    bg = torch.as_tensor(np.asarray(background, dtype=np.float32), device=device).reshape(3)
    alpha = 1.0 - t_final
    rgb = (rgb + t_final[..., None] * bg).clamp_(0.0, 1.0)
    depth = torch.where(alpha > 1e-6, depth_sum / alpha.clamp_min(1e-6), 0.0)
    if top_is_id:
        top_id = top
    elif index.numel():
        top_id = torch.where(top >= 0, index[top.clamp_min(0)], -1)
    else:
        top_id = torch.full_like(top, -1)
    return RenderOutput(rgb.contiguous(), alpha.contiguous(), depth.contiguous(), top_id.contiguous())


def render(means, quats, scales, opacities, sh, camera: Camera, background=(0.0, 0.0, 0.0), covars=None,
           sh_dir_transform=None, device=None, compile: bool | None = None, need_top: bool = True,
           base_rgb=None, band_gain=None, cov6=None, contribution: torch.Tensor | None = None) -> RenderOutput:
    """Render Gaussians through ``camera``.

    ``covars`` (N,3,3) replaces quats+scales when given. ``sh_dir_transform``
    (3x3) multiplies the world view direction before SH evaluation. ``base_rgb``
    (N,3) replaces the view-independent colour and ``band_gain`` (N,) scales the
    view-dependent SH bands (recoloured splats). ``need_top=False`` skips the
    dominant-Gaussian map (``top_id`` is then -1). ``compile`` picks the torch.compile tile kernel (default: env
    PVFX_RENDER_COMPILE=1). ``cov6``: ``projection.covariance6(quats, scales)`` where the caller keeps it.
    ``contribution`` (N,) float32: each Gaussian's weight summed over the image's pixels is added to it
    (what it adds to the picture: 0 when hidden or out of view).
    """
    g = gaussian_inputs(means, quats, scales, opacities, sh, covars=covars, device=device, base_rgb=base_rgb,
                        band_gain=band_gain, cov6=cov6)
    with torch.no_grad():
        splats = prepare(g, camera, sh_dir_transform)
        H, W = camera.height, camera.width
        if splats.n == 0:
            return finish(*nothing_drawn(W, H, g.means.device), splats.index, background, g.means.device)
        rgb, t_final, depth_sum, top = composite_splats(splats, W, H, need_top=need_top,
                                                        use_compile=compile_enabled(compile), contribution=contribution)
        return finish(rgb, t_final, depth_sum, top, splats.index, background, g.means.device)


def to_uint8(rgb) -> np.ndarray:
    """(H,W,3) float in [0,1] (torch or numpy) -> uint8 numpy, rounded."""
    if isinstance(rgb, torch.Tensor):
        rgb = rgb.detach().cpu().numpy()
    return (np.clip(np.asarray(rgb, dtype=np.float32), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


__all__ = ["RenderOutput", "render", "to_uint8", "composite_splats", "finish", "float_tensor", "nothing_drawn"]
