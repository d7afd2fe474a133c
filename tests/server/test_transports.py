"""The server through real transports: stdio subprocess, streamable HTTP, and a third-party client."""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import sys

import httpx2 as httpx
import pytest
from mcp import Client, MCPError, StdioServerParameters
from mcp.client.streamable_http import streamable_http_client

from tests.server.common import PHASES, RISE_AND_FADE, result_json, serve_args


def stdio_params(workspace_dir, scenes_dir):
    return StdioServerParameters(command=sys.executable, args=serve_args(workspace_dir, scenes_dir),
                                 env={**os.environ})


@pytest.mark.anyio
async def test_stdio_workflow(workspace_dir, scenes_dir):
    async with Client(stdio_params(workspace_dir, scenes_dir)) as c:
        r = await c.call_tool("load_scene", {"path": str(scenes_dir / "plant.ply")})
        assert not r.is_error, r.content[0].text
        scene = result_json(r)
        assert scene["count"] == 113648 and scene["up_axis_in_file"] == "-y"
        r = await c.call_tool("select_gaussians", {"scene_id": scene["scene_id"], "all": True, "preview": False})
        sel = result_json(r)["selection_id"]
        r = await c.call_tool("propose_phases", {"scene_id": scene["scene_id"], "selection_id": sel,
                                                 "description": "rise then fade", "phases": PHASES})
        anim = result_json(r)["animation_id"]
        r = await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})
        assert not r.is_error, r.content[0].text
        r = await c.call_tool("render_snapshots", {"animation_id": anim, "times": [0, 2]})
        assert not r.is_error and any(b.type == "image" for b in r.content)
        prompts = {p.name for p in (await c.list_prompts()).prompts}
        assert {"design", "field_code", "scoring", "refine_auto", "refine_feedback"} <= prompts


@pytest.mark.anyio
async def test_http_clients_are_isolated_and_token_required(http_server):
    url, token = http_server
    headers = {"Authorization": f"Bearer {token}"}
    r = httpx.post(url, json={"jsonrpc": "2.0", "id": 1, "method": "tools/list"}, timeout=10)
    assert r.status_code == 401
    # Two clients, two sessions: neither sees the other's scenes.
    def client(mode="legacy", extra=None):
        http = httpx.AsyncClient(headers={**headers, **(extra or {})}, timeout=120)
        return Client(streamable_http_client(url, http_client=http), mode=mode)

    async with client() as a, client() as b:
        ra = await a.call_tool("load_scene", {"path": "tabletop"})
        assert not ra.is_error, ra.content[0].text
        scene_a = result_json(ra)["scene_id"]
        assert result_json(await b.call_tool("list_scenes", {}))["scenes"] == []
        rb = await b.call_tool("describe_scene", {"scene_id": scene_a})
        assert rb.is_error and scene_a in rb.content[0].text
        assert [s["scene_id"] for s in result_json(await a.call_tool("list_scenes", {}))["scenes"]] == [scene_a]
    # Stateless 2026-07-28 clients: apart by X-Pvfx-Session, together on purpose with the same key.
    async with client("auto", {"X-Pvfx-Session": "alice"}) as a, client("auto", {"X-Pvfx-Session": "bob"}) as b:
        ra = await a.call_tool("load_scene", {"path": "tabletop"})
        assert not ra.is_error, ra.content[0].text
        scene_a = result_json(ra)["scene_id"]
        assert result_json(await b.call_tool("list_scenes", {}))["scenes"] == []
        assert (await b.call_tool("describe_scene", {"scene_id": scene_a})).is_error
        r = await a.call_tool("share_scene", {"scene_id": scene_a})
        assert result_json(r)["shared"] is True
        assert not (await b.call_tool("describe_scene", {"scene_id": scene_a})).is_error


def _inspector():
    path = os.environ.get("PVFX_INSPECTOR") or shutil.which("mcp-inspector")
    if not path:
        msg = "MCP Inspector CLI not installed (.ci/run installs it; set PVFX_INSPECTOR)"
        if os.environ.get("PVFX_REQUIRE_INSPECTOR") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    return path


def test_mcp_inspector_cli(workspace_dir, tmp_path):
    insp = _inspector()
    target = [sys.executable, *serve_args(workspace_dir, None)]
    env = {**os.environ, "HOME": str(tmp_path)}

    def call(*args):
        # A generous connect timeout: the server imports torch before it answers (slow on a busy machine).
        p = subprocess.run([insp, "--cli", "-q", "--format", "json", "--connect-timeout", "180000", *args, "--",
                            *target], capture_output=True, text=True, timeout=300, env=env)
        return p.returncode, p.stdout

    rc, out = call("--method", "tools/list", "--strict")  # the Inspector's schema portability lint
    assert rc == 0, out
    names = {t["name"] for t in json.loads(out)["result"]["tools"]}
    assert {"load_scene", "select_gaussians", "propose_phases", "set_field", "render_snapshots", "score"} <= names
    rc, out = call("--method", "tools/call", "--tool-name", "load_scene", "--tool-arg", "path=tabletop")
    assert rc == 0, out
    res = json.loads(out)["result"]
    assert res["content"][0]["type"] == "text" and json.loads(res["content"][0]["text"])["count"] > 50000
    assert any(c["type"] == "image" and c["mimeType"] == "image/jpeg" for c in res["content"])
    rc, out = call("--method", "tools/call", "--tool-name", "load_scene", "--tool-arg", "path=/nonexistent.ply")
    assert rc == 5 and "nonexistent" in out  # a tool error the model can read
    rc, out = call("--method", "prompts/get", "--prompt-name", "field_code")
    assert rc == 0 and "centers(t, xyz, ctx)" in out


@pytest.mark.anyio
@pytest.mark.parametrize("mode", ["legacy", "auto"])
async def test_http_resources_are_read_as_the_caller(http_server, mode):
    """Over HTTP a resource shows the caller's own objects, and nobody reads another client's render by id."""
    url, token = http_server

    def client(session):
        headers = {"Authorization": f"Bearer {token}"}
        if mode == "auto":  # stateless era: the client names its namespace
            headers["X-Pvfx-Session"] = session
        return Client(streamable_http_client(url, http_client=httpx.AsyncClient(headers=headers, timeout=120)),
                      mode=mode)

    async with client("alice") as a, client("bob") as b:
        scene_a = result_json(await a.call_tool("load_scene", {"path": "tabletop"}))["scene_id"]
        r = await a.call_tool("render_snapshots", {"scene_id": scene_a, "size": 96})
        assert not r.is_error, r.content[0].text
        mine = json.loads((await a.read_resource("pvfx://scenes")).contents[0].text)
        assert [s["scene_id"] for s in mine] == [scene_a]
        assert json.loads((await a.read_resource("pvfx://scenes?name=table")).contents[0].text) == mine
        assert json.loads((await a.read_resource("pvfx://scenes?name=nothing-like-it")).contents[0].text) == []
        render = (await a.read_resource(f"pvfx://render/{scene_a}/latest")).contents[0]
        assert render.mime_type == "image/jpeg" and base64.b64decode(render.blob)[:2] == b"\xff\xd8"
        assert json.loads((await a.read_resource(f"pvfx://scene/{scene_a}")).contents[0].text)["count"] > 50000

        assert json.loads((await b.read_resource("pvfx://scenes")).contents[0].text) == []
        for uri in (f"pvfx://render/{scene_a}/latest", f"pvfx://scene/{scene_a}"):
            with pytest.raises(MCPError) as err:
                await b.read_resource(uri)
            assert scene_a in str(err.value) and "unknown" in str(err.value)
        # Shared on purpose, it is readable.
        await a.call_tool("share_scene", {"scene_id": scene_a})
        assert [s["scene_id"] for s in json.loads((await b.read_resource("pvfx://scenes")).contents[0].text)] == [scene_a]
        assert (await b.read_resource(f"pvfx://render/{scene_a}/latest")).contents[0].blob
