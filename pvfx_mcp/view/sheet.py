"""Contact sheets of views, and the map from a pixel of the image a client saw back to a camera pixel.

A sheet is laid out by ``imaging.sheet``; the client gets it encoded, maybe
scaled down (``imaging.encode``). ``SheetMap`` remembers each cell's camera
and where its pixels landed, so a model that points at (x, y) in the image it
was shown gets (cell, u, v) in that cell's camera: what ``pick_pixel`` needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.imaging.sheet import Box, laid_out_sheet
from pvfx_mcp.renderer import Camera


@dataclass(frozen=True)
class SheetCell:
    label: str
    camera: Camera | None  # None: not a render (e.g. a blank)
    box: Box  # where the cell's image sits on the sheet (sheet pixels)
    frame_time: float | None = None  # an animation frame at this time (its Gaussians are not at rest)


@dataclass
class SheetMap:
    width: int  # sheet pixels
    height: int
    cells: tuple[SheetCell, ...]
    shown_width: int = 0  # the image the client got (after encoding; 0 = not encoded yet)
    shown_height: int = 0
    facts: dict = field(default_factory=dict)

    def shown(self, width: int, height: int) -> "SheetMap":
        self.shown_width, self.shown_height = int(width), int(height)
        return self

    def shown_box(self, index: int) -> tuple[float, float, float, float]:
        """(x, y, w, h) of cell ``index`` in the image the client saw."""
        sw, sh = self.shown_width or self.width, self.shown_height or self.height
        b = self.cells[index].box
        fx, fy = sw / self.width, sh / self.height
        return b.x * fx, b.y * fy, b.w * fx, b.h * fy

    def to_camera(self, x: float, y: float) -> tuple[int, float, float]:
        """(cell index, u, v): pixel (x, y) of the image the client saw, in the camera of the cell under it."""
        sw, sh = self.shown_width or self.width, self.shown_height or self.height
        if not (0 <= x < sw and 0 <= y < sh):
            raise InvalidArgument(f"pixel ({x}, {y}) is outside the {sw}x{sh} image")
        sx, sy = x * self.width / sw, y * self.height / sh
        for i, c in enumerate(self.cells):
            b = c.box
            if b.x <= sx < b.x + b.w and b.y <= sy < b.y + b.h and c.camera is not None:
                return i, (sx - b.x) * c.camera.width / b.w, (sy - b.y) * c.camera.height / b.h
        raise InvalidArgument(f"pixel ({x}, {y}) is not on a rendered view of the sheet (a caption or a gap)")


def view_sheet(images: Sequence[np.ndarray], labels: Sequence[str], cameras: Sequence[Camera | None],
               columns: int | None = None, title: str | None = None,
               frame_times: Sequence[float | None] | None = None) -> tuple[np.ndarray, SheetMap]:
    """Lay out rendered views as one sheet and remember where each one went (``frame_times``: the
    animation time each cell shows, None for the scene at rest)."""
    sheet, layout, placed = laid_out_sheet(list(zip(images, labels)), columns=columns, title=title)
    frame_times = list(frame_times) if frame_times is not None else [None] * len(labels)
    cells = tuple(SheetCell(lbl, cam, box, ft) for lbl, cam, box, ft in zip(labels, cameras, placed, frame_times))
    return sheet, SheetMap(layout.width, layout.height, cells)
