"""The demo's scripted judge never praises a result whose subject leaves the frame, and render_snapshots
reports how much of what moves is in view (zoomed in on the built-in scene, it is not all)."""

from __future__ import annotations

import pytest

from pvfx_mcp.demo.judge import judge
from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace

HOP = {"overall": {"centers": {"moved_from_rest_mean_end": 0.0, "centroid_shift_from_rest_end": [0, 0, 0]}},
       "phases": [{"centers": {"moved_from_rest_max": 0.5}}], "constraints": [], "flicker": {}}
FACTS = {"extent": [0.2, 0.2, 0.4]}


@pytest.fixture
def studio(tmp_path):
    s = Studio(Workspace(tmp_path / "ws"), policy=AllowedRoots.of([tmp_path]))
    yield s
    s.close()


def test_a_subject_out_of_frame_is_not_praised():
    seen, notes_seen = judge("hop", HOP, FACTS, in_frame=1.0)
    assert seen > 70 and "frame" not in notes_seen
    assert judge("hop", HOP, FACTS) == (seen, notes_seen)  # not rendered: judged on the numbers alone
    gone, notes = judge("hop", HOP, FACTS, in_frame=0.4)
    assert gone <= 40 and "leaves the frame (only 40% of it in view" in notes


def test_render_snapshots_reports_what_is_in_frame(studio):
    scene = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    sel = studio.select(scene, label="ball", preview=False)[0]["selection_id"]
    anim = studio.propose_phases(scene, "rise", selection_id=sel,
                                 phases=[{"title": "rise", "start": 0.0, "end": 4.0}])["animation_id"]
    studio.set_field(anim, "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 2] += 0.1 * t\n"
                           "    return out\n")
    framed, _ = studio.render_snapshots(anim, times=[0, 4], views=["front"], size=96)
    assert framed["in_frame"]["A v1"] == 1.0  # the framing follows the motion
    zoomed, _ = studio.render_snapshots(anim, times=[0, 4], views=["front"], size=96, zoom=6.0)
    assert zoomed["in_frame"]["A v1"] < 0.9
