"""Layout on a real capture: the tarot box stands on its mat (the capture's base Gaussians poke into it)."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.layout import build_entities, build_layout, layout_facts, place
from pvfx_mcp.layout.body import Body
from pvfx_mcp.layout.contacts import entity_contact
from pvfx_mcp.scene import load_ply, load_scene_file


@pytest.mark.shared_data
def test_tarot_box_rests_on_its_mat_and_can_be_moved_on_it(scenes_dir):
    path = scenes_dir / "academic_tarot_cards.ply"
    scene = load_scene_file(path, up="-y")
    layout = build_layout(scene.cloud)
    entities = build_entities(layout, [])
    facts = layout_facts(layout, entities)
    (mat,) = facts["supports"]
    y = np.asarray(load_ply(path).means[:, 1])  # file frame: the mat is the layer at y > 0.45 (up = -y)
    assert mat["height"] == pytest.approx(-np.median(y[y > 0.45]), abs=0.01)
    (box,) = facts["objects"]
    assert box["rests_on"]["name"] == mat["name"] and box["rests_on"]["relation"] == "on"
    assert abs(box["rests_on"]["gap"]) < 0.01
    # and not the other way round: the thin mat did read as standing "in" the box it carries (a user test)
    assert mat["stands_on"] is None and box["carries"] == []
    box_e = next(e for e in entities if e.kind == "object")
    mat_e = next(e for e in entities if e.kind == "support")
    # placement asks the same question one entity at a time and gets the same answer
    assert entity_contact(layout, entities, mat_e).surface is None
    assert entity_contact(layout, entities, box_e).surface is mat_e
    p = place(layout, entities, box_e, "at_edge", mat_e, direction="front")
    assert p.checks["ok"] and p.route.clear and p.surface == mat["name"]
    # The mat is rounded: its front edge depends on y. The box slides +x until a corner meets it.
    mat_pts = scene.cloud.means[y > 0.45].astype(np.float64)
    solid = p.pose.apply(Body.of(layout, box_e.mask).points)
    bands = np.round(mat_pts[:, 1] / 0.01).astype(int)
    edge = {b: np.percentile(mat_pts[bands == b, 0], 99.5) for b in np.unique(bands)}
    beyond = solid[:, 0] - np.array([edge[b] for b in np.round(solid[:, 1] / 0.01).astype(int)])
    cell = layout.grid.cell
    assert beyond.max() <= 3 * cell  # not hanging off the mat
    assert beyond.max() >= -3 * cell  # but at its edge
