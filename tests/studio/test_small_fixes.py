"""Smaller fixes of issue 11: a new selection on an existing animation, subtracting a stored selection,
reloading a scene."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene import load_default_scene
from tests.server.common import PHASES, RISE_AND_FADE

from .conftest import start


def test_propose_phases_with_a_new_selection_applies_it(studio):
    scene, ball, anim = start(studio, "ball")
    mug = studio.select(scene, label="mug", preview=False)[0]["selection_id"]
    # without phases: nothing changes yet, and the result says when it will
    out = studio.propose_phases(None, "rise", animation_id=anim, selection_id=mug)
    assert "selection_change" in out and studio.animation(anim).selection_id == ball
    out = studio.propose_phases(None, "rise", animation_id=anim, selection_id=mug, phases=PHASES)
    a = studio.animation(anim)
    labels = load_default_scene().labels
    assert a.selection_id == mug and a.selection_count == int((labels == 6).sum())
    assert "now moves" in out["selection_change"] and out["ctx"]["n"] == a.selection_count
    # the field now runs on the mug: its diagnostics count the mug's Gaussians
    d = studio.set_field(anim, RISE_AND_FADE)
    assert f"{a.selection_count} Gaussians selected" in d["summary"]
    # the same selection again is no change; another scene's id is refused clearly
    assert "selection_change" not in studio.propose_phases(None, "rise", animation_id=anim, selection_id=mug,
                                                            phases=PHASES)
    with pytest.raises(InvalidArgument, match="start a new animation"):
        studio.propose_phases("scn_other", "rise", animation_id=anim, phases=PHASES)


def test_subtract_a_stored_selection(studio):
    scene = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    studio.select(scene, box_min=[-10, -10, 0.7], box_max=[10, 10, 10], name="above", preview=False)
    studio.select(scene, label="vase", name="vase", preview=False)
    info = studio.select(scene, selection="vase", op="subtract", base="above", preview=False)[0]
    sel = studio.selection(info["selection_id"])
    cloud = load_default_scene()
    idx = sel.indices
    assert len(idx) and not np.any(cloud.labels[idx] == 2)  # no vase left
    above = cloud.cloud.means[:, 2] >= 0.7
    assert len(idx) == int((above & (cloud.labels != 2)).sum())
    with pytest.raises(InvalidArgument, match="exactly one criterion"):
        studio.select(scene, selection="vase", label="mug")


def test_reloading_a_scene_replaces_its_entry(studio):
    first = studio.load_scene("tabletop", overview=False)[0]
    sel = studio.select(first["scene_id"], label="vase", preview=False)[0]["selection_id"]
    again = studio.load_scene("tabletop", overview=False)[0]
    assert again["scene_id"] == first["scene_id"] and "are kept" in again["reloaded"]
    listed = [s for s in studio.list_scenes() if s["source"] == first["source"]]
    assert len(listed) == 1 and listed[0]["selections"] == [sel]
    # read another way (another up axis) it is another scene, listed beside it
    turned = studio.load_scene("tabletop", up="+y", overview=False)[0]
    assert turned["scene_id"] != first["scene_id"] and "reloaded" not in turned
    assert len([s for s in studio.list_scenes() if s["source"] == first["source"]]) == 2
