"""Animation sheets through the view layer: each cell is the full-quality frame exports draw."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.animation import iter_frames
from pvfx_mcp.executor import compile_field
from pvfx_mcp.renderer import render, to_uint8
from pvfx_mcp.view import sh_transform
from pvfx_mcp.view.snapshots import RenderCancelled, animation_frames, animation_sheet

from .conftest import psnr

pytestmark = pytest.mark.shared_data

SWAY_GOLD = """
def centers(t, xyz, ctx):
    a = 0.35 * np.sin(2.0 * t)
    h = xyz[:, 2] - ctx.bbox_min[2]
    out = xyz.copy()
    out[:, 0] = xyz[:, 0] + np.sin(a) * h
    out[:, 2] = ctx.bbox_min[2] + np.cos(a) * h
    return out

def colors(t, rgb, ctx):
    return lerp(rgb, [1.0, 0.78, 0.2], smoothstep(0.0, 2.0, t))
"""
BEND = """
def centers(t, xyz, ctx):
    h = (xyz[:, 2] - ctx.bbox_min[2]) / ctx.extent[2]
    out = xyz.copy()
    out[:, 1] += 0.4 * t * ctx.extent[2] * h * h
    return out
"""


def _subset(scene, every=3):
    from pvfx_mcp.scene import Scene

    return Scene(scene.cloud.subset(np.arange(0, scene.cloud.n, every)), scene.frame, scene.source, scene.format,
                 name=scene.name)


@pytest.mark.parametrize("src", [SWAY_GOLD, BEND])
def test_cells_are_the_frames_exports_draw(playbot, executor, src):
    scene = _subset(playbot)
    mask = np.zeros(scene.cloud.n, bool)
    mask[scene.cloud.means[:, 2] > np.quantile(scene.cloud.means[:, 2], 0.3)] = True
    prog = compile_field(src)
    times = [0.0, 1.0, 2.0]
    frames = animation_frames(scene, mask, [("A v1", prog)], executor, times, ["front", "left"], 128, 2.0, 7)
    assert set(frames.cells) == {("A v1", v, j) for v in ("front", "left") for j in range(3)}
    clouds = list(iter_frames(scene.cloud, mask, prog, executor, times, 2.0, 7))
    for (label, view, j), img in frames.cells.items():
        f = clouds[j]
        ref = render(f.means, f.quats, f.scales, f.opacities, f.sh, frames.cameras[view], background=(1, 1, 1),
                     sh_dir_transform=sh_transform(scene))
        assert psnr(img / 255.0, to_uint8(ref.rgb) / 255.0) > 45.0, (view, j)
    # the frames moved: the last time differs from the first
    assert psnr(frames.cells[("A v1", "front", 0)] / 255.0, frames.cells[("A v1", "front", 2)] / 255.0) < 35.0


def test_progress_cancellation_and_the_sheet_map(plant, executor):
    scene = _subset(plant, 4)
    mask = np.ones(scene.cloud.n, bool)
    prog = compile_field(SWAY_GOLD)
    seen = []
    img, meta = animation_sheet(scene, mask, [("A v1", prog), ("B v1", prog)], executor, [0.0, 1.0], ["front", "top"],
                                96, 2.0, 7, progress=lambda d, t, m: seen.append((d, t)), title="sway")
    assert meta["cells"] == 8 and meta["shape_maps"] == ["affine", "rest"]
    assert [d for d, _ in seen] == sorted(d for d, _ in seen) and seen[-1][1] == 8
    # a pixel of the image the client got maps back to its cell's camera pixel
    m = img.map
    assert (m.shown_width, m.shown_height) == (img.encoded.width, img.encoded.height)
    cell = m.cells[5]
    sx = (cell.box.x + cell.box.w * 0.25) * m.shown_width / m.width
    sy = (cell.box.y + cell.box.h * 0.75) * m.shown_height / m.height
    k, u, v = m.to_camera(sx, sy)
    assert k == 5 and abs(u - 0.25 * 96) < 1.0 and abs(v - 0.75 * 96) < 1.0
    assert cell.camera.width == 96 and "B v1" in cell.label and "front" in cell.label
    with pytest.raises(Exception, match="not on a rendered view"):
        m.to_camera(1.0, 1.0)  # the title bar
    checks = iter(range(100))
    # checked once per hypothesis before its fields, once per frame while preparing (4), then once per cell
    # before it starts (cells render side by side: a check stops every thread's next cell): the 9th says stop
    with pytest.raises(RenderCancelled, match="cancelled after [0-3] of 8 cells"):
        animation_sheet(scene, mask, [("A v1", prog), ("B v1", prog)], executor, [0.0, 1.0], ["front", "top"], 96,
                        2.0, 7, should_stop=lambda: next(checks) >= 8)
