"""Rendering scenes and animations into labelled, client-sized images.

Every view is framed on what the model is looking at: the scene, the
selection at rest, or the union of where the animated selection goes over
the sampled times (so an explosion stays in frame).
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.imaging import contact_sheet, encode_for_client
from pvfx_mcp.scene import GaussianCloud, Scene
from pvfx_mcp.renderer import NAMED_VIEWS, frame_bbox_camera, render, to_uint8
from pvfx_mcp.studio.view_words import view_caption

VIEW_NAMES = tuple(NAMED_VIEWS)
MAX_CELLS = 36
# A whole tool result stays under ~1 MB of base64 (Claude Desktop's cap).
RESULT_IMAGE_BUDGET = 700_000
BACKGROUND = (1.0, 1.0, 1.0)


def check_view(view: str) -> None:
    if view not in NAMED_VIEWS:
        raise InvalidArgument(f"unknown view {view!r}; views: {', '.join(VIEW_NAMES)}")


def sh_transform(scene: Scene) -> np.ndarray | None:
    """Canonical -> file rotation for SH view directions (None when SH is degree 0)."""
    if scene.cloud.sh_degree == 0:
        return None
    return np.asarray(scene.frame.rotation, dtype=np.float32).T


def robust_bounds(means: np.ndarray, lo_q: float = 0.5, hi_q: float = 99.5) -> tuple[np.ndarray, np.ndarray]:
    """Bounds that ignore a few stray Gaussians (floaters would shrink every view)."""
    if len(means) < 200:
        return means.min(axis=0), means.max(axis=0)
    return np.percentile(means, lo_q, axis=0), np.percentile(means, hi_q, axis=0)


def render_cloud(cloud: GaussianCloud, camera, scene: Scene, background=BACKGROUND) -> np.ndarray:
    out = render(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh, camera,
                 background=background, sh_dir_transform=sh_transform(scene))
    return to_uint8(out.rgb)


FRAME_MARGIN = 1.2  # a little room around what is framed (leaves and tips are not cut)


def view_camera(view: str, lo: np.ndarray, hi: np.ndarray, size: int, height: int | None = None):
    az, el = NAMED_VIEWS[view]
    return frame_bbox_camera(lo, hi, az, el, size, height or size, margin=FRAME_MARGIN)


def motion_bounds(rest: np.ndarray, moved: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """What to frame for an animation: the rest pose plus where most of it goes.

    The 10-90th percentiles of the sampled positions follow an object that
    travels (its whole path is dense) but not the few far-flung pieces of an
    explosion, which would shrink the object to a speck.
    """
    lo, hi = robust_bounds(rest)
    if moved:
        pts = np.concatenate(moved)
        if len(pts) >= 200:
            mlo, mhi = np.percentile(pts, 10, axis=0), np.percentile(pts, 90, axis=0)
            lo, hi = np.minimum(lo, mlo), np.maximum(hi, mhi)
    return lo, hi


def _encode(sheet: np.ndarray, caption: str, budget: int = RESULT_IMAGE_BUDGET):
    from pvfx_mcp.studio.entries import ImageOut

    enc = encode_for_client(sheet, budget_bytes=budget)
    return ImageOut(caption=caption, data=enc.data, mime=enc.mime_type, width=enc.width, height=enc.height)


def scene_overview(scene: Scene, size: int = 320, views: Sequence[str] = ("front", "front-left", "top")):
    lo, hi = robust_bounds(scene.cloud.means)
    cells = [(render_cloud(scene.cloud, view_camera(v, lo, hi, size), scene), view_caption(v)) for v in views]
    sheet = contact_sheet(cells, columns=len(cells), title=f"{scene.name}: overview")
    return _encode(sheet, f"{scene.name}: " + ", ".join(views))


def selection_preview(scene: Scene, mask: np.ndarray, size: int = 320,
                      views: Sequence[str] = ("front", "front-left", "top")):
    """The selection highlighted and the rest dimmed, from views framed on the selection."""
    from pvfx_mcp.selection import preview_images

    cells = [(img, v) for v, img in preview_images(scene.cloud, mask, views=views, size=size)]
    sheet = contact_sheet(cells, columns=len(cells), title=f"selection: {int(mask.sum())} Gaussians (rest dimmed)")
    return _encode(sheet, "selection preview: " + ", ".join(views))


def static_sheet(scene: Scene, views: Sequence[str], size: int, mask: np.ndarray | None = None,
                 progress: Callable = lambda *a: None):
    if mask is not None:
        return selection_preview(scene, mask, size=size, views=views)
    cloud = scene.cloud
    lo, hi = robust_bounds(scene.cloud.means)
    cells = []
    for i, v in enumerate(views):
        progress(i, len(views), f"rendering {v}")
        cells.append((render_cloud(cloud, view_camera(v, lo, hi, size), scene), v))
    return _encode(contact_sheet(cells, columns=min(len(cells), 4), title=scene.name), f"{scene.name}: {', '.join(views)}")


def animation_sheet(scene: Scene, mask: np.ndarray, programs: Sequence[tuple[str, object]], executor,
                    times: Sequence[float], views: Sequence[str], size: int, duration: float, seed: int,
                    progress: Callable = lambda *a: None, title: str = ""):
    """Rows = (hypothesis, view), columns = times. Returns (image, facts about the frames)."""
    from pvfx_mcp.animation import animate_frames

    frames_by_hyp = []
    for label, program in programs:
        frames_by_hyp.append((label, animate_frames(scene.cloud, mask, program, executor, list(times),
                                                   duration=duration, seed=seed)))
    lo, hi = motion_bounds(scene.cloud.means[mask], [f.means[mask] for _, frames in frames_by_hyp for f in frames])
    cameras = {v: view_camera(v, lo, hi, size) for v in views}
    total = len(frames_by_hyp) * len(views) * len(times)
    cells, done = [], 0
    for label, frames in frames_by_hyp:
        for v in views:
            for t, frame in zip(times, frames):
                progress(done, total, f"{label} {v} t={t:g}s")
                img = render_cloud(frame, cameras[v], scene)
                cells.append((img, f"{label} · {v} · t={t:g}s"))
                done += 1
    sheet = contact_sheet(cells, columns=len(times), title=title[:120])
    meta = {"cells": len(cells), "layout": "rows = hypothesis x view, columns = time"}
    return _encode(sheet, f"{title[:60]}: {len(cells)} frames"), meta
