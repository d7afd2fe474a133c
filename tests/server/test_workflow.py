"""The whole PromptVFX workflow through the SDK's in-memory client, in both protocol eras."""

from __future__ import annotations

import base64
from pathlib import Path
import json
import io

import numpy as np
import pytest
from mcp import Client
from PIL import Image
from plyfile import PlyData

from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import Workspace
from tests.server.common import PHASES, RISE_AND_FADE, SPIN, error_text, result_json, start_animation


@pytest.fixture(params=["auto", "legacy"])
def mode(request):
    return request.param


def images_of(result):
    return [Image.open(io.BytesIO(base64.b64decode(b.data))) for b in result.content if b.type == "image"]


def result_bytes(result) -> int:
    return sum(len(b.data) if b.type == "image" else len(b.text) for b in result.content)


@pytest.mark.anyio
async def test_workflow_on_real_capture(make_server, scenes_dir, mode):
    path = scenes_dir / "academic_tarot_cards.ply"
    async with Client(make_server(), mode=mode) as c:
        tools = {t.name: t for t in (await c.list_tools()).tools}
        for name in ("load_scene", "select_gaussians", "propose_phases", "set_field", "render_snapshots", "score",
                     "find_objects", "refine", "export_animation", "job_status"):
            assert name in tools, name
        # Image tools carry no output schema (clients drop images next to structured content).
        assert tools["render_snapshots"].output_schema is None
        assert tools["load_scene"].output_schema is None

        r = await c.call_tool("load_scene", {"path": str(path)})
        assert not r.is_error, r.content[0].text
        info = result_json(r)
        assert info["count"] == 114865 and info["up_axis_in_file"] == "-y"
        assert images_of(r), "load_scene returns an overview image"
        scene_id = info["scene_id"]

        # The card box alone: y < 0.44 in the file's frame is z > -0.44 in the canonical frame (up = -y).
        y = np.asarray(PlyData.read(str(path))["vertex"]["y"])
        r = await c.call_tool("select_gaussians", {"scene_id": scene_id, "box_min": [-10, -10, -0.44],
                                                   "box_max": [10, 10, 10], "name": "box"})
        sel = result_json(r)
        assert sel["count"] == int((y < 0.44).sum())
        assert images_of(r)

        r = await c.call_tool("propose_phases", {"scene_id": scene_id, "selection_id": sel["selection_id"],
                                                 "description": "rise, then fade out"})
        design = result_json(r)
        assert "phases" in design["instructions"].lower() and design["object"]["count"] == sel["count"]

        r = await c.call_tool("propose_phases", {"scene_id": scene_id, "selection_id": sel["selection_id"],
                                                 "description": "rise, then fade out", "duration": 4.0,
                                                 "phases": PHASES, "constraints": [{"kind": "floor"}]})
        plan = result_json(r)
        anim = plan["animation_id"]
        assert plan["ctx"]["n"] == sel["count"] and "centers(t, xyz, ctx)" in plan["instructions"]

        r = await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE, "hypothesis": "A"})
        assert not r.is_error, r.content[0].text
        a1 = result_json(r)
        assert a1["version"] == 1 and set(a1["functions"]) == {"centers", "opacities"}
        r = await c.call_tool("set_field", {"animation_id": anim, "code": SPIN, "hypothesis": "B"})
        assert not r.is_error, r.content[0].text

        r = await c.call_tool("render_snapshots", {"animation_id": anim, "times": [0.0, 2.0, 3.5],
                                                   "views": ["front", "left"]})
        assert not r.is_error, r.content[0].text
        imgs = images_of(r)
        assert len(imgs) == 1 and imgs[0].format == "JPEG" and max(imgs[0].size) <= 1568
        assert result_bytes(r) < 1_000_000
        snap = result_json(r)
        assert snap["times"] == [0.0, 2.0, 3.5] and len(snap["hypotheses"]) == 2

        r = await c.call_tool("score", {"animation_id": anim, "hypothesis": "A", "score": 82,
                                        "critique": "rises and fades as asked"})
        r = await c.call_tool("score", {"animation_id": anim, "hypothesis": "B", "score": 35,
                                        "critique": "spins instead of rising"})
        ranking = result_json(r)
        assert ranking["best"] == "A" and [h["hypothesis"] for h in ranking["ranking"]][:2] == ["A", "B"]

        r = await c.call_tool("refine", {"animation_id": anim})
        ref = result_json(r)
        assert ref["hypothesis"] == "A" and ref["code"] == RISE_AND_FADE and images_of(r)
        r = await c.call_tool("set_field", {"animation_id": anim, "hypothesis": "A", "parent_version": 1,
                                            "code": RISE_AND_FADE.replace("0.5 *", "0.8 *")})
        v2 = result_json(r)
        assert v2["version"] == 2 and v2["parent"] == 1 and v2["origin"] == "auto_refine"
        r = await c.call_tool("compare_versions", {"animation_id": anim, "hypothesis": "A", "a": 1, "b": 2})
        assert "0.8 *" in result_json(r)["diff"]
        r = await c.call_tool("list_versions", {"animation_id": anim, "hypothesis": "A"})
        assert [v["version"] for v in result_json(r)["versions"]] == [1, 2]


@pytest.mark.anyio
async def test_errors_are_actionable_and_change_nothing(make_server, scenes_dir, mode, tmp_path):
    async with Client(make_server(), mode=mode) as c:
        text = error_text(await c.call_tool("load_scene", {"path": str(scenes_dir / "nope.ply")}))
        assert "nope.ply" in text
        text = error_text(await c.call_tool("load_scene", {"path": "/etc/hostname"}))
        assert "allowed roots" in text
        r = await c.call_tool("load_scene", {"path": "tabletop"})
        scene_id = result_json(r)["scene_id"]
        text = error_text(await c.call_tool("select_gaussians", {"scene_id": scene_id, "label": "unicorn"}))
        assert "unicorn" in text and "vase" in text  # lists the labels that exist
        r = await c.call_tool("select_gaussians", {"scene_id": scene_id, "label": "vase"})
        sel_id = result_json(r)["selection_id"]
        bad_phases = [{"start": 0, "end": 2, "title": "a"}, {"start": 1.5, "end": 3, "title": "b"}]
        text = error_text(await c.call_tool("propose_phases", {"scene_id": scene_id, "selection_id": sel_id,
                                                               "description": "x", "phases": bad_phases}))
        assert "overlap" in text.lower()
        r = await c.call_tool("propose_phases", {"scene_id": scene_id, "selection_id": sel_id, "description": "x",
                                                 "phases": PHASES})
        anim = result_json(r)["animation_id"]
        text = error_text(await c.call_tool("set_field", {"animation_id": anim,
                                                          "code": "import os\ndef centers(t, xyz, ctx):\n    return xyz\n"}))
        assert "import" in text and "line 1" in text
        text = error_text(await c.call_tool("set_field", {"animation_id": anim, "code":
                                                          "def centers(t, xyz, ctx):\n    return xyz[:10]\n"}))
        assert "shape" in text.lower()
        text = error_text(await c.call_tool("render_snapshots", {"animation_id": anim}))
        assert "set_field" in text  # no code yet: says what to call
        text = error_text(await c.call_tool("score", {"animation_id": "anim_nope", "hypothesis": "A", "score": 5}))
        assert "anim_nope" in text
        # Nothing above was stored.
        r = result_json(await c.call_tool("describe_animation", {"animation_id": anim}))
        assert r["hypotheses"] == {}
        assert len(result_json(await c.call_tool("list_scenes", {}))["scenes"]) == 1


async def _wait(c, job_id):
    import anyio

    for _ in range(600):
        st = result_json(await c.call_tool("job_status", {"job_id": job_id}))
        if st["state"] in ("done", "failed", "cancelled"):
            return st
        await anyio.sleep(0.1)
    raise AssertionError(f"job {job_id} did not finish")


@pytest.mark.anyio
async def test_a_running_export_is_cancelled_through_job_status(make_server):
    import anyio

    async with Client(make_server()) as c:
        scene, sel, anim = await start_animation(c, "ball")
        assert not (await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})).is_error
        job = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "mp4", "fps": 30,
                                                                  "width": 256, "height": 256}))
        for _ in range(600):
            st = result_json(await c.call_tool("job_status", {"job_id": job["job_id"]}))
            if st["state"] == "running" and st["done"] >= 2:
                break
            await anyio.sleep(0.05)
        assert st["state"] == "running" and st["done"] < st["total"], st
        st = result_json(await c.call_tool("job_status", {"job_id": job["job_id"], "cancel": True}))
        assert st["state"] in ("running", "cancelled"), st
        st = await _wait(c, job["job_id"])
        assert st["state"] == "cancelled" and st["done"] < st["total"], st
        assert not [p for p in Path(job["output_dir"]).iterdir() if p.suffix == ".mp4"]  # nothing half-written


@pytest.mark.anyio
async def test_exports_run_as_jobs_and_bundles_load_back(make_server):
    import imageio.v3 as iio

    from pvfx_mcp.scene import load_ply

    async with Client(make_server()) as c:
        scene = result_json(await c.call_tool("load_scene", {"path": "tabletop"}))
        scene_id = scene["scene_id"]
        sel = result_json(await c.call_tool("select_gaussians", {"scene_id": scene_id, "label": "ball",
                                                                 "preview": False}))
        anim = result_json(await c.call_tool("propose_phases", {"scene_id": scene_id, "description": "rise, fade",
                                                                "selection_id": sel["selection_id"],
                                                                "phases": PHASES}))["animation_id"]
        assert not (await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})).is_error
        job = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "gif", "fps": 3,
                                                                 "width": 96, "height": 96, "camera": "orbit"}))
        st = await _wait(c, job["job_id"])
        assert st["state"] == "done", st
        frames = iio.imread(st["result"]["files"][0], index=None)
        assert frames.shape[0] == 13 and frames.shape[1:3] == (96, 96)  # 4 s at 3 fps, both ends
        assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1  # it moves (and orbits)

        job = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "ply_frames",
                                                                 "fps": 1}))
        st = await _wait(c, job["job_id"])
        ply_dir = st["result"]["files"][0]
        first, last = load_ply(f"{ply_dir}/frame_0000.ply"), load_ply(f"{ply_dir}/frame_0004.ply")
        assert first.n == last.n == scene["count"]  # the whole scene, in the file's frame
        moved = np.abs(last.means - first.means).max(axis=1) > 1e-6
        assert moved.sum() == sel["count"]  # only the ball moved

        job = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "bundle"}))
        st = await _wait(c, job["job_id"])
        r = await c.call_tool("import_bundle", {"path": st["result"]["files"][0]})
        assert not r.is_error, r.content[0].text
        back = result_json(r)
        assert back["animation_id"] != anim and back["hypotheses"]["A"]["versions"] == 1
        assert back["plan"]["phases"][0]["title"] == "rise"

        text = error_text(await c.call_tool("job_status", {"job_id": "job_nope"}))
        assert "job_nope" in text


@pytest.mark.anyio
async def test_renders_report_progress(make_server, mode):
    seen = []

    async def on_progress(progress, total, message):
        seen.append((progress, total, message))

    async with Client(make_server(), mode=mode) as c:
        scene_id = result_json(await c.call_tool("load_scene", {"path": "tabletop"}))["scene_id"]
        r = await c.call_tool("render_snapshots", {"scene_id": scene_id, "views": ["front", "left", "top"],
                                                   "size": 96}, progress_callback=on_progress)
        assert not r.is_error, r.content[0].text
    # the views render side by side: a report as the call starts (naming them), then one per finished view
    assert [p for p, _, _ in seen] == [0.0, 1.0, 2.0, 3.0] and all(t == 3.0 for _, t, _ in seen)
    assert "left" in seen[0][2] and "3 of 3 views" in seen[-1][2]


@pytest.mark.anyio
async def test_find_objects_reports_progress_and_stops_when_cancelled(make_server, mode):
    """Through the client: progress for the clustering and each marked view; cancelled mid-call, the work
    stops before the next view (checked on the studio's side) and nothing is stored."""
    seen = []

    async def on_progress(progress, total, message):
        seen.append((progress, total, message))

    async with Client(make_server(), mode=mode) as c:
        scene_id = result_json(await c.call_tool("load_scene", {"path": "tabletop"}))["scene_id"]
        r = await c.call_tool("find_objects", {"scene_id": scene_id, "size": 128}, progress_callback=on_progress)
        assert not r.is_error, r.content[0].text
    assert [p for p, _, _ in seen] == [0.0, 1.0, 2.0, 3.0] and all(t == 4.0 for _, t, _ in seen)
    assert "candidate" in seen[0][2] and "top" in seen[3][2]


def test_find_objects_cancelled_between_views_changes_nothing(workspace_dir):
    from pvfx_mcp.view.snapshots import RenderCancelled

    studio = Studio(Workspace(workspace_dir))
    try:
        scene_id = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
        asked = []

        def stop_after_first_view():
            asked.append(1)
            return len(asked) > 1

        with pytest.raises(RenderCancelled, match="cancelled after 1 of 3 views"):
            studio.find_objects(scene_id, size=128, should_stop=stop_after_first_view)
        assert not studio.registry.scenes[scene_id].candidates
    finally:
        studio.close()


@pytest.mark.anyio
async def test_scenes_animations_and_renders_are_resources(make_server, mode):
    async with Client(make_server(), mode=mode) as c:
        scene_id, sel, anim = await start_animation(c, "mug")
        await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})
        await c.call_tool("render_snapshots", {"animation_id": anim, "times": [0, 2], "size": 96})
        templates = {t.uri_template for t in (await c.list_resource_templates()).resource_templates}
        assert {"pvfx://scene/{scene_id}", "pvfx://animation/{animation_id}",
                "pvfx://render/{object_id}/latest"} <= templates
        scenes = json.loads((await c.read_resource("pvfx://scenes")).contents[0].text)
        assert [s["scene_id"] for s in scenes] == [scene_id]
        desc = json.loads((await c.read_resource(f"pvfx://animation/{anim}")).contents[0].text)
        assert desc["hypotheses"]["A"]["versions"] == 1
        render = (await c.read_resource(f"pvfx://render/{anim}/latest")).contents[0]
        img = Image.open(io.BytesIO(base64.b64decode(render.blob)))
        assert img.format == "JPEG" and render.mime_type == "image/jpeg"
