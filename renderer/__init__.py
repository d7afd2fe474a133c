"""pvfx's torch 3DGS rasterizer (CPU or CUDA): cameras, EWA projection, SH, tile binning, compositing.

Set ``PVFX_RENDER_COMPILE=1`` (or pass ``render(..., compile=True)``) to run the
compositing kernel through torch.compile; eager is the default.
"""

from .camera import NAMED_VIEWS, Camera, frame_bbox_camera, look_at, named_view_camera, orbit_camera
from .render import RenderOutput, render, to_uint8

__all__ = [
    "Camera",
    "NAMED_VIEWS",
    "RenderOutput",
    "frame_bbox_camera",
    "look_at",
    "named_view_camera",
    "orbit_camera",
    "render",
    "to_uint8",
]
