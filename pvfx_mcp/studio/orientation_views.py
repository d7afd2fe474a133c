"""The "which way is up?" sheet: the scene stood on each likely up axis, side by side.

Shown when up detection is unsure, so the model (or the user) can pick the
panel that stands upright and pass its label to ``load_scene(up=...)``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pvfx_mcp.scene import CanonicalFrame, Scene
from pvfx_mcp.scene.orientation import UpDetection
from pvfx_mcp.studio import snapshots
from pvfx_mcp.studio.entries import ImageOut
from pvfx_mcp.view import cloud_image, robust_bounds, sh_transform, view_camera, view_sheet
from pvfx_mcp.view.snapshots import encode

SHEET_VIEW = "front-left"  # a side view from a little above: upright or not is plain to see
MAX_SHEET_GAUSSIANS = 400_000  # enough to judge which way is up; keeps the sheet quick at 3M


def candidate_up_sheet(scene: Scene, detection: UpDetection, size: int = 256):
    """One labelled sheet: a panel per likely up axis, each rendered upright under that hypothesis."""
    cloud = scene.cloud
    if cloud.n > MAX_SHEET_GAUSSIANS:
        keep = np.sort(np.random.default_rng(0).choice(cloud.n, MAX_SHEET_GAUSSIANS, replace=False))
        cloud = cloud.subset(keep)
    file_cloud = scene.frame.to_file(cloud)
    images, labels, cameras = [], [], []
    for cand in detection.likely():
        frame = CanonicalFrame.for_up(cand.axis)
        stood = frame.to_canonical(file_cloud)
        lo, hi = robust_bounds(stood.means)
        cam = view_camera(SHEET_VIEW, lo, hi, size)
        images.append(cloud_image(stood, cam, sh_dir_transform=sh_transform(replace(scene, cloud=stood, frame=frame))))
        labels.append(f"up='{cand.axis}' ({cand.probability:.0%})")
        cameras.append(cam)
    sheet, smap = view_sheet(images, labels, cameras, columns=len(images),
                             title="which panel stands upright? pass its up= to load_scene")
    axes = ", ".join(c.axis for c in detection.likely())
    caption = f"{scene.name}: candidate up axes side by side ({axes}), {SHEET_VIEW} view"
    return snapshots.image_out(encode(sheet, caption, smap, budget=snapshots.RESULT_IMAGE_BUDGET // 2))
