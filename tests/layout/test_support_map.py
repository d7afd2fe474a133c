"""The scene's supports as height maps (what field code lands on and contact is measured against)."""

from __future__ import annotations

import numpy as np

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
