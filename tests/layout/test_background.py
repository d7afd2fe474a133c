"""Background completion and shadow lift on the built-in scene, against the scene generated without the object.

The reference is ``generate_tabletop(without=name)``: every other Gaussian bit-identical, the object and its
contact shadow left out. After the object leaves (driven off, lifted away), the final frame's support region
from the default views matches it (mean CIEDE2000 <= 3, no cluster of more than 10 pixels above 10); without
the background track it does not (the baked shadow stays).
"""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.errors import NotFoundError
from pvfx_mcp.scene.default_scene import LABEL_NAMES, generate_tabletop

from .background_compare import measure


def test_reference_without_an_object_keeps_everything_else():
    full = generate_tabletop(0)
    for name in ("bulldozer", "vase", "mug", "ball", "plant"):
        lab = next(k for k, v in LABEL_NAMES.items() if v == name)
        ref = generate_tabletop(0, without=name)
        keep = full.extra["label"] != lab
        assert ref.n == int(keep.sum())
        for attr in ("means", "quats", "scales", "opacities"):
            assert np.array_equal(getattr(full, attr)[keep], getattr(ref, attr)), (name, attr)
        others = keep & (full.extra["label"] != 1)  # everything but the table is bit-identical
        assert np.array_equal(full.sh[others], ref.sh[others[keep]])
        table = ref.extra["label"] == 1
        changed = np.abs(full.sh[keep][table] - ref.sh[table]).max(axis=(1, 2)) > 0
        assert changed.any() == (name != "plant")  # its contact shadow is gone (the plant casts none)
        if changed.any():  # it was darker with the shadow
            assert full.sh[keep][table][changed][:, 0].sum() < ref.sh[table][changed][:, 0].sum()
    with pytest.raises(NotFoundError):
        generate_tabletop(0, without="table")


@pytest.mark.parametrize("name", ["bulldozer", "vase"])
def test_the_support_matches_the_scene_without_the_object(name):
    done = measure(name, size=256)
    assert "lifts its baked shadow" in done["background"]
    assert done["pixels"] > 300
    assert done["mean_de2000"] <= 3.0 and done["largest_cluster_px"] <= 10, done
    if name == "bulldozer":  # without the background track its shadow stays painted on the table
        left = measure(name, size=256, background="off")
        assert left["mean_de2000"] > 3.0 or left["largest_cluster_px"] > 10, left


def test_background_off_without_phases_turns_the_track_off(tmp_path):
    """propose_phases(animation_id, background='off') with no phases is a setting: it is applied and said."""
    from pvfx_mcp.studio import Studio
    from pvfx_mcp.workspace import AllowedRoots, Workspace

    st = Studio(Workspace(tmp_path / "ws"), policy=AllowedRoots.of([tmp_path]))
    try:
        scene_id = st.load_scene("tabletop", overview=False)[0]["scene_id"]
        sel = st.select(scene_id, label="ball", preview=False)[0]["selection_id"]
        anim = st.propose_phases(scene_id, "the ball leaves", duration=4.0, selection_id=sel,
                                 phases=[{"title": "away", "start": 0.0, "end": 4.0}])["animation_id"]
        st.set_field(anim, "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 2] += 0.3 * t\n"
                           "    return out\n")
        generated = [t for t in st.animation(anim).tracks if t.kind == "generated"]
        assert generated and generated[0].params.get("enabled", True)
        out = st.propose_phases(None, "", animation_id=anim, background="off")
        assert out["background"] == "background completion off"
        assert not next(t for t in st.animation(anim).tracks if t.kind == "generated").params["enabled"]
    finally:
        st.close()


def test_a_track_named_with_background_or_a_new_selection_says_what_changed(tmp_path):
    """propose_phases(animation_id, track=..., background=...) applies the setting (a user test's
    background='off' beside track='card' was dropped without a word), and a track given another selection
    says that its versions' checks were made on the old one."""
    from pvfx_mcp.studio import Studio
    from pvfx_mcp.workspace import AllowedRoots, Workspace

    st = Studio(Workspace(tmp_path / "ws"), policy=AllowedRoots.of([tmp_path]))
    try:
        scene_id = st.load_scene("tabletop", overview=False)[0]["scene_id"]
        ball = st.select(scene_id, label="ball", preview=False)[0]["selection_id"]
        mug = st.select(scene_id, label="mug", preview=False)[0]["selection_id"]
        anim = st.propose_phases(scene_id, "it leaves", duration=4.0, selection_id=ball,
                                 phases=[{"title": "away", "start": 0.0, "end": 4.0}])["animation_id"]
        st.set_field(anim, "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 2] += 0.3 * t\n"
                           "    return out\n")
        first = st.animation(anim).tracks[0].id
        out = st.propose_phases(None, "it leaves", animation_id=anim, track=first, background="off")
        assert out["background"] == "background completion off" and "selection_change" not in out
        assert not next(t for t in st.animation(anim).tracks if t.kind == "generated").params["enabled"]
        out = st.propose_phases(None, "it leaves", animation_id=anim, track=first, selection_id=mug)
        assert "background" not in out
        change = out["selection_change"]
        assert f"now moves {mug}" in change and f"it moved {ball}" in change and "set_field" in change, change
        assert st.animation(anim).track(first).selection_id == mug
    finally:
        st.close()
