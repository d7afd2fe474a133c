"""Scenes for the layout tests: the built-in tabletop (its generator's geometry is the ground truth),
as a layout and as a PLY without its labels (what a capture gives)."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.layout import NamedSelection, build_entities, build_layout
from pvfx_mcp.scene import load_default_scene, save_ply
from pvfx_mcp.scene.default_scene import BALL_AT, BULLDOZER_AT, MUG_AT, VASE_AT, tabletop_geometry

# Where the generator put each object (x, y), for naming candidates as a model would: by position.
OBJECT_XY = {"vase": VASE_AT, "bulldozer": BULLDOZER_AT, "ball": BALL_AT, "mug": MUG_AT}


@pytest.fixture(scope="session")
def geometry():
    return tabletop_geometry()


@pytest.fixture(scope="session")
def tabletop():
    return load_default_scene()


@pytest.fixture(scope="session")
def tabletop_layout(tabletop):
    return build_layout(tabletop.cloud)


def nearest_candidate(candidates, xy, above: float | None = None):
    """The candidate whose centre is nearest to xy (optionally only those centred above a height)."""
    pool = [c for c in candidates if above is None or c["center"][2] > above]
    return min(pool, key=lambda c: np.hypot(c["center"][0] - xy[0], c["center"][1] - xy[1]))


@pytest.fixture(scope="session")
def named_entities(tabletop_layout):
    """The tabletop's parts named by position and height, as a model would after find_objects."""
    layout = tabletop_layout
    cands = [c.as_dict() | {"mask": c.mask} for c in layout.candidates.candidates]
    sups = sorted(layout.candidates.supports, key=lambda s: s.height)
    named = [NamedSelection("floor", "sel_floor", sups[0].mask), NamedSelection("table", "sel_table", sups[1].mask)]
    vase = nearest_candidate(cands, VASE_AT)
    plant = nearest_candidate([c for c in cands if c["id"] != vase["id"]], VASE_AT, above=0.95)
    named.append(NamedSelection("vase", "sel_vase", vase["mask"] | plant["mask"]))
    named.append(NamedSelection("bulldozer", "sel_bulldozer", nearest_candidate(cands, BULLDOZER_AT)["mask"],
                                (1.0, 0.0, 0.0)))
    for name in ("ball", "mug"):
        named.append(NamedSelection(name, f"sel_{name}", nearest_candidate(cands, OBJECT_XY[name])["mask"]))
    return build_entities(layout, named)


@pytest.fixture(scope="session")
def stripped_tabletop_ply(tmp_path_factory):
    """The built-in scene written as a plain 3DGS PLY: no label property, nothing but Gaussians."""
    cloud = load_default_scene().cloud
    cloud.extra.pop("label", None)
    path = tmp_path_factory.mktemp("captures") / "tabletop_nolabels.ply"
    save_ply(cloud, path)
    return path


@pytest.fixture
def anyio_backend():
    return "asyncio"


@pytest.fixture
def make_layout_server(tmp_path, stripped_tabletop_ply):
    """``make()`` -> a server over one workspace (the same one each call: a restart) that may read the PLY."""
    from pvfx_mcp.server import build_server
    from pvfx_mcp.studio import Studio
    from pvfx_mcp.workspace import AllowedRoots, Workspace

    ws_dir = tmp_path / "workspace"

    def make():
        def factory():
            ws = Workspace(ws_dir)
            return Studio(ws, policy=AllowedRoots.of([stripped_tabletop_ply.parent, ws.root]))

        return build_server(factory)

    return make


async def call(client, tool: str, args: dict) -> dict:
    """Call a tool and return its JSON; a tool error fails the test with the server's message."""
    import json

    r = await client.call_tool(tool, args)
    assert not r.is_error, f"{tool} failed: {r.content[0].text}"
    return json.loads(r.content[0].text)


async def load_and_name(client, ply_path, via_find_objects: bool = False) -> str:
    """Load the label-less tabletop and name its parts as a model would from the numbered candidates and
    supports (find_objects' marks, or describe_scene(layout=true)'s parts): the lowest support is the
    floor, the highest the table; objects by where they stand (the plant, the candidate above the vase,
    goes with the vase); the bulldozer's blade points +x."""
    scene = (await call(client, "load_scene", {"path": str(ply_path)}))
    assert scene["up_axis_in_file"] == "+z" and "labels" not in scene
    sid = scene["scene_id"]
    if via_find_objects:
        found = await call(client, "find_objects", {"scene_id": sid, "size": 128})
        sups, cands = found["supports"], found["candidates"]
    else:
        layout = (await call(client, "describe_scene", {"scene_id": sid, "layout": True}))["layout"]
        sups = [{"id": int(s["part"].split()[1]), "height": s["height"]} for s in layout["supports"]]
        cands = [{"id": int(o["parts"][0].split()[1]), "center": list((np.add(o["bbox_min"], o["bbox_max"])) / 2)}
                 for o in layout["objects"]]
    sups = sorted(sups, key=lambda s: s["height"])

    async def name(args):
        await call(client, "select_gaussians", {"scene_id": sid, "preview": False, **args})

    await name({"support": sups[0]["id"], "name": "floor"})
    await name({"support": sups[-1]["id"], "name": "table"})
    vase = nearest_candidate(cands, OBJECT_XY["vase"])
    plant = nearest_candidate([c for c in cands if c["id"] != vase["id"]], OBJECT_XY["vase"], above=0.95)
    await name({"candidate": plant["id"], "name": "plant"})
    await name({"candidate": vase["id"], "op": "union", "base": "plant", "name": "vase"})
    await name({"candidate": nearest_candidate(cands, OBJECT_XY["bulldozer"])["id"], "name": "bulldozer",
                "forward": [1.0, 0.0, 0.0]})
    for obj in ("ball", "mug"):
        await name({"candidate": nearest_candidate(cands, OBJECT_XY[obj])["id"], "name": obj})
    return sid
