"""Refining selections: exact numbers on a known grid, label ground truth on the tabletop, a pixel pick."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene import GaussianCloud
from pvfx_mcp.selection import refine as R
from pvfx_mcp.selection.masks import iou


def _points(means) -> GaussianCloud:
    means = np.asarray(means, np.float32)
    n = len(means)
    return GaussianCloud(means, np.tile([1, 0, 0, 0], (n, 1)).astype(np.float32), np.full((n, 3), 0.01, np.float32),
                         np.full(n, 0.9, np.float32), np.zeros((n, 1, 3), np.float32))


@pytest.fixture(scope="module")
def grid():
    """A 20 x 20 x 1 lattice with spacing 1: distances are exact integers and sqrt(2)s."""
    g = np.stack(np.meshgrid(np.arange(20), np.arange(20), [0.0], indexing="ij"), -1).reshape(-1, 3)
    return _points(g)


def test_grow_and_shrink_exact_on_lattice(grid):
    x = grid.means[:, 0]
    left = x <= 4  # columns 0..4
    assert R.grow(grid, left, 1.0).sum() == 6 * 20  # one more column (diagonals are sqrt(2) away)
    assert R.grow(grid, left, 2.5).sum() == 7 * 20
    assert np.array_equal(R.grow(grid, left, 2.5), x <= 6)
    assert np.array_equal(R.shrink(grid, left, 1.0), x <= 3)  # column 4 touches column 5
    assert np.array_equal(R.shrink(grid, left, 2.0), x <= 2)
    assert np.array_equal(R.grow(grid, left, 0), left)
    with pytest.raises(InvalidArgument, match=">= 0"):
        R.grow(grid, left, -1)
    with pytest.raises(InvalidArgument, match="finite"):
        R.shrink(grid, left, float("nan"))


def test_drop_outliers_removes_exactly_the_strays():
    rng = np.random.default_rng(3)
    blob = rng.normal(scale=0.05, size=(2000, 3))
    strays = rng.uniform(2.0, 3.0, size=(12, 3)) * rng.choice([-1, 1], size=(12, 3))
    cloud = _points(np.vstack([blob, strays]))
    kept = R.drop_outliers(cloud, np.ones(cloud.n, bool), k=8, std_ratio=3.0)
    assert not kept[2000:].any()
    assert kept[:2000].sum() >= 1990


def test_largest_part_and_parts_on_tabletop(tabletop):
    vase = tabletop.labels == 2
    ball = tabletop.labels == 5
    assert vase.sum() > ball.sum()
    both = vase | ball
    assert np.array_equal(R.keep_largest_part(tabletop.cloud, both), vase)
    parts = R.connected_parts(tabletop.cloud, both)
    assert np.array_equal(parts == 2, ball)


def test_grow_from_ball_reaches_only_the_table(tabletop):
    ball = tabletop.labels == 5
    grown = R.grow(tabletop.cloud, ball, 0.01)
    added = grown & ~ball
    assert added.sum() > 0
    # Within 1 cm of the ball there is only the table top it rests on.
    assert set(np.unique(tabletop.labels[added])) == {1}
    assert np.all(tabletop.cloud.means[added, 2] > 0.74)


def test_color_similarity_picks_the_red_ball(tabletop):
    cloud = tabletop.cloud
    ball = tabletop.labels == 5
    seed = int(np.flatnonzero(ball)[0])
    ref = np.median(cloud.base_rgb()[ball], axis=0)
    same = R.select_color(cloud, ref, tolerance=0.1)  # chroma: shading and highlights aside
    assert iou(same, ball) > 0.8
    assert set(np.unique(tabletop.labels[same])) == {5}  # nothing else on the table is that red
    plain = R.select_color(cloud, ref, tolerance=0.12, space="rgb")  # shadowed side only
    assert 0 < (plain & ball).sum() < same.sum()
    within = R.select_color(cloud, ref, 0.1, within=cloud.means[:, 0] > 0.2)
    assert within.sum() == (same & (cloud.means[:, 0] > 0.2)).sum()
    assert R.color_of(cloud, seed).shape == (3,)
    with pytest.raises(InvalidArgument):
        R.select_color(cloud, (1, 0), 0.1)
    with pytest.raises(InvalidArgument, match="out of range"):
        R.color_of(cloud, cloud.n)


def test_pixel_pick_on_rendered_view(tabletop):
    from pvfx_mcp.renderer import named_view_camera

    cloud = tabletop.cloud
    ball = tabletop.labels == 5
    cam = named_view_camera("front", cloud.means[ball].min(0), cloud.means[ball].max(0), width=64, height=64)
    hit = R.pixel_hit(cloud, cam, 32, 32)
    assert hit is not None and tabletop.labels[hit.gaussian_id] == 5
    picked = R.pick_pixel(cloud, cam, 32, 32, radius_px=3, depth_tolerance=0.02)
    assert picked[hit.gaussian_id]
    assert picked.sum() >= 3
    assert (picked & ball).sum() / picked.sum() >= 0.9
    # A corner pixel from a close view of the ball shows the scene behind it: not the ball.
    with pytest.raises(InvalidArgument, match="outside"):
        R.pick_pixel(cloud, cam, 64, 10)
