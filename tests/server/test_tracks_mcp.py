"""Issue 12's measured case through MCP (the SDK's in-memory client): on the built-in scene the ball rolls
into the mug and the mug tips when the ball reaches it (its code reads the ball's track); it renders,
exports (MP4 + PLY frames), round-trips through a bundle, and each track's diagnostics are its own motion."""

from __future__ import annotations

import base64
import io
import time
from pathlib import Path

import numpy as np
import pytest
from mcp import Client
from PIL import Image
from plyfile import PlyData

from pvfx_mcp.scene import load_default_scene
from tests.server.common import error_text, result_json

# The ball rolls 0.3 (its 0.11 diameter: about 5.5 turns of 2 pi r... it rolls, not slides) towards -x
# and stops against the mug's side; facts from select_gaussians: ball centre x 0.2, mug's side x -0.16.
ROLL = """\
def centers(t, xyz, ctx):
    r = 0.5 * ctx.extent[2]
    d = 0.3 * ease_in_out(t / 2.0)
    a = d / r
    p = xyz - ctx.center
    out = xyz.copy()
    out[:, 0] = ctx.center[0] - d + np.cos(a) * p[:, 0] - np.sin(a) * p[:, 2]
    out[:, 2] = ctx.center[2] + np.sin(a) * p[:, 0] + np.cos(a) * p[:, 2]
    return out
"""

# The mug tips over its far bottom edge once the ball's centroid reaches it (read through ctx.track_*).
TIP_WHEN_HIT = """\
def centers(t, xyz, ctx):
    reach = 0.5 * ctx.extent[0] + 0.5 * ctx.track_size[0, 0] + 0.01
    t0 = track_reaches(ctx, 0, ctx.center, reach)
    a = 0.5 * np.pi * smoothstep(t0, t0 + 0.6, t)
    px = xyz[:, 0] - ctx.bbox_min[0]
    pz = xyz[:, 2] - ctx.bbox_min[2]
    out = xyz.copy()
    out[:, 0] = ctx.bbox_min[0] + np.cos(a) * px - np.sin(a) * pz
    out[:, 2] = ctx.bbox_min[2] + np.sin(a) * px + np.cos(a) * pz
    return out
"""

PHASES = [{"start": 0.0, "end": 2.0, "title": "the ball rolls into the mug", "centers": "rolls -x 0.3, eases"},
          {"start": 2.0, "end": 4.0, "title": "the mug tips over", "centers": "the mug rotates over its edge"}]


def images_of(result):
    return [Image.open(io.BytesIO(base64.b64decode(b.data))) for b in result.content if b.type == "image"]


async def wait_job(c, job_id: str) -> dict:
    for _ in range(1200):
        status = result_json(await c.call_tool("job_status", {"job_id": job_id}))
        if status["state"] in ("done", "failed", "cancelled"):
            assert status["state"] == "done", status
            return status
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} did not finish")


@pytest.mark.anyio
async def test_ball_rolls_into_the_mug_and_the_mug_tips(make_server, workspace_dir: Path):
    scene_ref = load_default_scene()
    ball_m, mug_m = scene_ref.labels == 5, scene_ref.labels == 6
    async with Client(make_server()) as c:
        scene = result_json(await c.call_tool("load_scene", {"path": "tabletop"}))["scene_id"]
        ids = {}
        for name in ("ball", "mug"):
            r = await c.call_tool("select_gaussians", {"scene_id": scene, "label": name, "name": name})
            ids[name] = result_json(r)["selection_id"]
        r = await c.call_tool("propose_phases", {"scene_id": scene, "selection_id": "ball", "track": "ball",
                                                 "description": "the ball rolls into the mug, which tips over",
                                                 "duration": 4.0, "phases": PHASES})
        anim = result_json(r)["animation_id"]
        # An overlapping track is refused with the count, and nothing changes.
        both = result_json(await c.call_tool("select_gaussians", {"scene_id": scene, "label": "mug", "op": "union",
                                                                  "base": "ball"}))["selection_id"]
        r = await c.call_tool("propose_phases", {"animation_id": anim, "description": "", "track": "mug",
                                                 "selection_id": both})
        assert "shares 4848" in error_text(r)
        r = await c.call_tool("propose_phases", {"animation_id": anim, "description": "", "track": "mug",
                                                 "selection_id": "mug", "reads": ["ball"]})
        assert result_json(r)["track"] == {"track": "mug", "kind": "selection", "selection_id": ids["mug"],
                                           "count": int(mug_m.sum()), "window": [0.0, 4.0], "reads": ["ball"]}
        r = await c.call_tool("set_field", {"animation_id": anim, "code": ROLL, "track": "ball"})
        assert not r.is_error, r.content[0].text
        r = await c.call_tool("set_field", {"animation_id": anim, "code": TIP_WHEN_HIT, "track": "mug"})
        assert not r.is_error, r.content[0].text
        assert result_json(r)["version"] == 2 and result_json(r)["track"] == "mug"
        assert result_json(r)["window"] == [0.0, 4.0]

        desc = result_json(await c.call_tool("describe_animation", {"animation_id": anim}))
        # The ball leaves its footprint, so the server adds the generated background track (issue 11).
        assert [t["track"] for t in desc["tracks"]] in (["ball", "mug"], ["ball", "mug", "background"])
        assert all(t["kind"] == "generated" for t in desc["tracks"][2:])

        # Each track's diagnostics are its own motion: the ball rolls in phase 1 and rests in phase 2 ...
        d = result_json(await c.call_tool("diagnose", {"animation_id": anim}))
        ball_d, mug_d = d["tracks"]["ball"]["diagnostics"], d["tracks"]["mug"]["diagnostics"]
        assert ball_d["track"] == "ball" and mug_d["track"] == "mug"
        b1, b2 = (p["centers"] for p in ball_d["phases"])
        assert b1["centroid_path_length"] > 0.25 and b2["centroid_path_length"] < 1e-3
        # ... the mug is still until the ball's centroid reaches it (about 1.7 s), then tips over its edge.
        m1, m2 = (p["centers"] for p in mug_d["phases"])
        assert m2["moved_from_rest_max"] > 0.05 and m2["centroid_path_length"] > 0.03
        t = np.asarray(mug_d["centroid_path"]["times"])
        path = np.asarray(mug_d["centroid_path"]["centroid"])
        ball_path = np.asarray(ball_d["centroid_path"]["centroid"])
        still = t <= 1.5
        assert np.abs(path[still] - path[0]).max() < 1e-4, path
        assert path[-1][0] < path[0][0] - 0.03 and t[-1] == 4.0
        assert ball_path[-1][0] < ball_path[0][0] - 0.28
        assert d["summary"].startswith("[ball] ") and "\n[mug] track 'mug' (0-4 s" in d["summary"]

        # The sheet: both objects move in the same frames.
        r = await c.call_tool("render_snapshots", {"animation_id": anim, "times": [0.0, 1.0, 2.0, 2.6, 4.0],
                                                   "views": ["front", "left"], "size": 192})
        assert not r.is_error, r.content[0].text
        (sheet,) = images_of(r)
        sheet.save(workspace_dir / "two_tracks_sheet.jpg")

        # Exports: MP4 and PLY frames (the scene's count, both objects moved), bundle round trip.
        mp4 = await wait_job(c, result_json(await c.call_tool(
            "export_animation", {"animation_id": anim, "format": "mp4", "fps": 6, "width": 256, "height": 256}))
            ["job_id"])
        assert Path(mp4["result"]["files"][0]).stat().st_size > 10_000
        ply = await wait_job(c, result_json(await c.call_tool(
            "export_animation", {"animation_id": anim, "format": "ply_frames", "fps": 2}))["job_id"])
        frames = sorted(Path(ply["result"]["files"][0]).glob("frame_*.ply"))
        assert len(frames) == 9
        last = PlyData.read(str(frames[-1]))["vertex"]
        xyz = np.stack([last["x"], last["y"], last["z"]], 1)
        rest = scene_ref.cloud.means
        assert np.allclose(xyz[~(ball_m | mug_m)], rest[~(ball_m | mug_m)], atol=1e-6)
        assert xyz[ball_m, 0].mean() < rest[ball_m, 0].mean() - 0.28  # rolled to the mug
        assert np.ptp(xyz[mug_m, 2]) < np.ptp(rest[mug_m, 2]) - 0.005  # on its side: lower than tall

        bundle = await wait_job(c, result_json(await c.call_tool(
            "export_animation", {"animation_id": anim, "format": "bundle"}))["job_id"])
        r = await c.call_tool("import_bundle", {"path": bundle["result"]["files"][0]})
        imported = result_json(r)
        assert [t["track"] for t in imported["tracks"]] == [t["track"] for t in desc["tracks"]]
        assert [t["count"] for t in imported["tracks"]][:2] == [int(ball_m.sum()), int(mug_m.sum())]
        assert imported["tracks"][1]["reads"] == ["ball"]
        d2 = result_json(await c.call_tool("diagnose", {"animation_id": imported["animation_id"]}))
        assert np.allclose(d2["tracks"]["mug"]["diagnostics"]["centroid_path"]["centroid"], path, atol=1e-5)
