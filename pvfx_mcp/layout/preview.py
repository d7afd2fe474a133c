"""A before / after picture of a placement: the scene now and with the object at its new pose.

The moved object is tinted so it is easy to find, its route is drawn over the
"placed" views as a line through the waypoints, and every view is framed on the
object's old and new places plus the target: the first view now and placed,
then the other views placed.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw

from pvfx_mcp.imaging import contact_sheet
from pvfx_mcp.layout.body import Pose
from pvfx_mcp.renderer import NAMED_VIEWS
from pvfx_mcp.scene.model import GaussianCloud
from pvfx_mcp.selection.marks import HIGHLIGHT_RGB, robust_bbox, tinted_dc
from pvfx_mcp.view import cloud_image, framed_camera

PREVIEW_VIEWS = ("front-left", "top")
ROUTE_RGB = (255, 214, 102)
BLOCKED_RGB = (230, 40, 40)  # a route that runs into something


def moved_cloud(cloud: GaussianCloud, mask: np.ndarray, pose: Pose) -> GaussianCloud:
    """A copy of the cloud with the masked Gaussians at ``pose`` (centres moved, orientations turned)."""
    out = cloud.copy()
    out.means[mask] = pose.apply(cloud.means[mask]).astype(np.float32)
    if abs(pose.yaw_deg) > 1e-9:
        half = np.radians(pose.yaw_deg) / 2
        qw, qz = np.cos(half), np.sin(half)
        w, x, y, z = (cloud.quats[mask, i].astype(np.float64) for i in range(4))
        # (qw + qz k) * (w + x i + y j + z k), Hamilton product
        out.quats[mask] = np.stack([qw * w - qz * z, qw * x - qz * y, qw * y + qz * x, qw * z + qz * w],
                                   axis=1).astype(np.float32)
    return out


def _draw_route(img: np.ndarray, camera, points: np.ndarray, color=ROUTE_RGB) -> np.ndarray:
    if len(points) < 2:
        return img
    pc = points @ camera.viewmat[:3, :3].T + camera.viewmat[:3, 3]
    if (pc[:, 2] <= 1e-6).any():
        return img
    uv = np.stack([camera.fx * pc[:, 0] / pc[:, 2] + camera.cx, camera.fy * pc[:, 1] / pc[:, 2] + camera.cy], 1)
    pil = Image.fromarray(img)
    draw = ImageDraw.Draw(pil)
    draw.line([tuple(p) for p in uv.tolist()], fill=color, width=2)
    for u, v in uv.tolist():
        draw.ellipse([u - 3, v - 3, u + 3, v + 3], outline=color, width=2)
    return np.asarray(pil)


def placement_sheet(cloud: GaussianCloud, mask: np.ndarray, pose: Pose, target_mask: np.ndarray | None,
                    route_pivots: np.ndarray | None, title: str, views: Sequence[str] = PREVIEW_VIEWS,
                    size: int = 320, route_clear: bool = True, sh_dir_transform=None) -> np.ndarray:
    after = moved_cloud(cloud, mask, pose)
    focus = [cloud.means[mask], after.means[mask]]
    if target_mask is not None and target_mask.any():
        focus.append(cloud.means[target_mask])
    lo, hi = robust_bbox(np.concatenate(focus).astype(np.float64), q=0.5)
    pad = (hi - lo) * 0.15 + 1e-3
    lo, hi = lo - pad, hi + pad
    # Only what is around the framed box: Gaussians between a close camera and the box would cover
    # the picture (and make the render slow) without showing anything about the placement.
    reach = 0.6 * (hi - lo) + 1e-3
    near = np.all((cloud.means >= lo - reach) & (cloud.means <= hi + reach), axis=1)
    near |= mask | np.all((after.means >= lo - reach) & (after.means <= hi + reach), axis=1)
    cloud, after, mask = cloud.subset(near), after.subset(near), mask[near]
    cells = []
    lift = np.array([0.0, 0.0, 0.5 * float(np.ptp(cloud.means[mask, 2]))])  # draw the route at mid-height
    # The first view before and after, then the other views after only (with the route).
    shots = [("now", cloud, views[0])] + [("placed", after, v) for v in views]
    for row, state, v in shots:
        sh = tinted_dc(state, [mask], np.array([HIGHLIGHT_RGB]), mix=0.35, dim=1.0)
        az, el = NAMED_VIEWS[v]
        cam = framed_camera(az, el, lo, hi, size, size, margin=1.1)
        img = cloud_image(state, cam, sh=sh, sh_dir_transform=sh_dir_transform)
        if row == "placed" and route_pivots is not None:
            img = _draw_route(img, cam, np.asarray(route_pivots, np.float64) + lift,
                              ROUTE_RGB if route_clear else BLOCKED_RGB)
        cells.append((img, f"{row} · {v}"))
    return contact_sheet(cells, columns=len(cells), title=title[:120])
