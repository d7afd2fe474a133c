"""Names: the model names candidates and supports; every tool takes the name where it takes an id;
names persist with the scene (a restarted server knows them), and stay unambiguous."""

from __future__ import annotations

import pytest
from mcp import Client

from pvfx_mcp.errors import InvalidArgument, NotFoundError
from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace
from tests.layout.conftest import call, load_and_name

RISE = [{"start": 0.0, "end": 2.0, "title": "rise", "centers": "rise a little"}]
UP = "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 2] += 0.01 * t\n    return out\n"


@pytest.mark.anyio
async def test_every_tool_takes_names_and_they_persist(make_layout_server, stripped_tabletop_ply):
    async with Client(make_layout_server()) as c:
        tools = {t.name: t for t in (await c.list_tools()).tools}
        assert len(tools) <= 25 and tools["place_object"].output_schema is None  # an image tool, within the cap
        sid = await load_and_name(c, stripped_tabletop_ply)
        shot = await c.call_tool("render_snapshots", {"scene_id": sid, "selection_id": "mug", "views": ["top"],
                                                      "size": 96})
        assert not shot.is_error and any(b.type == "image" for b in shot.content)
        grown = await call(c, "refine_selection", {"selection_id": "Ball", "action": "grow", "distance": 0.002,
                                                   "name": "big ball"})  # a name, any case
        assert grown["count"] >= (await call(c, "select_gaussians", {"scene_id": sid, "all": True, "op": "intersect",
                                                                     "base": "ball", "preview": False}))["count"]
        plan = await call(c, "propose_phases", {"scene_id": sid, "selection_id": "mug", "description": "rise",
                                                "phases": RISE, "constraints": [
                                                    {"kind": "stays_on", "support": "table", "end": 0.0},
                                                    {"kind": "no_overlap", "others": ["ball", "vase"]}]})
        out = await call(c, "set_field", {"animation_id": plan["animation_id"], "code": UP})
        assert all(x["passed"] for x in out["checks"]["constraints"]), out["checks"]
        r = await c.call_tool("propose_phases", {"scene_id": sid, "selection_id": "mug", "description": "rise",
                                                 "phases": RISE, "constraints": [{"kind": "stays_on", "support": "tabel"}]})
        assert r.is_error and "'tabel'" in r.content[0].text and "table" in r.content[0].text
        r = await c.call_tool("refine_selection", {"selection_id": "teapot", "action": "drop_outliers"})
        assert r.is_error and "teapot" in r.content[0].text and "(ball)" in r.content[0].text
        by_key = await call(c, "place_object", {"scene_id": sid, "object": "ball", "relation": "on",
                                                "target": "support 1", "preview": False})
        assert by_key["rests_on"] == "floor"  # a part key finds the named support
        sels = (await call(c, "describe_scene", {"scene_id": sid}))["selections"]
        dozer = next(s for s in sels if s["name"] == "bulldozer")
        assert dozer["forward"] == [1.0, 0.0, 0.0]
        p = await call(c, "place_object", {"scene_id": sid, "object": dozer["selection_id"], "relation": "at_edge",
                                           "preview": False})
        assert "forward" in p["frame"] and p["pose"]["yaw_deg"] == 0  # its own forward, given by selection id

    async with Client(make_layout_server()) as c:  # a restart: names and forwards come back
        layout = (await call(c, "describe_scene", {"scene_id": sid, "layout": True}))["layout"]
        objects = {o["name"]: o for o in layout["objects"]}
        assert {"vase", "bulldozer", "ball", "mug"} <= set(objects)
        assert objects["bulldozer"]["forward"] == [1.0, 0.0, 0.0]
        assert objects["vase"]["carries"] == ["plant"] and objects["plant"]["rests_on"]["relation"] == "in"
        assert {s["name"] for s in layout["supports"]} == {"floor", "table"}
        left = await call(c, "place_object", {"scene_id": sid, "object": "ball", "relation": "left_of",
                                              "target": "bulldozer", "preview": False})
        assert left["frame"].startswith("the bulldozer's forward")
        assert (await call(c, "refine_selection", {"selection_id": "vase", "action": "largest_part"}))["count"] > 0


def test_a_name_on_two_scenes_needs_the_id(tmp_path):
    studio = Studio(Workspace(tmp_path / "ws"), policy=AllowedRoots.of([tmp_path]))
    try:
        a = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
        b = studio.load_scene("tabletop", overview=False, center=True)[0]["scene_id"]  # loaded another way: a second scene
        assert a != b
        first = studio.select(a, candidate=5, name="ball", preview=False)[0]["selection_id"]
        second = studio.select(b, candidate=5, name="ball", preview=False)[0]["selection_id"]
        with pytest.raises(InvalidArgument, match="used on scenes"):
            studio.refine_selection("ball", "drop_outliers")
        assert studio.selection_ref("ball", scene_id=a).id == first  # with its scene, a name is enough
        assert studio.selection_ref("ball", scene_id=b).id == second
        newer = studio.select(a, candidate=4, name="ball", preview=False)[0]["selection_id"]
        assert studio.selection_ref("ball", scene_id=a).id == newer  # the latest with a name wins
        with pytest.raises(NotFoundError, match="no selection id or name"):
            studio.selection_ref("teapot", scene_id=a)
    finally:
        studio.close()
