"""Up, facing and real scale through the real MCP tools: the words a model reads and what persists."""

from __future__ import annotations

import base64
import io

import numpy as np
import pytest
from mcp import Client
from PIL import Image

from pvfx_mcp.scene import save_ply
from pvfx_mcp.scene.frame import rotation_for_up
from tests.scene.up_cases import floorless_objects, turned
from tests.server.common import PHASES, RISE_AND_FADE, error_text, result_json


def images_of(result):
    return [Image.open(io.BytesIO(base64.b64decode(b.data))) for b in result.content if b.type == "image"]


def captions_of(result) -> list[str]:
    return [b.text for b in result.content[1:] if b.type == "text"]


@pytest.mark.anyio
async def test_stated_scale_reaches_the_diagnostics_and_survives_a_restart(make_server):
    async with Client(make_server()) as c:
        info = result_json(await c.call_tool("load_scene", {"path": "tabletop", "unit_m": 1.0}))
        assert info["scale"]["unit_m"] == 1.0 and info["scale"]["stated"] == "1 scene unit = 1 m"
        scene = info["scene_id"]
        sel = result_json(await c.call_tool("select_gaussians", {"scene_id": scene, "label": "vase",
                                                                 "preview": False}))
        design = result_json(await c.call_tool("propose_phases", {"scene_id": scene, "description": "rise",
                                                                  "selection_id": sel["selection_id"]}))
        assert design["object"]["unit_m"] == 1.0
        np.testing.assert_allclose(design["object"]["extent_m"], design["object"]["extent"], atol=1e-3)
        anim = result_json(await c.call_tool("propose_phases", {"scene_id": scene, "description": "rise",
                                                                "selection_id": sel["selection_id"],
                                                                "phases": PHASES}))["animation_id"]
        r = await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})
        summary = result_json(r)["summary"]
        assert "scale: 1 scene unit = 1 m" in summary
        # The vase (0.24 m tall) rises by half its height: about 12 cm, printed in both units.
        assert " cm)" in summary and "cm/s" in summary, summary

        reloaded = result_json(await c.call_tool("load_scene", {"path": "tabletop"}))
        assert reloaded["scene_id"] == scene and reloaded["scale"]["unit_m"] == 1.0  # a reload keeps the stated size
        plain = result_json(await c.call_tool("load_scene", {"path": "tabletop", "center": True}))
        assert plain["scene_id"] != scene
        assert plain["scale"]["unit_m"] is None and "height_m" in plain["scale"]["note"]

        for bad, words in (({"height_m": 0.4, "unit_m": 1.0}, "not both"), ({"height_m": 4e9}, "outside")):
            msg = error_text(await c.call_tool("load_scene", {"path": "tabletop", **bad}))
            assert words in msg, msg
        assert error_text(await c.call_tool("load_scene", {"path": "tabletop", "height_m": -1}))

    async with Client(make_server()) as c:  # a new process over the same workspace
        again = result_json(await c.call_tool("describe_scene", {"scene_id": scene}))
        assert again["scale"]["unit_m"] == 1.0 and again["scale"]["stated"] == "1 scene unit = 1 m"


@pytest.mark.anyio
async def test_height_in_metres_sets_the_unit(make_server):
    async with Client(make_server()) as c:
        info = result_json(await c.call_tool("load_scene", {"path": "tabletop", "height_m": 2.0}))
        scale = info["scale"]
        height_units = float(scale["height"].split(" units")[0])
        assert np.isclose(scale["unit_m"], 2.0 / height_units, rtol=1e-3)
        assert scale["height"].endswith("= 2 m") and "the scene is 2 m tall" in scale["stated"]


@pytest.mark.anyio
async def test_uncertain_up_says_so_and_shows_the_candidates(make_server, scenes_dir, workspace_dir):
    """A floorless box saved with up along +x (not the trainer's -y): unsure, so the sheet comes back."""
    box = next(c for c in floorless_objects(scenes_dir) if c.name.startswith("tarot box"))
    workspace_dir.mkdir(parents=True, exist_ok=True)
    path = workspace_dir / "lying_box.ply"
    save_ply(turned(box.load(), rotation_for_up("+x").T @ rotation_for_up("-y")), path)
    async with Client(make_server()) as c:
        r = await c.call_tool("load_scene", {"path": str(path)})
        info = result_json(r)
        assert info["warning"].startswith("UP IS UNCERTAIN") and "up=" in info["warning"]
        assert list(info)[:4] == ["scene_id", "name", "source", "warning"]  # read first
        alternatives = info["up_detection"]["alternatives"]
        assert "+x" in alternatives or info["up_axis_in_file"] == "+x"
        overview, sheet = images_of(r)
        assert any("candidate up axes side by side" in t for t in captions_of(r))
        assert sheet.width > 2 * sheet.height  # panels side by side

        r = await c.call_tool("load_scene", {"path": str(path), "up": "+x"})
        fixed = result_json(r)
        assert "warning" not in fixed and fixed["up_detection"]["method"] == "user"
        assert fixed["up_axis_in_file"] == "+x" and len(images_of(r)) == 1


@pytest.mark.anyio
async def test_facing_and_view_words(make_server, scenes_dir):
    async with Client(make_server()) as c:
        info = result_json(await c.call_tool("load_scene", {"path": str(scenes_dir / "plant.ply")}))
        assert "warning" not in info and info["up_axis_in_file"] == "-y"
        assert info["views"]["front"] == "camera on +x, looking -x: +x points toward you, +y right, +z up"
        assert info["views"]["top"].endswith("+x points down, +y right, +z toward you")
        facing = info["facing"]
        assert facing["forward_axis_in_file"] == "+x" and facing["stated"] is False
        left = facing["to_make_front"]["left"]
        turned_info = result_json(await c.call_tool("load_scene", {"path": str(scenes_dir / "plant.ply"),
                                                                   "forward": left}))
        assert turned_info["forward_axis_in_file"] == left and turned_info["facing"]["stated"] is True
        msg = error_text(await c.call_tool("load_scene", {"path": str(scenes_dir / "plant.ply"), "forward": "+y"}))
        assert "not perpendicular to up '-y'" in msg and "+x, -x, +z, -z" in msg


def test_units_for_is_what_field_code_ctx_will_get(tmp_path):
    from pvfx_mcp.studio import Studio
    from pvfx_mcp.studio.entries import units_for
    from pvfx_mcp.workspace import AllowedRoots, Workspace

    studio = Studio(Workspace(tmp_path / "ws"), policy=AllowedRoots.of([tmp_path]))
    try:
        stated, _ = studio.load_scene("tabletop", unit_m=0.5, overview=False)
        plain, _ = studio.load_scene("tabletop", overview=False, center=True)  # another scene, no size stated
        assert units_for(studio.scene_entry(stated["scene_id"])) == {"unit_m": 0.5}
        assert units_for(studio.scene_entry(plain["scene_id"])) == {"unit_m": None}
    finally:
        studio.close()
