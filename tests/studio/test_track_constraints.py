"""A plan's floor constraint (no time window) holds for every selection track, not only the first: a later
track that sinks through the table fails it, one that stays on it passes."""

from __future__ import annotations

from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace

SINK = "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 2] -= 0.05 * t\n    return out\n"
RISE = "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 2] += 0.05 * t\n    return out\n"


def test_a_later_track_is_checked_against_the_floor(tmp_path):
    st = Studio(Workspace(tmp_path / "ws"), policy=AllowedRoots.of([tmp_path]))
    try:
        scene = st.load_scene("tabletop", overview=False)[0]["scene_id"]
        ball = st.select(scene, label="ball", preview=False)[0]["selection_id"]
        mug = st.select(scene, label="mug", preview=False)[0]["selection_id"]
        anim = st.propose_phases(scene, "two objects", duration=4.0, selection_id=ball, background="off",
                                 phases=[{"title": "move", "start": 0.0, "end": 4.0}],
                                 constraints=[{"kind": "floor"}])["animation_id"]
        st.propose_phases(None, "", animation_id=anim, track="mug", selection_id=mug)
        st.set_field(anim, RISE)
        sunk = st.set_field(anim, SINK, track="mug")
        assert sunk["checks"]["ok"] is False
        assert [c["kind"] for c in sunk["checks"]["constraints"]] == ["floor"]
        risen = st.set_field(anim, RISE, track="mug")
        assert risen["checks"]["ok"] is True
    finally:
        st.close()
