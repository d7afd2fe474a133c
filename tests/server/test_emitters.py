"""An emitter track through MCP (the SDK's in-memory client): set with set_field, rendered with the scene,
exported as a PLY per frame whose vertex count is the scene's plus the live particles (dead ones are
culled), round-tripped through a bundle; hostile emitter code is refused with the rule and changes nothing."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from mcp import Client

from pvfx_mcp.executor import compile_field

from .common import error_text, result_json
from .test_workflow import _wait

EXAMPLES = Path(__file__).resolve().parents[2] / "prompts" / "particles.md"
PHASES = [{"title": "still", "start": 0.0, "end": 1.0}, {"title": "explode", "start": 1.0, "end": 4.0}]


def example(name: str) -> str:
    return re.search(rf"^## {name}:.*?```python\n(.*?)```", EXAMPLES.read_text(), re.S | re.M).group(1)


def live_particles(code: str, times, xyz, rgb) -> list[int]:
    """The live count at each time, from the program itself (through a fresh executor, not the server)."""
    from pvfx_mcp.executor import FieldExecutor

    with FieldExecutor(workers=1) as ex:
        frames = ex.evaluate_particles(compile_field(code), xyz, rgb, times, 4.0, 7)
    return [int((f["particle_opacities"] > 1.0 / 255.0).sum()) for f in frames]


@pytest.mark.anyio
async def test_emitter_track_renders_exports_and_round_trips(make_server):
    from pvfx_mcp.scene import load_default_scene, load_ply

    smoke = example("smoke_mug")
    async with Client(make_server()) as c:
        scene = result_json(await c.call_tool("load_scene", {"path": "tabletop"}))
        scene_id = scene["scene_id"]
        sel = result_json(await c.call_tool("select_gaussians", {"scene_id": scene_id, "label": "mug",
                                                                 "preview": False}))
        anim = result_json(await c.call_tool("propose_phases", {
            "scene_id": scene_id, "description": "the mug steams", "selection_id": sel["selection_id"],
            "phases": PHASES}))["animation_id"]
        added = result_json(await c.call_tool("propose_phases", {
            "animation_id": anim, "description": "smoke rising from the mug", "track": "smoke",
            "track_kind": "emitter", "selection_id": sel["selection_id"]}))
        assert "PARTICLES" in added["particles"] and "track='smoke'" in added["next"]
        # hostile emitter code: refused with the rule, nothing stored
        bad = error_text(await c.call_tool("set_field", {"animation_id": anim, "track": "smoke",
                                                         "code": "PARTICLES = 10000000\n" + smoke.split("\n", 1)[1]}))
        assert "1 to 200,000 particles" in bad
        bomb = (Path(__file__).resolve().parents[1] / "executor" / "hostile_particles" / "p05_time_bomb.py").read_text()
        assert "longer than" in error_text(await c.call_tool("set_field", {"animation_id": anim, "track": "smoke",
                                                                          "code": bomb}))
        out = result_json(await c.call_tool("set_field", {"animation_id": anim, "track": "smoke", "code": smoke}))
        assert out["version"] == 1 and out["particles"]["pool"] == 20000
        assert "particles: pool 20,000" in out["summary"] and "nothing passes through" in out["summary"]

        r = await c.call_tool("render_snapshots", {"animation_id": anim, "times": [0.0, 2.0], "size": 160})
        assert not r.is_error, r.content[0].text
        assert any(b.type == "image" for b in r.content)

        job = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "ply_frames",
                                                                 "fps": 1}))
        st = await _wait(c, job["job_id"])
        assert st["state"] == "done", st
        ply_dir = Path(st["result"]["files"][0])
        counts = [load_ply(p).n for p in sorted(ply_dir.glob("frame_*.ply"))]
        tabletop = load_default_scene()
        mask = tabletop.labels == {v: k for k, v in tabletop.label_names.items()}["mug"]
        live = live_particles(smoke, [0.0, 1.0, 2.0, 3.0, 4.0], tabletop.cloud.means[mask],
                              tabletop.cloud.base_rgb()[mask])
        assert counts == [scene["count"] + k for k in live]  # the scene's plus the live particles
        assert len(set(counts)) > 2 and max(live) > 5000

        job = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "mp4", "fps": 2,
                                                                 "width": 96, "height": 96}))
        st = await _wait(c, job["job_id"])
        assert st["state"] == "done", st
        import imageio.v3 as iio

        video = iio.imread(st["result"]["files"][0], index=None)
        assert video.shape[0] == 9  # 4 s at 2 fps, both ends
        # smoke in the air above the mug at 2 s, none at 0 s: the frames differ where it rises
        assert np.abs(video[4].astype(int) - video[0].astype(int)).mean() > 0.5

        job = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "bundle"}))
        st = await _wait(c, job["job_id"])
        back = result_json(await c.call_tool("import_bundle", {"path": st["result"]["files"][0]}))
        again = result_json(await c.call_tool("describe_animation", {"animation_id": back["animation_id"]}))
        text = str(again)
        assert "smoke" in text and "emitter" in text
        r = await c.call_tool("render_snapshots", {"animation_id": back["animation_id"], "times": [2.0], "size": 160})
        assert not r.is_error, r.content[0].text


@pytest.mark.anyio
async def test_emitter_code_on_a_selection_track_is_refused_clearly(make_server):
    async with Client(make_server()) as c:
        scene_id = result_json(await c.call_tool("load_scene", {"path": "tabletop"}))["scene_id"]
        sel = result_json(await c.call_tool("select_gaussians", {"scene_id": scene_id, "label": "vase",
                                                                 "preview": False}))
        anim = result_json(await c.call_tool("propose_phases", {
            "scene_id": scene_id, "description": "fire", "selection_id": sel["selection_id"],
            "phases": [{"title": "burn", "start": 0.0, "end": 4.0}]}))["animation_id"]
        text = error_text(await c.call_tool("set_field", {"animation_id": anim, "code": example("fire_vase")}))
        assert "emitter track" in text and "track=" in text
        r = result_json(await c.call_tool("describe_animation", {"animation_id": anim}))
        assert not any(h.get("versions") for h in (r.get("hypotheses") or {}).values())  # nothing stored


@pytest.mark.anyio
async def test_a_new_animation_can_start_with_an_emitter(make_server):
    """track_kind='emitter' on a new animation: the selection is the first track (at rest) and the emitter's
    source; the emitter is the second track and takes the particle program at once."""
    async with Client(make_server()) as c:
        scene_id = result_json(await c.call_tool("load_scene", {"path": "tabletop", "overview": False}))["scene_id"]
        sel = result_json(await c.call_tool("select_gaussians", {"scene_id": scene_id, "label": "mug",
                                                                 "preview": False}))["selection_id"]
        made = result_json(await c.call_tool("propose_phases", {
            "scene_id": scene_id, "description": "smoke rises from the mug", "selection_id": sel, "track": "smoke",
            "track_kind": "emitter", "phases": [{"title": "smoke", "start": 0.0, "end": 4.0}]}))
        assert made["track"]["kind"] == "emitter" and made["track"]["selection_id"] == sel
        assert "PARTICLES" in made["particles"] and "track='smoke'" in made["next"]
        desc = result_json(await c.call_tool("describe_animation", {"animation_id": made["animation_id"]}))
        assert [(t["track"], t["kind"]) for t in desc["tracks"]] == [("main", "selection"), ("smoke", "emitter")]
        out = await c.call_tool("set_field", {"animation_id": made["animation_id"], "track": "smoke",
                                              "code": example("smoke_mug")})
        assert not out.is_error, out.content[0].text
        bad = error_text(await c.call_tool("propose_phases", {
            "scene_id": scene_id, "description": "x", "selection_id": sel, "track": "smoke", "track_kind": "emitter",
            "after": "nowhere", "phases": [{"title": "smoke", "start": 0.0, "end": 4.0}]}))
        assert "nowhere" in bad
        assert len(result_json(await c.call_tool("list_animations", {}))["animations"]) == 1  # nothing stored
