"""Where the canonical axes point in each named view, in image terms, for captions and load results.

A model reading "front" needs to know which way +x and +y go on screen to
write "move toward the viewer" or "step left" as field code. The words come
from the real view cameras (``view.framing``): x right, y down, z forward.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from pvfx_mcp.renderer import NAMED_VIEWS
from pvfx_mcp.view.framing import framed_camera

AXIS_VECTORS = {"+x": (1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0), "+z": (0.0, 0.0, 1.0)}
# The camera of each side view sits on this canonical direction (azimuth 0 = +x, 90 = +y).
CAMERA_SIDE = {"front": "+x", "left": "+y", "back": "-x", "right": "-y", "top": "+z"}


def _image_direction(v: np.ndarray, rot: np.ndarray) -> str:
    """'right', 'up-left', 'toward you' ... for a world direction seen by a camera with rows right, down, forward."""
    right, down, depth = rot @ v
    if abs(depth) > 0.8:
        return "toward you" if depth < 0 else "away from you"
    words = []
    if abs(down) > 0.38:
        words.append("up" if down < 0 else "down")
    if abs(right) > 0.38:
        words.append("right" if right > 0 else "left")
    text = "-".join(words)
    if abs(depth) > 0.38:
        text += " and toward you" if depth < 0 else " and away"
    return text


@lru_cache(maxsize=None)
def axis_words(view: str) -> dict[str, str]:
    """{'+x': 'toward you', '+y': 'right', '+z': 'up'} for a named view."""
    az, el = NAMED_VIEWS[view]
    cam = framed_camera(az, el, np.full(3, -1.0), np.full(3, 1.0), 64, 64)
    rot = cam.viewmat[:3, :3]
    return {axis: _image_direction(np.array(vec), rot) for axis, vec in AXIS_VECTORS.items()}


def view_caption(view: str) -> str:
    """Short cell caption: 'front: +x toward you, +y right'."""
    w = axis_words(view)
    shown = [f"{a} {w[a]}" for a in ("+x", "+y") if w[a]]
    if view == "top":
        shown = [f"+x {w['+x']}", f"+y {w['+y']}"]
    return f"{view}: " + ", ".join(shown)


def view_description(view: str) -> str:
    """A sentence for the load result: where the camera is and where the axes point."""
    w = axis_words(view)
    side = CAMERA_SIDE.get(view)
    where = f"camera on {side}, looking {('-' if side[0] == '+' else '+') + side[1]}" if side else \
        f"camera at azimuth {NAMED_VIEWS[view][0]:g} deg"
    return f"{where}: +x points {w['+x']}, +y {w['+y']}, +z {w['+z']}"
