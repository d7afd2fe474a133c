"""The player's MCP surface through a real MCP client: the ui:// resource, one model-visible tool, app-only
data tools in chunks under 1 MB, graceful degradation for clients without Apps, clear errors."""

from __future__ import annotations

import base64
import json
import time

import numpy as np
import pytest
from mcp.client import Client, advertise
from mcp.server.apps import APP_MIME_TYPE, EXTENSION_ID

from pvfx_mcp.player import assets
from pvfx_mcp.player.stream import decode_chunks
from pvfx_mcp.server.player_tools import PLAYER_URI
from tests.server.common import SPIN, error_text, result_json, start_animation

APPS = advertise(EXTENSION_ID, {"mimeTypes": [APP_MIME_TYPE]})
RESULT_CAP = 1_000_000  # what clients accept in one tool result


def result_size(result) -> int:
    blocks = sum(len(b.text) if b.type == "text" else len(b.data) for b in result.content)
    return blocks + len(json.dumps(result.structured_content or {}))


@pytest.mark.anyio
async def test_tools_and_resource(make_server):
    async with Client(make_server(), extensions=[APPS]) as c:
        tools = {t.name: t for t in (await c.list_tools()).tools}
        ui = {name: (t.meta or {}).get("ui") for name, t in tools.items()}
        assert ui["play_animation"] == {"resourceUri": PLAYER_URI}  # visible to the model and the app
        assert ui["player_open"]["visibility"] == ["app"] and ui["player_chunk"]["visibility"] == ["app"]
        model_visible = [n for n, u in ui.items() if not u or "model" in u.get("visibility", ["model"])]
        assert len(model_visible) <= 25, model_visible
        res = (await c.read_resource(PLAYER_URI)).contents[0]
        assert res.mime_type == APP_MIME_TYPE
        if assets.built():
            assert 'id="pvfx-data"' not in res.text and "<!--PVFX_DATA-->" in res.text  # the page, no data
            assert "webgl2" in res.text and "ui/initialize" in res.text  # its renderer and the ext-apps App
        # nothing is fetched at run time: no external script, style or font
        assert 'src="http' not in res.text and "<link" not in res.text


@pytest.mark.anyio
async def test_apps_client_streams_the_animation(make_server):
    async with Client(make_server(), extensions=[APPS]) as c:
        _, _, anim = await start_animation(c, "vase")
        assert not (await c.call_tool("set_field", {"animation_id": anim, "code": SPIN})).is_error
        r = await c.call_tool("play_animation", {"animation_id": anim, "fps": 8})
        assert not r.is_error, r.content[0].text
        m = r.structured_content
        summary = result_json(r)
        assert summary["frames"] == m["frames"] == 33 and "player" in summary["shown_in"]
        assert m["camera"]["fov"] == 40 and len(m["times"]) == 33 and m["hypotheses"][0]["versions"] == [1]
        chunks, i = [], 0
        while True:
            r = await c.call_tool("player_chunk", {"stream_id": m["stream_id"], "index": i})
            assert not r.is_error, r.content[0].text
            assert result_size(r) < RESULT_CAP
            chunks.append(base64.b64decode(r.structured_content["data"]))
            if r.structured_content["last"]:
                break
            i += 1
        decoded = decode_chunks(chunks)
        assert decoded["static"].n == m["static_count"] and len(decoded["frames"]) == 33
        assert decoded["frames"][0].n == m["dynamic_count"] == m["selection"]["count"]
        # past the end, and someone else's stream
        r = await c.call_tool("player_chunk", {"stream_id": m["stream_id"], "index": i + 1})
        assert "chunks" in error_text(r)
        r = await c.call_tool("player_chunk", {"stream_id": "str_000000000000", "index": 0})
        assert "unknown or expired stream" in error_text(r)
        # switching version/hypothesis
        r = await c.call_tool("set_field", {"animation_id": anim, "code": SPIN.replace("2.0 * np.pi", "np.pi"),
                                            "hypothesis": "B"})
        r = await c.call_tool("player_open", {"animation_id": anim, "hypothesis": "B"})
        assert r.structured_content["hypothesis"] == "B" and r.structured_content["stream_id"] != m["stream_id"]


@pytest.mark.anyio
async def test_clients_without_apps_get_images_and_text(make_server):
    async with Client(make_server()) as c:
        _, _, anim = await start_animation(c, "ball")
        await c.call_tool("set_field", {"animation_id": anim, "code": SPIN})
        r = await c.call_tool("play_animation", {"animation_id": anim})
        assert not r.is_error and r.structured_content is None
        kinds = [b.type for b in r.content]
        assert kinds[0] == "text" and "image" in kinds
        info = result_json(r)
        assert "contact sheet" in info["player"] and info["hypotheses"] == ["A v1"]
        image = next(b for b in r.content if b.type == "image")
        assert image.mime_type == "image/jpeg" and len(base64.b64decode(image.data)) > 10_000
        # with two hypotheses, the best-scored one, as the description says (a user test saw both)
        await c.call_tool("set_field", {"animation_id": anim, "code": SPIN.replace("2.0 * np.pi", "np.pi"),
                                        "hypothesis": "B"})
        assert result_json(await c.call_tool("play_animation", {"animation_id": anim}))["hypotheses"] == \
            ["A v1", "B v1"]  # none scored yet: both
        await c.call_tool("score", {"animation_id": anim, "hypothesis": "B", "score": 80})
        await c.call_tool("score", {"animation_id": anim, "hypothesis": "A", "score": 40})
        assert result_json(await c.call_tool("play_animation", {"animation_id": anim}))["hypotheses"] == ["B v1"]


@pytest.mark.anyio
async def test_bad_requests_read_clearly(make_server, workspace_dir):
    from pvfx_mcp.export.bundle import write_bundle

    async with Client(make_server(), extensions=[APPS]) as c:
        r = await c.call_tool("play_animation", {"animation_id": "anim_nothere"})
        assert "anim_nothere" in error_text(r) and "internal" not in error_text(r)
        scene, _, anim = await start_animation(c, "vase")
        r = await c.call_tool("play_animation", {"animation_id": anim})
        assert "no field code yet" in error_text(r)
        r = await c.call_tool("play_animation", {"animation_id": anim, "fps": 0})
        assert r.is_error
        # A bundle whose selection is empty (the capture changed under it) imports; playing it says why not.
        await c.call_tool("set_field", {"animation_id": anim, "code": SPIN})
        r = await c.call_tool("export_animation", {"animation_id": anim, "format": "bundle"})
        job = result_json(r)["job_id"]
        for _ in range(100):
            status = result_json(await c.call_tool("job_status", {"job_id": job}))
            if status["state"] == "done":
                break
            time.sleep(0.05)
        from pvfx_mcp.export.bundle import load_bundle

        bundle = load_bundle(status["result"]["files"][0])
        path = write_bundle(workspace_dir / "empty.pvfx.zip", bundle.animation, bundle.scene,
                            selection=np.zeros(0, np.int64))
        r = await c.call_tool("import_bundle", {"path": str(path)})
        imported = result_json(r)["animation_id"]
        r = await c.call_tool("play_animation", {"animation_id": imported})
        assert "selection" in error_text(r) and "empty" in error_text(r)


@pytest.mark.anyio
@pytest.mark.skipif(not assets.built(), reason=assets.BUILD_HINT)
async def test_html_export_job(make_server):
    async with Client(make_server()) as c:
        _, _, anim = await start_animation(c, "ball")
        await c.call_tool("set_field", {"animation_id": anim, "code": SPIN})
        r = await c.call_tool("export_animation", {"animation_id": anim, "format": "html", "fps": 6})
        assert not r.is_error, r.content[0].text
        job = result_json(r)["job_id"]
        for _ in range(600):
            status = result_json(await c.call_tool("job_status", {"job_id": job}))
            if status["state"] in ("done", "failed"):
                break
            time.sleep(0.1)
        assert status["state"] == "done", status
        html = open(status["result"]["files"][0], encoding="utf-8").read()
        assert html.count('id="pvfx-data"') == 1 and status["result"]["frames"] == 25
        data = json.loads(html.split('id="pvfx-data">', 1)[1].split("</script>", 1)[0])
        chunks = [base64.b64decode(x) for x in data["streams"][0]["chunks"]]
        assert len(decode_chunks(chunks)["frames"]) == 25
