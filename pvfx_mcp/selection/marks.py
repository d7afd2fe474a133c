"""Set-of-marks overviews and selection previews (rendered, numbered, tinted).

The tint is applied to the Gaussians, not the image: each candidate's DC colour
is mixed towards its mark colour in a degree-0 copy of the cloud, the rest is
dimmed, so occlusion and blending stay right. Numbers are drawn with Pillow at
each candidate's projected centre (moved onto a visible pixel of it when the
centre is hidden), white with a black outline so they read on any colour.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene.model import SH_C0, GaussianCloud
from pvfx_mcp.selection.candidates import CandidateSet
from pvfx_mcp.selection.colors import distinct_colors
from pvfx_mcp.selection.masks import as_mask

MARK_VIEWS = ("front-left", "front-right", "top")
PREVIEW_VIEWS = ("front", "left", "top")
HIGHLIGHT_RGB = (1.0, 0.35, 0.1)


@dataclass
class MarkedView:
    view: str
    image: np.ndarray  # (H, W, 3) uint8 with numbers drawn
    label_xy: dict[int, tuple[int, int]] = field(default_factory=dict)  # candidate id -> pixel of its number
    camera: object = None  # the renderer.Camera it was drawn from


def mark_colors(k: int) -> np.ndarray:
    return distinct_colors(k)


def tinted_dc(cloud: GaussianCloud, groups: list[np.ndarray], colors: np.ndarray, mix: float = 0.65,
              dim: float = 0.3) -> np.ndarray:
    """(N, 1, 3) degree-0 SH: each group mixed towards its colour, everything else dimmed."""
    rgb = cloud.base_rgb().astype(np.float32) * dim
    base = cloud.base_rgb().astype(np.float32)
    for m, col in zip(groups, colors):
        rgb[m] = (1 - mix) * base[m] + mix * np.asarray(col, np.float32)
    return ((rgb - 0.5) / SH_C0)[:, None, :].astype(np.float32)


def robust_bbox(points: np.ndarray, q: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box that ignores the outer ``q`` percent of points (floaters)."""
    from pvfx_mcp.view import robust_bounds

    return robust_bounds(points, q=q, min_points=50)


def _render(cloud: GaussianCloud, sh, opacities, camera, background, need_top: bool):
    from pvfx_mcp.renderer import to_uint8
    from pvfx_mcp.view import render_gaussians

    out = render_gaussians(cloud.means, cloud.quats, cloud.scales, opacities, sh, camera, background=background,
                           need_top=need_top)
    return to_uint8(out.rgb), out.top_id.cpu().numpy()


def _camera(view: str, lo, hi, size: int):
    from pvfx_mcp.view import MARKS_MARGIN, view_camera

    return view_camera(view, lo, hi, size, margin=MARKS_MARGIN)


def _font(size: int):
    try:
        return ImageFont.truetype("DejaVuSans-Bold.ttf", size)
    except OSError:
        return ImageFont.load_default(size=size)


def _label_pixel(camera, center, visible: np.ndarray, taken: list[tuple[int, int]],
                 spacing: float) -> tuple[int, int] | None:
    """Where to print a candidate's number: its projected centre when that pixel shows the
    candidate, else its visible pixel nearest the centre; moved along its visible pixels
    when another number already sits within ``spacing``. None when it is not visible."""
    ys, xs = np.nonzero(visible)
    if xs.size == 0:
        return None
    pc = camera.viewmat[:3, :3] @ np.asarray(center, np.float64) + camera.viewmat[:3, 3]
    if pc[2] > 1e-6:
        u = camera.fx * pc[0] / pc[2] + camera.cx
        v = camera.fy * pc[1] / pc[2] + camera.cy
    else:
        u, v = xs.mean(), ys.mean()
    order = np.argsort((xs - u) ** 2 + (ys - v) ** 2, kind="stable")
    ui, vi = int(np.clip(u, 0, camera.width - 1)), int(np.clip(v, 0, camera.height - 1))
    options = ([(ui, vi)] if visible[vi, ui] else []) + [(int(xs[j]), int(ys[j])) for j in order[:: max(1, order.size // 400)]]
    if not taken:
        return options[0]
    placed = np.asarray(taken, np.float64)
    gaps = [float(np.min(np.hypot(placed[:, 0] - x, placed[:, 1] - y))) for x, y in options]
    for (x, y), g in zip(options, gaps):
        if g >= spacing:
            return x, y
    return options[int(np.argmax(gaps))]


def draw_number(img: Image.Image, xy: tuple[int, int], text: str, size: int, fill=(255, 255, 255)) -> None:
    draw = ImageDraw.Draw(img)
    font = _font(size)
    stroke = max(2, size // 8)
    box = draw.textbbox((0, 0), text, font=font, stroke_width=stroke)
    w, h = box[2] - box[0], box[3] - box[1]
    x = int(np.clip(xy[0] - w / 2, 0, img.width - w)) - box[0]
    y = int(np.clip(xy[1] - h / 2, 0, img.height - h)) - box[1]
    draw.text((x, y), text, font=font, fill=fill, stroke_width=stroke, stroke_fill=(0, 0, 0))


def set_of_marks(cloud: GaussianCloud, cands: CandidateSet, views=MARK_VIEWS, size: int = 512,
                 background=(0.0, 0.0, 0.0), font_size: int | None = None, progress=None,
                 should_stop=None) -> list[MarkedView]:
    """The scene from each view with candidate k tinted in mark colour k and numbered k.

    ``progress(i, view)`` before each view; ``should_stop()`` true before a view: ``RenderCancelled``."""
    from pvfx_mcp.errors import RenderCancelled

    size = _size(size)
    colors = mark_colors(len(cands.candidates))
    groups = [c.mask for c in cands.candidates]
    sh = tinted_dc(cloud, groups, colors, mix=0.55)
    # Frame the candidates (a wide floor would make them tiny), with some context.
    framed = cands.labels > 0
    lo, hi = robust_bbox(cloud.means[framed] if framed.sum() >= 10 else cloud.means)
    pad = (hi - lo) * 0.1 + 1e-3
    lo, hi = lo - pad, hi + pad
    fs = font_size or max(14, size // 14)
    out = []
    for i, view in enumerate(views):
        if should_stop is not None and should_stop():
            raise RenderCancelled(f"cancelled after {i} of {len(views)} views")
        if progress is not None:
            progress(i, f"rendering {view}")
        cam = _camera(view, lo, hi, size)
        img_arr, top = _render(cloud, sh, cloud.opacities, cam, background, need_top=True)
        img = Image.fromarray(img_arr)
        placed: dict[int, tuple[int, int]] = {}
        pix_label = np.where(top >= 0, cands.labels[np.clip(top, 0, None)], 0)
        for c in cands.candidates:
            xy = _label_pixel(cam, c.center, pix_label == c.id, list(placed.values()), fs * 1.3)
            if xy is not None:
                placed[c.id] = xy
                draw_number(img, xy, str(c.id), fs)
        out.append(MarkedView(view, np.asarray(img), placed, cam))
    return out


def preview_images(cloud: GaussianCloud, mask, views=PREVIEW_VIEWS, size: int = 384,
                   background=(0.0, 0.0, 0.0), context: float = 0.35) -> list[tuple[str, np.ndarray]]:
    """The selection highlighted (tinted, fully shown) and the rest dimmed and faded, from views
    framed on the selection. ``context`` widens the frame by that fraction of the selection's size."""
    return [(v, img) for v, img, _ in preview_views(cloud, mask, views, size, background, context)]


def preview_views(cloud: GaussianCloud, mask, views=PREVIEW_VIEWS, size: int = 384,
                  background=(0.0, 0.0, 0.0), context: float = 0.35) -> list[tuple[str, np.ndarray, object]]:
    """``preview_images`` with each view's camera: (view, image, camera)."""
    mask = as_mask(mask, cloud.n)
    size = _size(size)
    if not mask.any():
        raise InvalidArgument("the selection is empty: nothing to preview")
    sh = tinted_dc(cloud, [mask], np.array([HIGHLIGHT_RGB]), mix=0.45, dim=0.35)
    lo, hi = robust_bbox(cloud.means[mask], q=0.5)
    pad = (hi - lo) * context * 0.5 + 1e-3
    out = []
    for view in views:
        cam = _camera(view, lo - pad, hi + pad, size)
        # Context behind the selection stays faintly visible; anything between the
        # camera and the selection is nearly cleared so it cannot hide it.
        depth = cloud.means.astype(np.float64) @ cam.viewmat[2, :3] + cam.viewmat[2, 3]
        near = np.percentile(depth[mask], 1)
        fade = np.where(depth < near, 0.06, 0.4)
        opac = np.where(mask, cloud.opacities, cloud.opacities * fade).astype(np.float32)
        img, _ = _render(cloud, sh, opac, cam, background, need_top=False)
        out.append((view, img, cam))
    return out


def side_by_side(images: list[np.ndarray], gap: int = 4) -> np.ndarray:
    """Images in one row (same height assumed) separated by a dark gap."""
    h = max(i.shape[0] for i in images)
    w = sum(i.shape[1] for i in images) + gap * (len(images) - 1)
    canvas = np.full((h, w, 3), 24, np.uint8)
    x = 0
    for im in images:
        canvas[: im.shape[0], x : x + im.shape[1]] = im
        x += im.shape[1] + gap
    return canvas


def _size(size) -> int:
    try:
        s = int(size)
    except (TypeError, ValueError):
        raise InvalidArgument(f"image size must be an integer, got {size!r}") from None
    if not 32 <= s <= 2048:
        raise InvalidArgument(f"image size must be in 32..2048 pixels, got {size}")
    return s
