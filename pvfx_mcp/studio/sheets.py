"""The sheets a caller was shown, by id: where each cell's pixels landed and through which camera.

A pixel the model points at is a pixel of the (labelled, possibly downscaled)
image it saw, not of a bare camera image. Renders give their image a
``sheet_id``; ``pick_pixel`` maps (sheet, cell, pixel) back through the
remembered ``view.SheetMap``. Kept in memory for the last few sheets per
caller: after a restart, render again.
"""

from __future__ import annotations

import itertools
import threading
from collections import OrderedDict

from pvfx_mcp.errors import InvalidArgument, NotFoundError

SHEETS_KEPT = 32  # per caller


class SheetBook:
    def __init__(self, kept: int = SHEETS_KEPT):
        self.kept = kept
        self._sheets: dict[str, OrderedDict] = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    def remember(self, owner: str, scene_id: str, sheet_map) -> str | None:
        """The sheet's id (None when it maps no rendered cell)."""
        if sheet_map is None or not any(c.camera is not None for c in sheet_map.cells):
            return None
        with self._lock:
            sid = f"sheet_{next(self._ids)}"
            book = self._sheets.setdefault(owner, OrderedDict())
            book[sid] = (scene_id, sheet_map)
            while len(book) > self.kept:
                book.popitem(last=False)
        return sid

    def camera_pixel(self, owner: str, sheet_id: str, pixel, cell: int | None = None):
        """(scene_id, camera, u, v, facts) for ``pixel`` of the image shown as ``sheet_id``: [x, y] in the whole
        image, or with ``cell`` (0-based, in label order) from that cell's top-left. ``facts``: the cell, its
        label, where it sits in the image shown and the camera pixel."""
        with self._lock:
            hit = self._sheets.get(owner, {}).get(sheet_id)
            known = list(self._sheets.get(owner, {}))
        if hit is None:
            raise NotFoundError(f"unknown sheet {sheet_id!r}; sheets you were shown: "
                                f"{', '.join(known[-8:]) or 'none'} (render_snapshots or a selection preview "
                                "returns one as sheet_id)")
        scene_id, smap = hit
        try:
            x, y = (float(p) for p in pixel)
        except (TypeError, ValueError):
            raise InvalidArgument(f"pixel must be [x, y], got {pixel!r}") from None
        if cell is not None:
            if not (0 <= int(cell) < len(smap.cells)):
                raise InvalidArgument(f"cell {cell} is not on {sheet_id} (it has cells 0-{len(smap.cells) - 1})")
            x0, y0, w, h = smap.shown_box(int(cell))
            if not (0 <= x < w and 0 <= y < h):
                raise InvalidArgument(f"pixel ({x:g}, {y:g}) is outside cell {cell}, {w:.0f}x{h:.0f} as shown")
            x, y = x0 + x, y0 + y
        i, u, v = smap.to_camera(x, y)
        c = smap.cells[i]
        if c.frame_time is not None:
            raise InvalidArgument(f"cell {i} ({c.label}) is an animation frame, where things have moved: pick on "
                                  "a scene render (render_snapshots(scene_id=...)) or a selection preview")
        x0, y0, _, _ = smap.shown_box(i)
        return scene_id, c.camera, u, v, {"sheet": sheet_id, "cell": i, "cell_label": c.label,
                                          "cell_x0": round(x0, 1), "cell_y0": round(y0, 1),
                                          "camera_pixel": [round(u, 1), round(v, 1)]}
