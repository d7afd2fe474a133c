"""Selection algebra on real and built-in scenes, checked against independent numbers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pvfx_mcp.errors import InvalidArgument, PvfxError
from pvfx_mcp.scene import GaussianCloud
from pvfx_mcp.scene.default_scene import BALL_AT, BALL_RADIUS, TABLE_TOP_Z
from pvfx_mcp.selection import masks as M


def _empty_cloud() -> GaussianCloud:
    z = np.zeros((0, 3), np.float32)
    return GaussianCloud(z, np.zeros((0, 4), np.float32), z.copy(), np.zeros(0, np.float32), np.zeros((0, 1, 3), np.float32))


@pytest.mark.shared_data
def test_box_on_tarot_matches_file_frame_threshold(tarot):
    scene, file_cloud = tarot
    # In the file, the card box is y < 0.44 (up = -y); canonically that is z > -0.44.
    expected = file_cloud.means[:, 1] < 0.44
    assert expected.sum() == 79694  # README: the mat is ~34.5k Gaussians at y > 0.45
    got = M.select_box(scene.cloud, (None, None, -0.44), (None, None, None))
    assert got.sum() == expected.sum()
    assert np.array_equal(got, expected)
    mat = M.select_box(scene.cloud, (None, None, None), (None, None, -0.45))
    assert mat.sum() == int((file_cloud.means[:, 1] > 0.45).sum()) == 34533


def test_sphere_around_ball_holds_the_ball(tabletop):
    centre = (BALL_AT[0], BALL_AT[1], TABLE_TOP_Z + BALL_RADIUS)
    got = M.select_sphere(tabletop.cloud, centre, BALL_RADIUS * 1.1)
    ball = tabletop.labels == 5
    assert (got & ball).sum() / ball.sum() > 0.99
    # Only the ball and the patch of table top right under it fit in that sphere.
    assert set(np.unique(tabletop.labels[got])) <= {1, 5}
    assert (got & ball).sum() / got.sum() > 0.9


def test_label_by_name_and_id(tabletop):
    vase = M.select_label(tabletop.labels, tabletop.label_names, "vase")
    assert vase.sum() == (tabletop.labels == 2).sum() > 1000
    assert np.array_equal(M.select_label(tabletop.labels, tabletop.label_names, 2), vase)
    assert np.array_equal(M.select_label(tabletop.labels, tabletop.label_names, "VASE"), vase)
    with pytest.raises(InvalidArgument, match="available: .*vase"):
        M.select_label(tabletop.labels, tabletop.label_names, "teapot")
    with pytest.raises(InvalidArgument, match="no per-Gaussian labels"):
        M.select_label(None, {}, "vase")


def test_algebra_and_summary(tabletop):
    c = tabletop.cloud
    vase = tabletop.labels == 2
    plant = tabletop.labels == 3
    high = M.select_box(c, (None, None, 0.95), (None, None, None))
    both = M.union(vase, plant)
    assert both.sum() == vase.sum() + plant.sum()
    top_of_vase = M.intersect(vase, high)
    assert top_of_vase.sum() == int((vase & (c.means[:, 2] >= 0.95)).sum()) > 0
    assert M.subtract(both, plant).sum() == vase.sum()
    assert np.array_equal(M.combine(vase, plant, "add"), both)
    assert np.array_equal(M.combine(both, plant, "remove"), vase)
    with pytest.raises(InvalidArgument, match="unknown selection operation"):
        M.combine(vase, plant, "xor")
    s = M.summarize(c, vase)
    pts = c.means[vase]
    assert s.count == vase.sum() and s.total == c.n
    assert np.allclose(s.bbox_min, pts.min(0), atol=1e-5) and np.allclose(s.bbox_max, pts.max(0), atol=1e-5)
    assert np.allclose(s.center, pts.mean(0), atol=1e-5)
    assert s.fraction == pytest.approx(vase.sum() / c.n)
    empty = M.summarize(c, np.zeros(c.n, bool))
    assert empty.empty and empty.bbox_min is None


def test_ids_and_bad_arguments(tabletop):
    c = tabletop.cloud
    m = M.select_ids(c, [0, 5, c.n - 1])
    assert m.sum() == 3 and m[c.n - 1]
    with pytest.raises(InvalidArgument, match="out of range"):
        M.select_ids(c, [c.n])
    with pytest.raises(InvalidArgument, match="out of range"):
        M.select_ids(c, [-1])
    with pytest.raises(InvalidArgument, match="integers"):
        M.select_ids(c, [1.5])
    with pytest.raises(InvalidArgument, match="finite"):
        M.select_box(c, (float("nan"), None, None), (None, None, None))
    with pytest.raises(InvalidArgument, match="above box max"):
        M.select_box(c, (1, 0, 0), (0, 1, 1))
    with pytest.raises(InvalidArgument):
        M.select_sphere(c, (0, 0, float("inf")), 1.0)
    with pytest.raises(InvalidArgument, match=">= 0"):
        M.select_sphere(c, (0, 0, 0), -1)
    with pytest.raises(PvfxError, match="different scenes"):
        M.union(np.zeros(3, bool), np.zeros(4, bool))
    # A box that holds nothing is an empty selection, not an error.
    assert M.select_box(c, (50, 50, 50), (60, 60, 60)).sum() == 0


def test_degenerate_cloud_never_crashes():
    e = _empty_cloud()
    assert M.select_all(e).shape == (0,)
    assert M.select_box(e, (0, 0, 0), (1, 1, 1)).shape == (0,)
    assert M.select_sphere(e, (0, 0, 0), 1).shape == (0,)
    assert M.summarize(e, np.zeros(0, bool)).count == 0
    with pytest.raises(InvalidArgument):
        M.select_ids(e, [0])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.booleans(), min_size=0, max_size=200))
def test_indices_and_packed_roundtrip(bits):
    m = np.array(bits, dtype=bool)
    n = m.size
    assert np.array_equal(M.indices_to_mask(M.mask_to_indices(m), n), m)
    packed = M.mask_to_packed(m)
    assert len(packed) == (n + 7) // 8
    assert np.array_equal(M.packed_to_mask(packed, n), m)


def test_packed_wrong_length_is_an_error():
    with pytest.raises(InvalidArgument, match="expected 2"):
        M.packed_to_mask(b"\x00", 9)
