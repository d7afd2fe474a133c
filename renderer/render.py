"""render(): project, colour, bin, composite. Inputs numpy or torch; float32 throughout."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .binning import bin_gaussians
from .camera import Camera
from .composite import compile_enabled, composite
from .projection import project
from .sh import sh_degree, sh_to_rgb


@dataclass
class RenderOutput:
    rgb: torch.Tensor  # (H, W, 3) float32 in [0, 1], background blended
    alpha: torch.Tensor  # (H, W) accumulated opacity, 1 - T_final
    depth: torch.Tensor  # (H, W) expected camera z of the splats (sum w z / sum w), 0 where empty
    top_id: torch.Tensor  # (H, W) int64 input index of the largest-weight Gaussian, -1 where none


def _default_device(*arrays) -> torch.device:
    for a in arrays:
        if isinstance(a, torch.Tensor):
            return a.device
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def _float_tensor(x, device) -> torch.Tensor:
    """float32 tensor on ``device``; numpy input is shared when possible.

    torch.from_numpy warns on read-only arrays (the animation module passes read-only
    views on purpose): those are copied once, which is cheap next to a render.
    """
    if not isinstance(x, torch.Tensor):
        a = np.asarray(x, dtype=np.float32)
        if not a.flags.writeable:
            a = a.copy()
        x = torch.from_numpy(a)
    return x.to(device=device, dtype=torch.float32)


def _as_tensor(x, device, name: str, shape_tail: tuple, n: int | None) -> torch.Tensor:
    t = _float_tensor(x, device)
    if t.dim() != 1 + len(shape_tail) or tuple(t.shape[1:]) != shape_tail:
        raise ValueError(f"{name} must have shape (N, {', '.join(map(str, shape_tail))}), got {tuple(t.shape)}")
    if n is not None and t.shape[0] != n:
        raise ValueError(f"{name} has {t.shape[0]} rows but means has {n}")
    return t


def render(means, quats, scales, opacities, sh, camera: Camera, background=(0.0, 0.0, 0.0), covars=None,
           sh_dir_transform=None, device=None, compile: bool | None = None) -> RenderOutput:
    """Render Gaussians through ``camera``.

    ``covars`` (N,3,3) replaces quats+scales when given. ``sh_dir_transform``
    (3x3) multiplies the world view direction before SH evaluation. ``compile``
    picks the torch.compile compositing kernel (default: env PVFX_RENDER_COMPILE=1).
    """
    device = torch.device(device) if device is not None else _default_device(means, sh, covars)
    means_t = _as_tensor(means, device, "means", (3,), None)
    n = means_t.shape[0]
    opac = _float_tensor(opacities, device).reshape(-1)
    if opac.shape[0] != n:
        raise ValueError(f"opacities has {opac.shape[0]} values but means has {n} rows")
    sh_t = _float_tensor(sh, device)
    if sh_t.dim() == 2 and sh_t.shape[1] == 3:
        sh_t = sh_t[:, None, :]
    if sh_t.dim() != 3 or sh_t.shape[0] != n or sh_t.shape[2] != 3:
        raise ValueError(f"sh must have shape (N, K, 3) with N={n}, got {tuple(sh_t.shape)}")
    sh_degree(sh_t.shape[1])
    if covars is not None:
        cov_t = _as_tensor(covars, device, "covars", (3, 3), n)
        quats_t = scales_t = None
    else:
        quats_t = _as_tensor(quats, device, "quats", (4,), n)
        scales_t = _as_tensor(scales, device, "scales", (3,), n)
        cov_t = None
    bg = torch.as_tensor(np.asarray(background, dtype=np.float32), device=device).reshape(3)
    H, W = camera.height, camera.width
    viewmat = torch.as_tensor(camera.viewmat, dtype=torch.float32, device=device)
    K = torch.as_tensor(camera.K, dtype=torch.float32, device=device)

    with torch.no_grad():
        proj = project(means_t, opac, viewmat, K, W, H, quats=quats_t, scales=scales_t, covars=cov_t)
        bins = bin_gaussians(proj.means2d, proj.cov2d, proj.conic, proj.q_max, proj.depth, W, H)
        if bins.pair_gauss.numel() == 0:
            rgb = bg.expand(H, W, 3).clone()
            zeros = torch.zeros(H, W, device=device)
            return RenderOutput(rgb, zeros, zeros.clone(), torch.full((H, W), -1, dtype=torch.long, device=device))
        # Colour only the Gaussians that landed in some tile.
        used = torch.zeros(proj.index.numel(), dtype=torch.bool, device=device)
        used.index_fill_(0, bins.pair_gauss, True)
        rows = used.nonzero().squeeze(1)
        colors = torch.zeros(proj.index.numel(), 3, device=device)
        src = proj.index.index_select(0, rows)
        dirs = None
        if sh_t.shape[1] > 1:
            cam_pos = torch.as_tensor(camera.position, dtype=torch.float32, device=device)
            dirs = torch.nn.functional.normalize(means_t.index_select(0, src) - cam_pos, dim=-1)
            if sh_dir_transform is not None:
                m = _float_tensor(sh_dir_transform, device).reshape(3, 3)
                dirs = dirs @ m.T
        colors.index_copy_(0, rows, sh_to_rgb(sh_t.index_select(0, src), dirs))

        rgb, t_final, depth_sum, top = composite(bins, proj.means2d, proj.conic, proj.opacity, colors, proj.depth,
                                                 W, H, use_compile=compile_enabled(compile))
        alpha = 1.0 - t_final
        rgb = (rgb + t_final[..., None] * bg).clamp_(0.0, 1.0)
        depth = torch.where(alpha > 1e-6, depth_sum / alpha.clamp_min(1e-6), 0.0)
        top_id = torch.where(top >= 0, proj.index[top.clamp_min(0)], -1)
    return RenderOutput(rgb.contiguous(), alpha.contiguous(), depth.contiguous(), top_id.contiguous())


def to_uint8(rgb) -> np.ndarray:
    """(H,W,3) float in [0,1] (torch or numpy) -> uint8 numpy, rounded."""
    if isinstance(rgb, torch.Tensor):
        rgb = rgb.detach().cpu().numpy()
    return (np.clip(np.asarray(rgb, dtype=np.float32), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
