"""pick_pixel in the image the model saw, end to end through a real MCP client.

The model is shown a labelled, downscaled contact sheet; it points at a pixel
of that image. Here the pixel is found the way a model would (on the tinted
object in the sheet it got), and the Gaussians it picks must be that object's.
"""

from __future__ import annotations

import base64
import io

import numpy as np
import pytest
from mcp import Client
from PIL import Image

from tests.server.common import RISE_AND_FADE, error_text, result_json, start_animation

VIEWS = ["front", "left", "back", "right", "front-left", "top"]


def _image(result) -> np.ndarray:
    block = next(b for b in result.content if b.type == "image")
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(block.data))).convert("RGB")).astype(int)


def _tinted(img: np.ndarray) -> np.ndarray:
    """The selection preview's highlight: bright salmon pixels (the rest is dimmed)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > 110) & (r - g > 25) & (r - b > 40)


@pytest.mark.anyio
async def test_pick_a_pixel_on_the_object_in_the_sheet_gets_its_gaussians(make_server):
    async with Client(make_server()) as c:
        scene = result_json(await c.call_tool("load_scene", {"path": "tabletop"}))["scene_id"]
        mug = result_json(await c.call_tool("select_gaussians", {"scene_id": scene, "label": "mug",
                                                                 "preview": False}))
        vase = result_json(await c.call_tool("select_gaussians", {"scene_id": scene, "label": "vase",
                                                                  "preview": False}))
        r = await c.call_tool("render_snapshots", {"scene_id": scene, "selection_id": vase["selection_id"],
                                                   "views": VIEWS, "size": 512})
        assert not r.is_error, r.content[0].text
        info, img = result_json(r), _image(r)
        sheet = info["sheet_id"]
        assert img.shape[1] < 6 * 512  # the client got a downscaled sheet: its pixels are not camera pixels
        # a pixel on the tinted vase in the second cell (left view), as the model sees it
        cell_w = img.shape[1] / len(VIEWS)
        ys, xs = np.nonzero(_tinted(img))
        inside = (xs > cell_w * 1.05) & (xs < cell_w * 1.95)
        assert inside.sum() > 50
        cx, cy = xs[inside].mean(), ys[inside].mean()
        k = np.argmin((xs[inside] - cx) ** 2 + (ys[inside] - cy) ** 2)
        x, y = float(xs[inside][k]), float(ys[inside][k])

        r = await c.call_tool("refine_selection", {"selection_id": mug["selection_id"], "action": "pick_pixel",
                                                   "sheet": sheet, "pixel": [x, y], "name": "mug+picked"})
        assert not r.is_error, r.content[0].text
        picked = result_json(r)
        assert picked["picked"]["cell"] == 1 and "left" in picked["picked"]["cell_label"]
        assert picked["changed"] >= 1
        # what was added is the vase's: intersect the new selection with the vase
        both = result_json(await c.call_tool("select_gaussians", {
            "scene_id": scene, "label": "vase", "op": "intersect", "base": picked["selection_id"], "preview": False}))
        assert both["count"] >= 0.9 * picked["changed"], (both["count"], picked["changed"])

        # the same pixel given as (cell, pixel inside the cell) picks the same
        r = await c.call_tool("refine_selection", {"selection_id": mug["selection_id"], "action": "pick_pixel",
                                                   "sheet": sheet, "cell": 1,
                                                   "pixel": [x - picked["picked"]["cell_x0"],
                                                             y - picked["picked"]["cell_y0"]]})
        assert not r.is_error, r.content[0].text
        assert result_json(r)["changed"] == picked["changed"]

        # clear errors, nothing changed: the title strip, an unknown sheet, a cell without a sheet, a frame
        for args, words in (({"sheet": sheet, "pixel": [5.0, 2.0]}, "caption or a gap"),
                            ({"sheet": "sheet_999", "pixel": [x, y]}, "unknown sheet"),
                            ({"cell": 1, "pixel": [x, y]}, "needs `sheet`")):
            r = await c.call_tool("refine_selection", {"selection_id": mug["selection_id"], "action": "pick_pixel",
                                                       **args})
            assert words in error_text(r), error_text(r)

        _, sel, anim = await start_animation(c, "ball")
        assert not (await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})).is_error
        r = await c.call_tool("render_snapshots", {"animation_id": anim, "times": [0.0, 1.0]})
        a_sheet = result_json(r)["sheet_id"]
        r = await c.call_tool("refine_selection", {"selection_id": sel, "action": "pick_pixel", "sheet": a_sheet,
                                                   "cell": 1, "pixel": [40.0, 40.0]})
        assert "animation frame" in error_text(r)
