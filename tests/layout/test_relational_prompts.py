"""Issue 12's relational prompts on the built-in scene with its labels stripped, driven through MCP.

"put the vase under the table", "move the ball next to the mug", "the bulldozer drives to the
other end of the table and stops at the edge": a model's session (find_objects, name by position,
place_object, the field code it would write, propose_phases with the suggested constraints,
set_field) must end where the scene generator's own geometry says it should: under the top and
on the floor clear of the legs, on the table beside the mug, at the table's far edge; nothing
inside anything else. The checks apply the returned pose to the generator's labelled Gaussians.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcp import Client
from scipy.spatial import cKDTree

from pvfx_mcp.scene.default_scene import LABEL_NAMES
from tests.layout.conftest import call, load_and_name

LABEL = {v: k for k, v in LABEL_NAMES.items()}


def apply_pose(pose: dict, xyz: np.ndarray) -> np.ndarray:
    """What the result's formula says: placed = rotation @ (xyz - pivot) + pivot + translation."""
    rot, pivot, move = (np.asarray(pose[k], np.float64) for k in ("rotation", "pivot", "translation"))
    return (np.asarray(xyz, np.float64) - pivot) @ rot.T + pivot + move


def truth_points(tabletop, *names) -> np.ndarray:
    return tabletop.cloud.means[np.isin(tabletop.labels, [LABEL[n] for n in names])].astype(np.float64)


def assert_inside_nothing(placed: np.ndarray, geometry, moved: tuple[str, ...]):
    for name, box in geometry.objects.items():
        if name not in moved:
            assert not box.contains(placed).any(), f"inside the {name}"
    for i, leg in enumerate(geometry.legs):
        assert not leg.contains(placed).any(), f"inside leg {i}"
    assert not geometry.table_top.contains(placed, margin=-0.003).any(), "inside the table top"


def path_code(waypoints: list[dict], duration: float, turn_until: float = 0.0) -> str:
    """What a model writes from the route: the bottom centre through the waypoints, timed by length
    (after an optional turn in place), every point turned about the pivot by the waypoint yaw."""
    pts = np.array([w["pivot"] for w in waypoints])
    yaws = [w["yaw_deg"] for w in waypoints]
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    times = [0.0]
    for length in seg:
        times.append(times[-1] + length)
    span = duration - turn_until
    times = [0.0] + [turn_until + span * t / times[-1] for t in times[1:]]
    if turn_until and seg[0] == 0:
        times[1] = turn_until  # the first step is the turn, in place
    fmt = lambda v: "[" + ", ".join(f"{float(x):.5f}" for x in v) + "]"  # noqa: E731
    return f"""\
def centers(t, xyz, ctx):
    ts = {fmt(times)}
    px = {fmt(pts[:, 0])}
    py = {fmt(pts[:, 1])}
    pz = {fmt(pts[:, 2])}
    yaw = {fmt(yaws)}
    pivot = np.array([px[0], py[0], pz[0]])
    a = np.radians(np.interp(t, ts, yaw))
    d = xyz - pivot
    out = xyz.copy()
    out[:, 0] = np.interp(t, ts, px) + np.cos(a) * d[:, 0] - np.sin(a) * d[:, 1]
    out[:, 1] = np.interp(t, ts, py) + np.sin(a) * d[:, 0] + np.cos(a) * d[:, 1]
    out[:, 2] = np.interp(t, ts, pz) + d[:, 2]
    return out
"""


async def plan_and_set(client, sid: str, selection: str, description: str, phases: list[dict],
                       constraints: list[dict], code: str, duration: float = 4.0) -> dict:
    plan = await call(client, "propose_phases", {"scene_id": sid, "selection_id": selection, "duration": duration,
                                                 "description": description, "phases": phases,
                                                 "constraints": constraints})
    out = await call(client, "set_field", {"animation_id": plan["animation_id"], "code": code})
    out["animation_id"] = plan["animation_id"]
    return out


def passed(result: dict) -> dict[str, bool]:
    return {c["kind"]: c["passed"] for c in result["checks"]["constraints"]}


@pytest.mark.anyio
async def test_put_the_vase_under_the_table(make_layout_server, stripped_tabletop_ply, tabletop, geometry):
    async with Client(make_layout_server()) as c:
        sid = await load_and_name(c, stripped_tabletop_ply, via_find_objects=True)
        layout = (await call(c, "describe_scene", {"scene_id": sid, "layout": True}))["layout"]
        vase = next(o for o in layout["objects"] if o["name"] == "vase")
        assert vase["rests_on"]["name"] == "table"
        (under,) = [f for f in layout["free_space"] if f["under"] == "table"]
        assert under["above"] == "floor" and len(under["blocked_by_legs"]) == 4

        r = await c.call_tool("place_object", {"scene_id": sid, "object": "vase", "relation": "under",
                                               "target": "table"})
        assert not r.is_error, r.content[0].text
        assert any(b.type == "image" for b in r.content), "a preview comes with the pose"
        p = json.loads(r.content[0].text)
        await vase_checks_and_animation(c, sid, p, tabletop, geometry)


async def vase_checks_and_animation(c, sid, p, tabletop, geometry):
    assert p["rests_on"] == "floor" and p["checks"]["ok"] and p["route"]["kind"] == "lift, move, lower"
    assert p["route"]["clear"], p["route"]

    # Against the generator: the vase and its plant end under the top, on the floor, off the legs.
    placed = apply_pose(p["pose"], truth_points(tabletop, "vase", "plant"))
    top = geometry.table_top
    assert (placed[:, 0] >= top.min[0]).all() and (placed[:, 0] <= top.max[0]).all()
    assert (placed[:, 1] >= top.min[1]).all() and (placed[:, 1] <= top.max[1]).all()
    assert placed[:, 2].min() == pytest.approx(geometry.floor_z, abs=0.006)  # resting on the floor
    assert placed[:, 2].max() < min(a.min[2] for a in geometry.aprons)  # below the aprons and the top
    lo, hi = placed.min(axis=0), placed.max(axis=0)
    for leg in geometry.legs:  # its whole footprint box is clear of every leg
        assert not (lo[0] < leg.max[0] and leg.min[0] < hi[0] and lo[1] < leg.max[1] and leg.min[1] < hi[1])
    assert_inside_nothing(placed, geometry, moved=("vase", "plant"))

    # The model's field code follows the route; the suggested constraints pass in the diagnostics.
    way = np.array([w["pivot"] for w in p["route"]["waypoints"]])
    down = next(i for i in range(1, len(way)) if abs(way[i, 2] - way[-1, 2]) < 1e-3)  # where it reaches the floor
    assert way[:down, 2].max() > geometry.table_top.max[2]  # carried over the top, not through it
    code = path_code(p["route"]["waypoints"], 4.0)
    lengths = np.linalg.norm(np.diff(way, axis=0), axis=1)
    lands_at = 4.0 * lengths[:down].sum() / lengths.sum()
    constraints = [dict(c) for c in p["constraints"]]
    for con in constraints:
        if con["kind"] == "stays_on":
            con["start"] = round(lands_at + 0.05, 3)  # on the floor once it has come down
    out = await plan_and_set(c, sid, "vase", "put the vase under the table",
                             [{"start": 0, "end": 4, "title": "lift it off, carry it over the edge, lower it, "
                               "slide it under", "centers": "along the route"}], constraints, code)
    assert passed(out) == {"ends_at": True, "stays_on": True, "no_overlap": True}, out["checks"]

    # The same end pose reached straight through the table top: no_overlap names the table.
    straight = f"""\
def centers(t, xyz, ctx):
    out = xyz.copy()
    s = ease_in_out(clamp01(t / ctx.duration))
    out[:, 0] += s * {p['pose']['translation'][0]}
    out[:, 1] += s * {p['pose']['translation'][1]}
    out[:, 2] += s * {p['pose']['translation'][2]}
    return out
"""
    bad = await call(c, "set_field", {"animation_id": out["animation_id"], "code": straight, "hypothesis": "B"})
    check = {x["kind"]: x for x in bad["checks"]["constraints"]}
    assert check["ends_at"]["passed"] and not check["no_overlap"]["passed"]
    assert "table" in check["no_overlap"]["message"]


@pytest.mark.anyio
async def test_move_the_ball_next_to_the_mug(make_layout_server, stripped_tabletop_ply, tabletop, geometry):
    async with Client(make_layout_server()) as c:
        sid = await load_and_name(c, stripped_tabletop_ply)
        p = await call(c, "place_object", {"scene_id": sid, "object": "ball", "relation": "beside",
                                           "target": "mug", "preview": False})
        assert p["rests_on"] == "table" and p["checks"]["ok"] and p["route"]["clear"]

        placed = apply_pose(p["pose"], truth_points(tabletop, "ball"))
        assert placed[:, 2].min() == pytest.approx(geometry.table_top.max[2], abs=0.006)  # on the table
        top = geometry.table_top
        assert (placed[:, :2] >= np.asarray(top.min[:2])).all() and (placed[:, :2] <= np.asarray(top.max[:2])).all()
        gaps = {n: float(cKDTree(truth_points(tabletop, n)).query(placed)[0].min())
                for n in ("mug", "vase", "plant", "bulldozer")}
        assert min(gaps, key=gaps.get) == "mug"  # next to the mug, nothing nearer
        assert 0.005 < gaps["mug"] <= 0.05, gaps
        assert_inside_nothing(placed, geometry, moved=("ball",))

        # It rolls there: the centre follows the route, the ball turns about the axis across the motion.
        move = np.asarray(p["pose"]["translation"])
        dist = float(np.linalg.norm(move[:2]))
        axis = np.array([-move[1], move[0], 0.0]) / dist
        code = f"""\
def centers(t, xyz, ctx):
    s = ease_in_out(clamp01(t / ctx.duration))
    c0 = ctx.center
    k = np.array([{axis[0]:.6f}, {axis[1]:.6f}, 0.0])
    a = s * {dist:.6f} / (0.5 * ctx.extent[2])
    v = xyz - c0
    kv = np.cross(np.broadcast_to(k, v.shape), v)
    kd = (v * k).sum(axis=1)
    rolled = v * np.cos(a) + kv * np.sin(a) + np.expand_dims(kd, 1) * k * (1.0 - np.cos(a))
    return c0 + rolled + s * np.array([{move[0]:.6f}, {move[1]:.6f}, {move[2]:.6f}])
"""
        out = await plan_and_set(c, sid, "ball", "move the ball next to the mug",
                                 [{"start": 0, "end": 4, "title": "roll to the mug", "centers": "roll along the table"}],
                                 p["constraints"], code)
        assert passed(out) == {"ends_at": True, "stays_on": True, "no_overlap": True}, out["checks"]

        # Floating across instead of rolling: stays_on says so.
        floaty = code.replace("return c0 + rolled", "return c0 + rolled + np.array([0.0, 0.0, 0.08]) * np.sin(np.pi * s)")
        bad = await call(c, "set_field", {"animation_id": out["animation_id"], "code": floaty, "hypothesis": "B"})
        check = {x["kind"]: x for x in bad["checks"]["constraints"]}
        assert not check["stays_on"]["passed"] and "floats" in check["stays_on"]["message"]
        assert check["ends_at"]["passed"]

        # The field code place_object hands out is a working start: it slides the ball there.
        hint = await call(c, "set_field", {"animation_id": out["animation_id"], "code": p["field_code"],
                                           "hypothesis": "C"})
        assert hint["checks"]["ok"], hint["checks"]


@pytest.mark.anyio
async def test_the_bulldozer_drives_to_the_other_end_and_stops_at_the_edge(make_layout_server, stripped_tabletop_ply,
                                                                            tabletop, geometry):
    async with Client(make_layout_server()) as c:
        sid = await load_and_name(c, stripped_tabletop_ply)
        # It stands at the -y end (its neighbours lie to its left), so the other end is +y: 'left'.
        p = await call(c, "place_object", {"scene_id": sid, "object": "bulldozer", "relation": "at_edge",
                                           "target": "table", "direction": "left", "preview": False})
        assert p["rests_on"] == "table" and p["checks"]["ok"]
        assert p["pose"]["yaw_deg"] == pytest.approx(90.0)  # it turns to face the way it drives

        dozer = truth_points(tabletop, "bulldozer")
        placed = apply_pose(p["pose"], dozer)
        top = geometry.table_top
        assert placed[:, 2].min() == pytest.approx(top.max[2], abs=0.006)
        assert (placed[:, :2] >= np.asarray(top.min[:2])).all() and (placed[:, :2] <= np.asarray(top.max[:2])).all()
        assert top.max[1] - 0.03 <= placed[:, 1].max() <= top.max[1]  # stopped at the far edge, not over it
        blade = dozer[:, 0] > geometry.objects["bulldozer"].max[0] - 0.015
        assert placed[blade, 1].mean() > placed[:, 1].mean() + 0.05  # blade first: it faces +y
        assert_inside_nothing(placed, geometry, moved=("bulldozer",))
        # The way there is blocked (the mug, the ball and the vase stand across the table): it says so.
        assert not p["route"]["clear"] and {"vase"} <= set(p["route"]["blocked_by"])
        assert p["furthest_reachable"]["short_of_the_edge_by"] > 0.1

        code = path_code(p["route"]["waypoints"], 4.0, turn_until=1.0)
        constraints = [{**con, "start": 4.0} if con["kind"] == "no_overlap" else con for con in p["constraints"]]
        phases = [{"start": 0, "end": 1, "title": "turn left", "centers": "turn 90 degrees in place"},
                  {"start": 1, "end": 4, "title": "drive to the far end", "centers": "drive, stop at the edge"}]
        out = await plan_and_set(c, sid, "bulldozer", "the bulldozer drives to the other end of the table and "
                                 "stops at the edge", phases, constraints, code)
        assert passed(out) == {"ends_at": True, "stays_on": True, "no_overlap": True}, out["checks"]

        # Checked over the whole drive, no_overlap catches what the straight drive runs through.
        whole = [{**con, "start": None} for con in constraints]
        await call(c, "propose_phases", {"animation_id": out["animation_id"], "description": "drive",
                                         "phases": phases, "constraints": whole})
        again = await call(c, "set_field", {"animation_id": out["animation_id"], "code": code})
        check = {x["kind"]: x for x in again["checks"]["constraints"]}
        assert check["stays_on"]["passed"] and not check["no_overlap"]["passed"]
        assert any(n in check["no_overlap"]["message"] for n in ("vase", "mug")), check["no_overlap"]["message"]
