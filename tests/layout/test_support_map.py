"""The scene's supports as height maps (what field code lands on and contact is measured against)."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.layout.support_map import support_map_of, uses_supports


def test_tabletop_support_maps(tabletop_layout):
    smap = support_map_of(tabletop_layout)
    assert smap is support_map_of(tabletop_layout)  # kept on the layout
    assert smap.tops.shape[0] == 2 and not smap.tops.flags.writeable
    floor, table = smap.names  # lowest first
    pts = np.array([[0.0, 0.0, 0.9],     # above the table top
                    [0.0, 0.0, 0.3],     # under it: the floor
                    [0.0, 0.0, 0.76],    # on it
                    [1.4, 1.8, 0.5],     # beyond the floor the capture saw: the floor goes on
                    [0.0, 0.0, -0.2]])   # below every support: none
    h = smap.height_under(pts)
    np.testing.assert_allclose(h[:4], [0.75, 0.0, 0.75, 0.0], atol=0.01)
    assert h[4] == -np.inf
    assert list(smap.level_under(pts, pts[:, 2])) == [1, 0, 1, 0, -1]
    fields = smap.ctx_fields()
    assert fields["support_tops"].dtype == np.float32 and fields["support_grid"].shape == (3,)


def test_only_code_that_lands_reads_the_maps():
    assert uses_supports("def centers(t, xyz, ctx):\n    return ballistic(t, xyz, xyz * 0, ctx)\n")
    assert uses_supports("h = support_height(ctx, p)")
    assert not uses_supports("def centers(t, xyz, ctx):\n    return xyz.copy()\n")
    assert not uses_supports("")


def test_a_point_that_lands_back_where_it_rests_is_not_under_its_support(tabletop_layout):
    """A capture's base pokes into the table top. Lifted, turned and set back down in place, those points
    are where the capture had them, not through the table (a user test's lift-spin-drop failed its floor
    constraint at the landing, not at t=0, which is the same pose); set down elsewhere as deep, they are."""
    from pvfx_mcp.animation.contact import contact_report, support_series

    smap = support_map_of(tabletop_layout)
    top = float(smap.height_under(np.array([[0.0, 0.0, 0.9]]))[0])
    rest = np.array([[0.0, 0.0, top - 0.02], [0.05, 0.0, top + 0.01]])  # one poking 0.02 into the top
    up = rest + [0.0, 0.0, 0.3]
    elsewhere = rest + [0.1, 0.05, 0.0]  # the same depth, moved along the table
    frames = np.stack([rest, up, rest, up, elsewhere])
    h = support_series(frames, rest, smap, tolerance=0.005)
    depth = h - frames[:, :, 2]
    assert depth[0, 0] <= 0.005 and depth[2, 0] <= 0.005  # at rest, before and after the lift
    assert depth[4, 0] == pytest.approx(0.02, abs=2e-3)  # set down elsewhere: 0.02 into the table top
    assert (depth[:, 1] <= 0.005).all()  # the one above the top never is
    report = contact_report(np.arange(5.0), frames[:3], rest, smap, 0.005)
    assert report["below_share_max"] == 0.0
