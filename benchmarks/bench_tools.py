"""Wall time of each MCP tool call at default sizes on a real capture (target: well inside 30 s).

    python benchmarks/bench_tools.py [--scene ../shared/data/scenes/plant.ply] [--repeats 3]

Drives the real server through the SDK's in-memory client, as a model would.
Prints the median seconds per tool and the result size (clients cap results at ~1 MB).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import anyio
from mcp import Client

from pvfx_mcp.server import build_server
from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace

ROOT = Path(__file__).resolve().parents[1]
FIELD = """
def centers(t, xyz, ctx):
    a = 2.0 * np.pi * ease_in_out(t / ctx.duration)
    d = xyz - ctx.center
    out = xyz.copy()
    out[:, 0] = ctx.center[0] + np.cos(a) * d[:, 0] - np.sin(a) * d[:, 1]
    out[:, 1] = ctx.center[1] + np.sin(a) * d[:, 0] + np.cos(a) * d[:, 1]
    return out

def colors(t, rgb, ctx):
    return lerp(rgb, [1.0, 0.8, 0.2], smoothstep(0.0, ctx.duration, t))
"""


def size_of(result) -> int:
    return sum(len(b.data) if b.type == "image" else len(b.text) for b in result.content)


async def run(scene: Path, repeats: int) -> dict[str, list[tuple[float, int]]]:
    ws = Path(tempfile.mkdtemp()) / "ws"
    server = build_server(lambda: Studio(Workspace(ws), policy=AllowedRoots.of([scene.parent, ws])))
    times: dict[str, list[tuple[float, int]]] = {}

    async def call(c, name, args):
        t0 = time.perf_counter()
        r = await c.call_tool(name, args)
        dt = time.perf_counter() - t0
        if r.is_error:
            raise RuntimeError(f"{name}: {r.content[0].text}")
        times.setdefault(name, []).append((dt, size_of(r)))
        return json.loads(r.content[0].text)

    async with Client(server) as c:
        for _ in range(repeats):
            scene_id = (await call(c, "load_scene", {"path": str(scene)}))["scene_id"]
            await call(c, "find_objects", {"scene_id": scene_id})
            sel = (await call(c, "select_gaussians", {"scene_id": scene_id, "all": True}))["selection_id"]
            anim = (await call(c, "propose_phases", {"scene_id": scene_id, "selection_id": sel,
                                                      "description": "spin and turn gold",
                                                      "phases": [{"start": 0, "end": 4, "title": "spin"}]}))
            anim = anim["animation_id"]
            await call(c, "set_field", {"animation_id": anim, "code": FIELD, "hypothesis": "A"})
            await call(c, "set_field", {"animation_id": anim, "code": FIELD.replace("0.8", "0.3"),
                                        "hypothesis": "B"})
            await call(c, "render_snapshots", {"animation_id": anim})
            await call(c, "render_snapshots", {"animation_id": anim, "views": ["front", "left", "top"]})
            await call(c, "score", {"animation_id": anim, "hypothesis": "A", "score": 70})
            await call(c, "refine", {"animation_id": anim})
    return times


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", type=Path, default=ROOT.parent / "shared" / "data" / "scenes" / "plant.ply")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    times = anyio.run(run, args.scene.resolve(), args.repeats)
    print(f"scene: {args.scene.name}, repeats: {args.repeats}")
    print(f"{'tool':<20} {'median s':>9} {'max s':>7} {'result KB':>10}")
    for name, rows in times.items():
        secs = [t for t, _ in rows]
        print(f"{name:<20} {statistics.median(secs):9.2f} {max(secs):7.2f} {max(b for _, b in rows) / 1024:10.0f}")


if __name__ == "__main__":
    main()
