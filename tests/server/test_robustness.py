"""Bad input never crashes the server; acknowledged work survives a killed server."""

from __future__ import annotations

import math
import os
import random
import signal
import sys
import time
from pathlib import Path

import pytest
from mcp import Client, MCPError, StdioServerParameters

from tests.server.common import PHASES, RISE_AND_FADE, result_json, serve_args, start_animation

NASTY = [None, 0, -1, 10**18, -(10**18), 1e308, float("nan"), float("inf"), "", "x" * 100_000, "../../etc/passwd",
         "scn_nope", "\x00", [], [1, 2], [float("nan")] * 3, {}, {"a": 1}, True, "tabletop", "A", 3.5, [[1]]]


def random_args(rng: random.Random, schema: dict, known: list[str]) -> dict:
    args = {}
    for name, prop in (schema.get("properties") or {}).items():
        roll = rng.random()
        if roll < 0.25:
            continue  # missing (required ones then fail validation)
        if roll < 0.5 and known:
            args[name] = rng.choice(known)
        else:
            args[name] = rng.choice(NASTY)
    if rng.random() < 0.1:
        args["unexpected_" + str(rng.randrange(100))] = rng.choice(NASTY)
    return args


def _sanitize(v):
    # JSON cannot carry NaN/Inf through every transport; send them as the strings clients produce.
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if isinstance(v, list):
        return [_sanitize(x) for x in v]
    return v


@pytest.mark.anyio
async def test_fuzz_tool_calls(make_server):
    rng = random.Random(1234)
    async with Client(make_server()) as c:
        tools = (await c.list_tools()).tools
        r = await c.call_tool("load_scene", {"path": "tabletop"})
        known = [result_json(r)["scene_id"]]
        r = await c.call_tool("select_gaussians", {"scene_id": known[0], "label": "ball", "preview": False})
        known.append(result_json(r)["selection_id"])
        r = await c.call_tool("propose_phases", {"scene_id": known[0], "selection_id": known[1],
                                                 "description": "rise", "phases": PHASES})
        known.append(result_json(r)["animation_id"])
        results = {"ok": 0, "tool_error": 0, "protocol_error": 0}
        for i in range(300):
            tool = rng.choice(tools)
            if tool.name in ("export_animation",):  # jobs run in the background; covered elsewhere
                continue
            args = {k: _sanitize(v) for k, v in random_args(rng, tool.input_schema, known).items()}
            if "size" in args:
                args["size"] = 128
            try:
                res = await c.call_tool(tool.name, args)
            except MCPError:
                results["protocol_error"] += 1
                continue
            results["tool_error" if res.is_error else "ok"] += 1
            if res.is_error:
                text = res.content[0].text
                assert "Traceback" not in text and "internal error" not in text, (tool.name, args, text)
        assert results["tool_error"] > 100
        # Still serving, state intact.
        r = await c.call_tool("list_scenes", {})
        assert known[0] in [s["scene_id"] for s in result_json(r)["scenes"]]


def _pids_with(marker: str) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if marker in (d / "cmdline").read_bytes().decode(errors="replace"):
                    out.append(int(d.name))
            except OSError:
                pass
    return out


@pytest.mark.anyio
async def test_killed_server_comes_back_with_acknowledged_work(tmp_path):
    ws = tmp_path / "ws-kill-test"
    params = StdioServerParameters(command=sys.executable, args=serve_args(ws, None), env={**os.environ})
    killed = False
    try:
        async with Client(params) as c:
            scene, sel, anim = await start_animation(c, "vase")
            r = await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})
            assert not r.is_error
            await c.call_tool("score", {"animation_id": anim, "hypothesis": "A", "score": 70})
            pids = [p for p in _pids_with(str(ws)) if p != os.getpid()]
            assert pids, "server process not found"
            killed = True
            for p in pids:
                os.kill(p, signal.SIGKILL)
            time.sleep(0.3)
    except BaseException:
        if not killed:
            raise  # a failure before the kill is a real failure
        # after the kill the client sees its server die: that is the point
    async with Client(params) as c:
        scenes = result_json(await c.call_tool("list_scenes", {}))["scenes"]
        assert [s["scene_id"] for s in scenes] == [scene]
        desc = result_json(await c.call_tool("describe_animation", {"animation_id": anim}))
        assert desc["hypotheses"]["A"]["latest_score"] == 70 and desc["best"] == "A"
        r = await c.call_tool("render_snapshots", {"animation_id": anim, "times": [1.0], "size": 128})
        assert not r.is_error, r.content[0].text


@pytest.mark.anyio
async def test_concurrent_calls_are_safe(make_server):
    import anyio

    async with Client(make_server()) as c:
        scene, sel, anim = await start_animation(c, "ball")
        results = []

        async def one(i):
            code = RISE_AND_FADE.replace("0.5 *", f"0.{i + 1} *")
            results.append(await c.call_tool("set_field", {"animation_id": anim, "code": code, "hypothesis": "A"}))

        async def render():
            results.append(await c.call_tool("render_snapshots", {"scene_id": scene, "size": 96}))

        async with anyio.create_task_group() as tg:
            for i in range(6):
                tg.start_soon(one, i)
            tg.start_soon(render)
        assert not any(r.is_error for r in results), [r.content[0].text for r in results if r.is_error]
        versions = result_json(await c.call_tool("list_versions", {"animation_id": anim, "hypothesis": "A"}))
        assert sorted(v["version"] for v in versions["versions"]) == [1, 2, 3, 4, 5, 6]
