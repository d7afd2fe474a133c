"""A selection that is a piece of something larger (a user test cut 'the front card' off a real capture's
tarot-card box): completing it fills its volume again, and the result says so instead of asking for another
'complete'."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.mark.shared_data
def test_completing_a_piece_of_a_box_says_it_is_a_piece(scenes_dir, tmp_path):
    from pvfx_mcp.studio import Studio
    from pvfx_mcp.workspace import AllowedRoots, Workspace

    studio = Studio(Workspace(tmp_path / "ws"), policy=AllowedRoots.of([scenes_dir]))
    try:
        info = studio.load_scene(str(scenes_dir / "academic_tarot_cards.ply"), overview=False)[0]
        sid = info["scene_id"]
        deck = studio.select(sid, candidate=1, preview=False)[0]["selection_id"]
        cloud = studio.scene(sid).cloud
        x = cloud.means[studio.resolve_selection(sid, deck), 0]
        lo, hi = np.array(info["bbox_min"]) - 1.0, np.array(info["bbox_max"]) + 1.0
        slab = studio.select(sid, box_min=[float(np.percentile(x, 85)), float(lo[1]), float(lo[2])],
                             box_max=[float(v) for v in hi], preview=False)[0]  # the front sixth of the box
        before = slab["left_behind"]["inside"]["visible_weight_share"]
        assert before > 0.02 and "action='complete'" in slab["left_behind"]["summary"]
        out = studio.refine_selection(slab["selection_id"], "complete")[0]
        after = out["left_behind"]["inside"]["visible_weight_share"]
        assert out["changed"] > 0 and after >= before  # it grew, and its new volume holds more of the box
        assert "piece of something larger" in out["warning"] and slab["selection_id"] in out["warning"]
        assert "action='complete'" not in out["left_behind"]["summary"]  # no advice to go round again
        # a share above the selection's own weight reads as a multiple, not '966%'
        assert "x its visible weight" in slab["left_behind"]["summary"]
    finally:
        studio.close()
