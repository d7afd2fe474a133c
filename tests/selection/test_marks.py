"""Set-of-marks and preview images on the tabletop: numbers sit on their candidate, tints differ."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.selection.candidates import find_candidates
from pvfx_mcp.selection.colors import distinct_colors
from pvfx_mcp.selection.marks import preview_images, set_of_marks


def test_mark_colors_are_distinct():
    cols = distinct_colors(12)
    d = np.linalg.norm(cols[:, None] - cols[None], axis=-1)
    d[np.eye(12, dtype=bool)] = 9
    assert d.min() > 0.15
    assert np.all((cols >= 0) & (cols <= 1))


def test_set_of_marks_numbers_every_candidate(tabletop):
    from pvfx_mcp.renderer import named_view_camera, render

    cands = find_candidates(tabletop.cloud)
    views = set_of_marks(tabletop.cloud, cands, views=("front-left",), size=160)
    assert len(views) == 1
    v = views[0]
    assert v.image.shape == (160, 160, 3) and v.image.dtype == np.uint8
    # From the front-left every tabletop object is in sight, so every candidate is numbered.
    assert sorted(v.label_xy) == [c.id for c in cands.candidates]
    # Each number sits on a pixel where its own candidate dominates the (untinted) render.
    framed = cands.labels > 0
    lo, hi = np.percentile(tabletop.cloud.means[framed], 1, 0), np.percentile(tabletop.cloud.means[framed], 99, 0)
    pad = (hi - lo) * 0.1 + 1e-3
    cam = named_view_camera("front-left", lo - pad, hi + pad, width=160, height=160)
    c = tabletop.cloud
    top = render(c.means, c.quats, c.scales, c.opacities, c.sh[:, :1], cam).top_id.numpy()
    for cid, (x, y) in v.label_xy.items():
        assert top[y, x] >= 0 and cands.labels[top[y, x]] == cid
    # Numbers are drawn: white and black text pixels exist around each label.
    for x, y in v.label_xy.values():
        patch = v.image[max(0, y - 8): y + 8, max(0, x - 8): x + 8].astype(int)
        assert (patch.min(-1) > 230).any() and (patch.max(-1) < 25).any()


def test_preview_highlights_the_selection(tabletop):
    ball = tabletop.labels == 5
    imgs = preview_images(tabletop.cloud, ball, views=("front",), size=96)
    assert [name for name, _ in imgs] == ["front"]
    img = imgs[0][1].astype(int)
    centre = img[40:56, 40:56].reshape(-1, 3).mean(0)
    corners = np.concatenate([img[:10, :10].reshape(-1, 3), img[:10, -10:].reshape(-1, 3)]).mean(0)
    # Framed on the ball: the centre is the bright tinted ball, the surroundings dimmed.
    assert centre[0] > 120 and centre[0] > centre[2] + 40
    assert centre.sum() > 2 * corners.sum()
    with pytest.raises(InvalidArgument, match="empty"):
        preview_images(tabletop.cloud, np.zeros_like(ball), size=96)
    with pytest.raises(InvalidArgument, match="unknown view"):
        preview_images(tabletop.cloud, ball, views=("sideways",), size=96)
