"""Layout: median seconds of the layout build, the facts and each placement on the built-in scene (prints; not a test).

    python benchmarks/bench_layout.py [--repeat 5]
    python benchmarks/bench_layout.py --prompts    # issue 12's three prompts through MCP, measured

``--prompts`` writes the built-in scene without its labels to a temporary PLY, names its parts from
describe_scene(layout=true) by position (as tests/layout does), asks place_object for each prompt and
prints where the object ends against the generator's geometry, then the constraint checks of the
suggested constraints on the handed-out field code, and each call's seconds.

The layout build includes find_candidates (its reference, timed in the same run,
is the ratio column's denominator: the layout's own share is what is left). The
placements are the issue's three prompts plus the other relations. The machine
is shared: compare ratios within a run, not absolute numbers.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from pvfx_mcp.layout import NamedSelection, build_entities, build_layout, layout_facts, place, resolve_entity
from pvfx_mcp.scene import load_default_scene
from pvfx_mcp.scene.default_scene import BALL_AT, BULLDOZER_AT, MUG_AT, VASE_AT
from pvfx_mcp.selection.candidates import find_candidates


def median_s(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def named(layout):
    def near(xy, above=None, skip=()):
        pool = [c for c in layout.candidates.candidates if c.id not in skip and (above is None or c.center[2] > above)]
        return min(pool, key=lambda c: np.hypot(c.center[0] - xy[0], c.center[1] - xy[1]))

    sups = sorted(layout.candidates.supports, key=lambda s: s.height)
    vase = near(VASE_AT)
    plant = near(VASE_AT, above=0.95, skip=(vase.id,))
    return build_entities(layout, [
        NamedSelection("floor", "s1", sups[0].mask), NamedSelection("table", "s2", sups[-1].mask),
        NamedSelection("vase", "s3", vase.mask | plant.mask),
        NamedSelection("bulldozer", "s4", near(BULLDOZER_AT).mask, (1.0, 0.0, 0.0)),
        NamedSelection("ball", "s5", near(BALL_AT).mask), NamedSelection("mug", "s6", near(MUG_AT).mask)])


def prompts() -> None:
    import asyncio
    import json
    import tempfile
    from pathlib import Path

    from mcp import Client

    from pvfx_mcp.scene import save_ply
    from pvfx_mcp.scene.default_scene import LABEL_NAMES, tabletop_geometry
    from pvfx_mcp.server import build_server
    from pvfx_mcp.studio import Studio
    from pvfx_mcp.workspace import AllowedRoots, Workspace

    tmp = Path(tempfile.mkdtemp())
    scene = load_default_scene()
    labels, cloud = scene.labels, scene.cloud.copy()
    cloud.extra.pop("label", None)
    save_ply(cloud, tmp / "tabletop_nolabels.ply")
    geo = tabletop_geometry()
    label = {v: k for k, v in LABEL_NAMES.items()}

    def truth(*names):
        return scene.cloud.means[np.isin(labels, [label[n] for n in names])].astype(np.float64)

    def placed(pose, pts):
        rot, pivot, move = (np.asarray(pose[k]) for k in ("rotation", "pivot", "translation"))
        return (pts - pivot) @ rot.T + pivot + move

    def factory():
        ws = Workspace(tmp / "ws")
        return Studio(ws, policy=AllowedRoots.of([tmp, ws.root]))

    async def call(c, tool, args):
        t = time.perf_counter()
        r = await c.call_tool(tool, args)
        assert not r.is_error, r.content[0].text
        return json.loads(r.content[0].text), time.perf_counter() - t

    async def run():
        async with Client(build_server(factory)) as c:
            sid = (await call(c, "load_scene", {"path": str(tmp / "tabletop_nolabels.ply")}))[0]["scene_id"]
            lay, dt = await call(c, "describe_scene", {"scene_id": sid, "layout": True})
            print(f"describe_scene(layout=true) on the label-less scene: {dt:.2f} s")
            sups = sorted(lay["layout"]["supports"], key=lambda x: x["height"])
            cands = {int(o["parts"][0].split()[1]): (np.add(o["bbox_min"], o["bbox_max"])) / 2
                     for o in lay["layout"]["objects"]}

            def near(xy, above=None, skip=()):
                return min((k for k, c in cands.items() if k not in skip and (above is None or c[2] > above)),
                           key=lambda k: np.hypot(*(cands[k][:2] - xy)))

            vase = near(VASE_AT)
            names = [{"support": int(sups[0]["part"].split()[1]), "name": "floor"},
                     {"support": int(sups[-1]["part"].split()[1]), "name": "table"},
                     {"candidate": near(VASE_AT, 0.95, (vase,)), "name": "plant"},
                     {"candidate": vase, "op": "union", "base": "plant", "name": "vase"},
                     {"candidate": near(BULLDOZER_AT), "name": "bulldozer", "forward": [1, 0, 0]},
                     {"candidate": near(BALL_AT), "name": "ball"}, {"candidate": near(MUG_AT), "name": "mug"}]
            for n in names:
                await call(c, "select_gaussians", {"scene_id": sid, "preview": False, **n})
            top, legs = geo.table_top, geo.legs
            for obj, rel, tgt, direction, moved in (("vase", "under", "table", None, ("vase", "plant")),
                                                    ("ball", "beside", "mug", None, ("ball",)),
                                                    ("bulldozer", "at_edge", "table", "left", ("bulldozer",))):
                args = {"scene_id": sid, "object": obj, "relation": rel, "target": tgt, "preview": False}
                if direction:
                    args["direction"] = direction
                p, dt = await call(c, "place_object", args)
                pts = placed(p["pose"], truth(*moved))
                lo, hi = pts.min(axis=0), pts.max(axis=0)
                print(f"\n{obj} {rel} {tgt} ({dt:.2f} s): rests on {p['rests_on']}, route {p['route']['kind']}, "
                      f"clear {p['route']['clear']} {p['route']['blocked_by'] or ''}")
                print(f"  generator's points at the pose: bbox {np.round(lo, 3).tolist()} .. {np.round(hi, 3).tolist()}")
                others = [n for n in geo.objects if n not in moved]
                inside = sum(int(geo.objects[n].contains(pts).sum()) for n in others)
                in_legs = sum(int(leg.contains(pts).sum()) for leg in legs)
                print(f"  points inside other objects' boxes {inside}, inside legs {in_legs}, inside the top "
                      f"{int(top.contains(pts, margin=-0.003).sum())}")
                if obj == "vase":
                    leg_gap = min(np.hypot(max(leg.min[0] - hi[0], lo[0] - leg.max[0], 0.0),
                                           max(leg.min[1] - hi[1], lo[1] - leg.max[1], 0.0)) for leg in legs)
                    print(f"  lowest z {lo[2]:.4f} (floor 0), highest z {hi[2]:.4f} (aprons from "
                          f"{min(a.min[2] for a in geo.aprons):.2f}), within the top's xy "
                          f"{bool((lo[:2] >= top.min[:2]).all() and (hi[:2] <= top.max[:2]).all())}, "
                          f"footprint box to the nearest leg {leg_gap:.4f}")
                elif obj == "ball":
                    from scipy.spatial import cKDTree
                    gap = float(cKDTree(truth("mug")).query(pts)[0].min())
                    print(f"  lowest z {lo[2]:.4f} (table top {top.max[2]}), gap to the mug {gap:.4f}")
                else:
                    print(f"  lowest z {lo[2]:.4f} (table top {top.max[2]}), largest y {hi[1]:.4f} (edge {top.max[1]}), "
                          f"yaw {p['pose']['yaw_deg']}, furthest reachable short by "
                          f"{p.get('furthest_reachable', {}).get('short_of_the_edge_by')}")
                ends = [con for con in p["constraints"] if con["kind"] == "ends_at"]
                checks = ends + [{"kind": "stays_on", "support": p["rests_on"], "start": 4.0},
                                 {"kind": "no_overlap", "start": 4.0}, {"kind": "no_overlap"}]
                plan, _ = await call(c, "propose_phases", {"scene_id": sid, "selection_id": obj, "description": rel,
                                                           "duration": 4.0, "constraints": checks,
                                                           "phases": [{"start": 0, "end": 4, "title": rel}]})
                out, dt = await call(c, "set_field", {"animation_id": plan["animation_id"], "code": p["field_code"]})
                for con, when in zip(out["checks"]["constraints"], ("at the end", "at the end", "at the end",
                                                                     "whole clip")):
                    print(f"  {con['kind']:10s} ({when}) {'pass' if con['passed'] else 'FAIL'}: {con['message']}")
                print(f"  set_field with the handed-out field code: {dt:.2f} s")

    asyncio.run(run())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--prompts", action="store_true", help="issue 12's prompts through MCP, measured")
    args = ap.parse_args()
    if args.prompts:
        prompts()
        return
    cloud = load_default_scene().cloud
    ref = median_s(lambda: find_candidates(cloud), args.repeat)
    build = median_s(lambda: build_layout(cloud), args.repeat)
    layout = build_layout(cloud)
    entities = named(layout)
    rows = [("find_candidates (reference)", ref), ("build_layout (incl. find_candidates)", build),
            ("layout_facts", median_s(lambda: layout_facts(layout, entities), args.repeat))]
    cases = [("vase", "under", "table", None), ("ball", "beside", "mug", None),
             ("bulldozer", "at_edge", "table", "left"), ("ball", "in_front_of", "mug", None),
             ("ball", "on", "floor", None), ("mug", "left_of", "bulldozer", None)]
    for obj, rel, tgt, direction in cases:
        o, t = resolve_entity(entities, obj), resolve_entity(entities, tgt)
        rows.append((f"place {obj} {rel} {tgt}",
                     median_s(lambda: place(layout, entities, o, rel, t, direction=direction), args.repeat)))
    print(f"built-in tabletop, {cloud.n} Gaussians, grid {layout.grid.shape} of {layout.grid.cell:.4f}; "
          f"median of {args.repeat}")
    print(f"{'step':44s} {'median s':>9s} {'/ find_candidates':>18s}")
    for name, s in rows:
        print(f"{name:44s} {s:9.3f} {s / ref:18.2f}")


if __name__ == "__main__":
    main()
