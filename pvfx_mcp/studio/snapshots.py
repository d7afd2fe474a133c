"""The studio's face of the view layer: client images as ``ImageOut``, and the framing names studio ops use.

Everything here is ``pvfx_mcp.view``; this module only turns its sheets into
the studio's ``ImageOut`` (bytes + caption) and keeps the names the studio
operations import in one place.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from pvfx_mcp.renderer import NAMED_VIEWS  # noqa: F401 - re-exported for studio ops
from pvfx_mcp.scene import Scene
from pvfx_mcp.studio.entries import ImageOut
from pvfx_mcp.view import snapshots as _views
from pvfx_mcp.view.canvas import sh_transform  # noqa: F401
from pvfx_mcp.view.framing import VIEW_NAMES, check_view, framing_margin, motion_bounds, robust_bounds, view_camera  # noqa: F401,E501
from pvfx_mcp.view.snapshots import MAX_CELLS, OVERLAYS, RESULT_IMAGE_BUDGET, RenderCancelled, SheetImage  # noqa: F401
from pvfx_mcp.view.sheet import SheetMap


def image_out(img: SheetImage) -> ImageOut:
    return ImageOut(caption=img.caption, data=img.encoded.data, mime=img.encoded.mime_type,
                    width=img.encoded.width, height=img.encoded.height, sheet_map=img.map)


def _encode(sheet: np.ndarray, caption: str, budget: int = RESULT_IMAGE_BUDGET) -> ImageOut:
    """A sheet made elsewhere (set of marks) as a client image."""
    h, w = sheet.shape[:2]
    return image_out(_views.encode(sheet, caption, SheetMap(w, h, ()), budget))


def scene_overview(scene: Scene, size: int = 320, views: Sequence[str] = ("front", "front-left", "top")) -> ImageOut:
    return image_out(_views.scene_overview(scene, size, views))


def selection_preview(scene: Scene, mask: np.ndarray, size: int = 320,
                      views: Sequence[str] = ("front", "front-left", "top")) -> ImageOut:
    return image_out(_views.selection_preview(scene, mask, size, views))


def static_sheet(scene: Scene, views: Sequence[str], size: int, mask: np.ndarray | None = None,
                 progress=lambda *a: None, should_stop=lambda: False) -> ImageOut:
    return image_out(_views.static_sheet(scene, views, size, mask=mask, progress=progress, should_stop=should_stop))


def animation_sheet(scene: Scene, mask: np.ndarray, programs, executor, times, views, size: int, duration: float,
                    seed: int, progress=lambda *a: None, title: str = "", should_stop=lambda: False,
                    lod: bool = True, overlay: str | None = None, margin: float | None = None,
                    zoom: float | None = None) -> tuple[ImageOut, dict]:
    img, meta = _views.animation_sheet(scene, mask, programs, executor, times, views, size, duration, seed,
                                       progress=progress, title=title, should_stop=should_stop, lod=lod,
                                       overlay=overlay, margin=framing_margin(margin, zoom))
    return image_out(img), meta


def timeline_sheet(scene: Scene, timelines, times, views, size: int, progress=lambda *a: None, title: str = "",
                   should_stop=lambda: False, lod: bool = True, overlay: str | None = None,
                   margin: float | None = None, zoom: float | None = None) -> tuple[ImageOut, dict]:
    """(label, Timeline) per hypothesis: every track of each drawn over the scene."""
    img, meta = _views.timeline_sheet(scene, timelines, times, views, size, progress=progress, title=title,
                                      should_stop=should_stop, lod=lod, overlay=overlay,
                                      margin=framing_margin(margin, zoom))
    return image_out(img), meta
