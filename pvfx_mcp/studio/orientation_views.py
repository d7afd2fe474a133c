"""The "which way is up?" sheet: the scene stood on each likely up axis, side by side.

Shown when up detection is unsure, so the model (or the user) can pick the
panel that stands upright and pass its label to ``load_scene(up=...)``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pvfx_mcp.imaging import contact_sheet, encode_for_client
from pvfx_mcp.scene import CanonicalFrame, Scene
from pvfx_mcp.scene.orientation import UpDetection
from pvfx_mcp.studio import snapshots
from pvfx_mcp.studio.entries import ImageOut

SHEET_VIEW = "front-left"  # a side view from a little above: upright or not is plain to see
MAX_SHEET_GAUSSIANS = 400_000  # enough to judge which way is up; keeps the sheet quick at 3M


def candidate_up_sheet(scene: Scene, detection: UpDetection, size: int = 256):
    """One labelled sheet: a panel per likely up axis, each rendered upright under that hypothesis."""
    cloud = scene.cloud
    if cloud.n > MAX_SHEET_GAUSSIANS:
        keep = np.sort(np.random.default_rng(0).choice(cloud.n, MAX_SHEET_GAUSSIANS, replace=False))
        cloud = cloud.subset(keep)
    file_cloud = scene.frame.to_file(cloud)
    cells = []
    for cand in detection.likely():
        frame = CanonicalFrame.for_up(cand.axis)
        stood = frame.to_canonical(file_cloud)
        as_scene = replace(scene, cloud=stood, frame=frame)
        lo, hi = snapshots.robust_bounds(stood.means)
        image = snapshots.render_cloud(stood, snapshots.view_camera(SHEET_VIEW, lo, hi, size), as_scene)
        cells.append((image, f"up='{cand.axis}' ({cand.probability:.0%})"))
    sheet = contact_sheet(cells, columns=len(cells), title="which panel stands upright? pass its up= to load_scene")
    axes = ", ".join(c.axis for c in detection.likely())
    enc = encode_for_client(sheet, budget_bytes=snapshots.RESULT_IMAGE_BUDGET // 2)
    return ImageOut(caption=f"{scene.name}: candidate up axes side by side ({axes}), {SHEET_VIEW} view",
                    data=enc.data, mime=enc.mime_type, width=enc.width, height=enc.height)
