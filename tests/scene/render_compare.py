"""Render two scenes from the same cameras and compare (PSNR), for "same capture, two formats" checks."""

from __future__ import annotations

import numpy as np

from pvfx_mcp.scene import Scene
from pvfx_mcp.view import cloud_image, sh_transform, view_camera

VIEWS = ("front", "top")  # a side and the top: an upside-down or mirrored scene differs in both


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return 99.0 if mse == 0 else 10 * np.log10(255.0**2 / mse)


def render_views(scene: Scene, frame_on: Scene, size: int = 192) -> list[np.ndarray]:
    """Black-background renders of ``scene`` from cameras framed on ``frame_on``'s canonical box."""
    lo, hi = frame_on.cloud.bbox()
    return [cloud_image(scene.cloud, view_camera(v, lo, hi, size), sh_dir_transform=sh_transform(scene),
                        background=(0, 0, 0)) for v in VIEWS]


def min_psnr(scene: Scene, reference: Scene, size: int = 192) -> float:
    ref = render_views(reference, reference, size)
    got = render_views(scene, reference, size)
    return min(psnr(a, b) for a, b in zip(got, ref))
