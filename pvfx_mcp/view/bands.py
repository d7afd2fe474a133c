"""One large render split into bands of rows, drawn side by side on the render threads.

A render of millions of Gaussians goes alone (``parallel.side_by_side``: its
temporaries fill the memory budget), on one thread, so the other cores idle
through a 3M load's overview and a sheet's full-detail checks. So it is drawn
in bands of rows, one per render thread. Rows are cut where as many Gaussian
centres fall on either side (a sample's), on a multiple of the largest tile
edge, so the tiles of a band are the tiles of the whole image.

Two ways: with nothing static (a plain render, or every Gaussian moving),
``render_split_bands`` projects the frame once in slices and each band
composites the splats that reach it (``renderer.split``); a frame over a
static part draws each band as a camera of its own (``draw_in_bands``,
``Camera.band``: the same projection and clamps, so its pixels are the whole
render's rows), each with its cached static pass.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from pvfx_mcp.renderer import Camera, RenderOutput
from pvfx_mcp.renderer.binning import TILES
from pvfx_mcp.renderer.split import render_split, stitch

from .parallel import on_render_thread, render_each, render_threads

MIN_GAUSSIANS = 300_000  # below this a render is quick, and frames of a call already go side by side
MIN_ROWS = 32  # per band
ROW_STEP = max(TILES)
SAMPLE = 20_000  # centres that place the cuts


def rows_for(camera: Camera, means, drawn: int) -> list[tuple[int, int]] | None:
    """The bands (row ranges) to draw ``drawn`` Gaussians (centres about ``means``) in, or None to draw
    them whole: a small render, a single render thread, or a caller already on a render thread (its
    neighbours are busy)."""
    threads = render_threads()
    if drawn < MIN_GAUSSIANS or threads < 2 or on_render_thread():
        return None
    k = min(threads, camera.height // MIN_ROWS)
    if k < 2:
        return None
    cuts = _balanced_cuts(camera, means, k)
    edges = [0] + cuts + [camera.height]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:])]


def _balanced_cuts(camera: Camera, means: np.ndarray, k: int) -> list[int]:
    """k - 1 rows, increasing, on ``ROW_STEP``, at least ``MIN_ROWS`` apart, that split the sampled
    centres in view into k equal parts (equal rows where none is in view)."""
    pts = np.asarray(means[:: max(1, len(means) // SAMPLE)], np.float64)
    v = np.asarray(camera.viewmat, np.float64)
    cam = pts @ v[:3, :3].T + v[:3, 3]
    z = cam[:, 2]
    front = z > 1e-6
    y = camera.fy * cam[front, 1] / z[front] + camera.cy
    y = y[(y >= 0) & (y < camera.height)]
    h = camera.height
    wanted = np.quantile(y, np.arange(1, k) / k) if len(y) >= 4 * k else np.arange(1, k) * h / k
    cuts, lo = [], 0
    for i, row in enumerate(wanted):
        highest = (h - MIN_ROWS * (k - 1 - i)) // ROW_STEP * ROW_STEP  # room left for the bands below
        lo = min(max(int(round(row / ROW_STEP)) * ROW_STEP, lo + MIN_ROWS), highest)
        cuts.append(lo)
    return cuts


def render_bands(draw: Callable[[int], RenderOutput], count: int) -> list[RenderOutput]:
    """``[draw(k) for k in range(count)]`` on the render threads."""
    return render_each(draw, list(range(count)), what="bands")


def draw_in_bands(draw: Callable[[Camera], RenderOutput], camera: Camera, rows) -> RenderOutput:
    """``draw(camera)`` (``rows`` None), or ``draw`` of each band of ``rows`` stitched."""
    if rows is None:
        return draw(camera)
    cams = [camera.band(a, b) for a, b in rows]
    return stitch(render_bands(lambda k: draw(cams[k]), len(cams)))


def render_split_bands(sources, camera: Camera, rows, background, need_top: bool = False, weights: bool = False):
    """``renderer.split.render_split`` on the render threads: projected once in slices, composited in
    the bands ``rows`` (every step's tasks side by side)."""
    return render_split(sources, camera, rows, lambda fn, items: render_bands(fn, len(items)),
                        background=background, need_top=need_top, weights=weights)
