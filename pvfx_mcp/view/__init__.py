"""The view layer: framing, drawing frames (static scene + layers), level of detail, contact sheets.

The only package that calls the renderer. ``framing`` owns bounds and view
cameras, ``canvas`` draws a scene's frames with the static/moving cache (a large
render drawn alone in bands of rows side by side, ``bands``),
``layer`` builds the Gaussians a frame adds or replaces, ``lod`` simplifies
large scenes for previews, ``sheet`` lays out contact sheets and maps a pixel
of the image a client saw back to a camera pixel, ``snapshots`` makes the
client images (it imports the selection and animation packages; the rest
depends only on scene and renderer).
"""

from pvfx_mcp.view.canvas import BACKGROUND, SceneView, cloud_image, render_gaussians, sh_transform, view_for
from pvfx_mcp.view.framing import (
    FRAME_MARGIN,
    framed_camera,
    MARKS_MARGIN,
    VIEW_NAMES,
    check_view,
    motion_bounds,
    orbit_framing,
    orbit_path,
    robust_bounds,
    view_camera,
)
from pvfx_mcp.view.layer import Layer, cloud_layer, moved_layer
from pvfx_mcp.view.sheet import SheetCell, SheetMap, view_sheet

__all__ = [
    "BACKGROUND", "FRAME_MARGIN", "MARKS_MARGIN", "VIEW_NAMES", "Layer", "SceneView", "SheetCell", "SheetMap",
    "check_view", "cloud_image", "cloud_layer", "framed_camera", "motion_bounds", "moved_layer", "orbit_framing", "orbit_path", "render_gaussians",
    "robust_bounds", "sh_transform", "view_camera", "view_for", "view_sheet",
]
