"""Layout facts on the built-in scene against its generator's geometry (no labels used)."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.layout import layout_facts


@pytest.fixture(scope="module")
def facts(tabletop_layout, named_entities):
    return layout_facts(tabletop_layout, named_entities)


def _overlap_xy(a_min, a_max, b_min, b_max) -> bool:
    return all(a_min[i] < b_max[i] and b_min[i] < a_max[i] for i in range(2))


def test_supports_heights_extents_and_legs(facts, geometry, tabletop_layout):
    cell = tabletop_layout.grid.cell
    sup = {s["name"]: s for s in facts["supports"]}
    assert sup["floor"]["height"] == pytest.approx(geometry.floor_z, abs=0.003)
    table = sup["table"]
    assert table["height"] == pytest.approx(geometry.table_top.max[2], abs=0.004)
    assert table["underside"] == pytest.approx(geometry.table_top.min[2], abs=0.006)
    assert table["stands_on"]["name"] == "floor"
    for i in range(2):  # the top's extent, to the grid's resolution
        assert table["top_min"][i] == pytest.approx(geometry.table_top.min[i], abs=1.5 * cell)
        assert table["top_max"][i] == pytest.approx(geometry.table_top.max[i], abs=1.5 * cell)
    legs = [h for h in table["hanging"] if h["kind"] == "leg"]
    aprons = [h for h in table["hanging"] if h["kind"] == "apron"]
    assert len(legs) == 4 and len(aprons) == 4
    for true_leg in geometry.legs:
        found = [g for g in legs if _overlap_xy(g["xy_min"], g["xy_max"], true_leg.min, true_leg.max)]
        assert len(found) == 1
        centre = (np.add(found[0]["xy_min"], found[0]["xy_max"])) / 2
        assert np.hypot(*(centre - (np.add(true_leg.min[:2], true_leg.max[:2]) / 2))) < 1.5 * cell
        assert found[0]["z"][0] < 0.01  # it reaches the floor
    for a in aprons:
        assert a["z"][0] == pytest.approx(geometry.aprons[0].min[2], abs=0.005)


def test_free_space_under_the_table(facts, geometry):
    (free,) = [f for f in facts["free_space"] if f["under"] == "table"]
    assert free["above"] == "floor"
    assert free["height"] == pytest.approx(geometry.under_table.max[2], abs=0.006)
    assert len(free["blocked_by_legs"]) == 4
    assert {round(a["clear_height"], 2) for a in free["lowered_by"]} == {0.65}
    assert free["objects_in_it"] == []
    boxes = {round(b["height"], 2): b for b in free["clear_boxes"]}
    assert set(boxes) == {0.71, 0.65}
    for b in boxes.values():  # clear boxes stay under the top and off every leg
        assert b["min"][0] >= geometry.table_top.min[0] - 0.01 and b["max"][1] <= geometry.table_top.max[1] + 0.01
        for leg in geometry.legs:
            assert not _overlap_xy(b["min"], b["max"], leg.min, leg.max)
    full = boxes[0.71]  # at full height it must also stay inside the aprons
    for apron in geometry.aprons:
        assert not _overlap_xy(full["min"], full["max"], apron.min, apron.max)
    low = boxes[0.65]
    assert low["max"][0] - low["min"][0] > 0.7  # under the aprons it spans the top's whole depth


def test_objects_rest_on_what_they_stand_on_with_neighbours(facts, geometry):
    obj = {o["name"]: o for o in facts["objects"]}
    assert set(obj) == {"bulldozer", "vase", "ball", "mug"}
    for name, o in obj.items():
        assert o["rests_on"]["name"] == "table" and o["rests_on"]["relation"] == "on", name
        assert abs(o["rests_on"]["gap"]) < 0.005
        truth = geometry.objects[name]
        assert o["bbox_min"][2] == pytest.approx(truth.min[2], abs=0.003)
    nb = {n["name"]: n for n in obj["ball"]["neighbours"]}
    # The ball stands in front of (+x from) the mug, to the right (-y) of the vase.
    assert nb["mug"]["direction"] == "back" and nb["vase"]["direction"] in ("left", "back-left")
    gap = nb["mug"]["gap"]
    truth_gap = geometry.objects["ball"].min[0] - geometry.objects["mug"].max[0]
    assert gap == pytest.approx(truth_gap, abs=0.01)
    # The bulldozer has a forward (+x): relative directions agree with canonical ones.
    assert all(n["direction"] == n["direction_from_its_forward"] for n in obj["bulldozer"]["neighbours"])


def test_a_plant_in_a_vase_sits_in_it(tabletop_layout):
    from pvfx_mcp.layout import build_entities
    from pvfx_mcp.layout.contacts import resting_on

    entities = build_entities(tabletop_layout, [])  # nothing named: parts keep their keys
    plant = max((e for e in entities if e.kind == "object"), key=lambda e: tabletop_layout.means[e.mask, 2].min())
    c = resting_on(tabletop_layout, entities, plant.mask)
    assert c.relation == "in" and c.surface.kind == "object"
    assert c.surface.name.startswith("candidate ")
    facts = layout_facts(tabletop_layout, entities)
    vase = next(o for o in facts["objects"] if o["name"] == c.surface.name)
    assert vase["carries"] == [plant.name]
