"""Placement without MCP: relations on the built-in scene and a container scene, and what is refused."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.layout import build_entities, build_layout, place, resolve_entity
from pvfx_mcp.layout.placement import normalise_relation
from pvfx_mcp.scene import procedural as pg


def _get(entities, name):
    return resolve_entity(entities, name)


def test_sides_are_canonical_or_the_targets_forward(tabletop_layout, named_entities, geometry):
    L, E = tabletop_layout, named_entities
    ball, mug, dozer = _get(E, "ball"), _get(E, "mug"), _get(E, "bulldozer")
    front = place(L, E, ball, "in_front_of", mug)
    assert front.frame.startswith("canonical")
    assert front.placed[:, 0].min() > geometry.objects["mug"].max[0]  # +x of the mug
    lo, hi = geometry.objects["mug"].min, geometry.objects["mug"].max
    assert lo[1] <= np.mean(front.placed[:, 1]) <= hi[1]  # centred on it, not diagonal
    left = place(L, E, ball, "left_of", dozer)  # the bulldozer faces +x: its left is +y
    assert "forward" in left.frame
    assert left.placed[:, 1].min() > geometry.objects["bulldozer"].max[1]
    canonical = place(L, E, ball, "behind", dozer, frame="canonical")
    assert canonical.placed[:, 0].max() < geometry.objects["bulldozer"].min[0]
    for p in (front, left, canonical):
        assert p.checks["ok"] and p.checks["rests_on"] == "table"


def test_on_and_at_edge_with_a_turn(tabletop_layout, named_entities, geometry):
    L, E = tabletop_layout, named_entities
    on = place(L, E, _get(E, "ball"), "on", _get(E, "floor"))
    assert on.surface == "floor" and on.placed[:, 2].min() == pytest.approx(geometry.floor_z, abs=0.005)
    assert on.route.kind == "lift, move, lower" and on.route.clear
    edge = place(L, E, _get(E, "bulldozer"), "at_edge", direction="forward")  # its forward is +x: no turn
    assert edge.pose.yaw_deg == 0 and edge.placed[:, 0].max() == pytest.approx(geometry.table_top.max[0], abs=0.03)
    assert edge.placed[:, 0].max() <= geometry.table_top.max[0] and edge.route.clear
    back = place(L, E, _get(E, "bulldozer"), "at_edge", direction="back")
    assert back.pose.yaw_deg == pytest.approx(180.0) or back.pose.yaw_deg == pytest.approx(-180.0)
    assert back.placed[:, 0].min() == pytest.approx(geometry.table_top.min[0], abs=0.03)


def test_refusals_say_what_to_do(tabletop_layout, named_entities):
    L, E = tabletop_layout, named_entities
    with pytest.raises(InvalidArgument, match="unknown relation"):
        normalise_relation("diagonally above")
    assert normalise_relation("next to") == "beside" and normalise_relation("In front of") == "in_front_of"
    with pytest.raises(InvalidArgument, match="needs a target"):
        place(L, E, _get(E, "ball"), "beside")
    with pytest.raises(InvalidArgument, match="'under' needs a support"):
        place(L, E, _get(E, "ball"), "under", _get(E, "mug"))
    with pytest.raises(InvalidArgument, match="not a container"):
        place(L, E, _get(E, "ball"), "inside", _get(E, "table"))
    with pytest.raises(InvalidArgument, match="does not fit inside the mug"):
        place(L, E, _get(E, "ball"), "inside", _get(E, "mug"))
    with pytest.raises(InvalidArgument, match="at_edge needs a direction"):
        place(L, E, _get(E, "ball"), "at_edge")
    with pytest.raises(InvalidArgument, match="support surface"):
        place(L, E, _get(E, "table"), "on", _get(E, "floor"))


@pytest.fixture(scope="module")
def cup_scene():
    """A floor, a cup (open, with a bottom), a pebble and a big ball: the cup holds only the pebble."""
    rng = np.random.default_rng(3)
    floor = pg.rectangle((0, 0, 0), (1, 0, 0), (0, 1, 0), 0.5, 0.5, 0.008, rng)
    wall = pg.revolution(lambda z: np.full_like(z, 0.06), 0.0, 0.12, 0.004, rng, center=(0.0, 0.0, 0.0))
    inner = pg.revolution(lambda z: np.full_like(z, 0.056), 0.008, 0.12, 0.004, rng, center=(0.0, 0.0, 0.0),
                          inward=True)
    bottom = pg.disc((0.0, 0.0, 0.008), 0.056, 0.004, rng)
    pebble = pg.sphere((0.25, 0.0, 0.02), 0.02, 0.003, rng)
    big = pg.sphere((-0.25, 0.1, 0.07), 0.07, 0.004, rng)
    parts = [(floor, (0.7, 0.7, 0.7)), (pg.concat([wall, inner, bottom]), (0.2, 0.3, 0.8)), (pebble, (0.9, 0.2, 0.1)),
             (big, (0.9, 0.8, 0.1))]
    clouds = [pg.gaussians_from_samples(s, np.tile(c, (len(s), 1)), rng) for s, c in parts]
    cloud = pg.merge_clouds(clouds)
    layout = build_layout(cloud)
    return layout, build_entities(layout, [])


def test_inside_a_container(cup_scene):
    layout, entities = cup_scene
    objects = sorted((e for e in entities if e.kind == "object"), key=lambda e: layout.means[e.mask, 0].mean())
    assert len(objects) == 3
    big, cup, pebble = objects
    p = place(layout, entities, pebble, "inside", cup)
    assert p.surface == cup.name and p.checks["ok"]
    r = np.hypot(p.placed[:, 0], p.placed[:, 1])
    assert r.max() < 0.056  # within the inner wall
    assert p.placed[:, 2].min() == pytest.approx(0.008, abs=0.006)  # on the cup's bottom, below its rim
    with pytest.raises(InvalidArgument, match="does not fit inside"):
        place(layout, entities, big, "inside", cup)


def test_already_there_stays_put(tabletop_layout, named_entities):
    L, E = tabletop_layout, named_entities
    p = place(L, E, _get(E, "mug"), "on", _get(E, "table"))
    assert np.allclose(p.pose.translation, 0.0) and "already" in p.notes[-1] and p.checks["ok"]
