"""export_animation on Ray through a real MCP client: the same video as in-process, progress, cancel.

The server's Studio renders MP4/GIF frames on the session's local Ray instance (tests/conftest.py:
local_ray); job_status(wait_s=...) reports progress notifications while it waits.
"""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest
from mcp import Client

from pvfx_mcp.server import build_server
from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace
from tests.server.common import RISE_AND_FADE, result_json, start_animation


@pytest.fixture
def ray_server(workspace_dir, local_ray):
    studios = []

    def factory():
        ws = Workspace(workspace_dir)
        studio = Studio(ws, policy=AllowedRoots.of([ws.root]), ray_frames=local_ray, close_ray_frames=False)
        studios.append(studio)
        return studio

    return build_server(factory), studios


async def _export(c, anim, **kw):
    seen = []

    async def on_progress(progress, total, message):
        seen.append((progress, total, message))

    job = result_json(await c.call_tool("export_animation", {"animation_id": anim, **kw}))
    for _ in range(8):  # 50 s a call (below clients' tool timeout); the machine may be loaded
        st = result_json(await c.call_tool("job_status", {"job_id": job["job_id"], "wait_s": 50},
                                           progress_callback=on_progress))
        if st["state"] not in ("queued", "running"):
            break
    return st, seen


async def _on_ray_then_in_process(c, studio, anim, **kw):
    """The same export on Ray and then in-process (the studio's Ray path turned off): both decoded videos."""
    on_ray, _ = await _export(c, anim, **kw)
    assert on_ray["state"] == "done" and on_ray["result"]["rendered_on"].startswith("ray"), on_ray
    studio.ray_frames = None
    here, _ = await _export(c, anim, **kw)
    assert here["state"] == "done" and here["result"]["rendered_on"] == "in-process"
    return iio.imread(on_ray["result"]["files"][0]), iio.imread(here["result"]["files"][0])


@pytest.mark.anyio
async def test_export_on_ray_is_the_in_process_video(ray_server):
    server, studios = ray_server
    async with Client(server) as c:
        _, _, anim = await start_animation(c, "ball")
        assert not (await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})).is_error
        kw = {"format": "mp4", "fps": 3, "width": 96, "height": 64, "camera": "orbit"}
        on_ray, seen = await _export(c, anim, **kw)
        assert on_ray["state"] == "done", on_ray
        assert on_ray["result"]["rendered_on"].startswith("ray local (1 node(s), 2 CPU(s)")
        assert seen and seen[-1][0] == seen[-1][1] == 13  # progress notifications up to the last frame
        assert [p for p, _, _ in seen] == sorted(p for p, _, _ in seen)

        studios[0].ray_frames = None  # the same export, in-process
        here, _ = await _export(c, anim, **kw)
        assert here["state"] == "done" and here["result"]["rendered_on"] == "in-process"
    a, b = iio.imread(on_ray["result"]["files"][0]), iio.imread(here["result"]["files"][0])
    assert a.shape == b.shape == (13, 64, 96, 3)
    assert np.array_equal(a, b)  # the same frames went into the same encoder
    assert np.abs(a[0].astype(int) - a[6]).mean() > 1  # the ball rises while the camera orbits


@pytest.mark.anyio
async def test_cancelling_an_export_on_ray(ray_server):
    server, _ = ray_server
    async with Client(server) as c:
        _, _, anim = await start_animation(c, "ball")
        await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})
        job = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "mp4", "fps": 24,
                                                                 "width": 128, "height": 128}))
        st = result_json(await c.call_tool("job_status", {"job_id": job["job_id"], "wait_s": 0.5}))
        assert st["state"] in ("queued", "running")
        st = result_json(await c.call_tool("job_status", {"job_id": job["job_id"], "cancel": True, "wait_s": 50}))
        assert st["state"] == "cancelled", st
        assert st["done"] < 97 and st["result"] is None
    # and the export's tasks stopped on the workers (the remaining ones were cancelled)
    psutil = pytest.importorskip("psutil")
    import time

    deadline, busy = time.monotonic() + 20, ["?"]
    while busy and time.monotonic() < deadline:
        busy = [p.pid for p in psutil.process_iter(["cmdline"]) if "ray::_chunk_task" in " ".join(p.info["cmdline"] or [])]
        time.sleep(0.2)
    assert not busy, f"Ray tasks still running after the cancel: {busy}"


@pytest.mark.anyio
async def test_an_unreachable_ray_address_fails_the_export_call_and_changes_nothing(workspace_dir):
    from pvfx_mcp.export.ray_frames import RayFrames

    def factory():
        ws = Workspace(workspace_dir)
        return Studio(ws, policy=AllowedRoots.of([ws.root]), ray_frames=RayFrames("127.0.0.1:1"))

    async with Client(build_server(factory)) as c:
        _, _, anim = await start_animation(c, "ball")
        await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})
        r = await c.call_tool("export_animation", {"animation_id": anim, "format": "mp4", "fps": 2})
        assert r.is_error
        text = r.content[0].text
        assert "Ray" in text and ("127.0.0.1:1" in text or "not installed" in text), text
        assert "internal error" not in text
        # bundles need no frames: they still export
        job = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "bundle"}))
        st = result_json(await c.call_tool("job_status", {"job_id": job["job_id"], "wait_s": 30}))
        assert st["state"] == "done"


@pytest.mark.anyio
async def test_serve_with_ray_local_over_stdio(workspace_dir):
    """`pvfx-mcp serve --ray local`: Ray starts at the first export (off the event loop), stdout stays the wire."""
    import os
    import sys

    from mcp import StdioServerParameters

    from tests.server.common import serve_args

    pytest.importorskip("ray")
    params = StdioServerParameters(command=sys.executable, args=serve_args(workspace_dir, None, "--ray", "local"),
                                   env={**os.environ, "PVFX_RAY_CPUS": "1"})
    async with Client(params) as c:
        _, _, anim = await start_animation(c, "ball")
        await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})
        job = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "gif", "fps": 1,
                                                                 "width": 64, "height": 64}))
        st = result_json(await c.call_tool("job_status", {"job_id": job["job_id"], "wait_s": 50}))
        for _ in range(3):
            if st["state"] not in ("queued", "running"):
                break
            st = result_json(await c.call_tool("job_status", {"job_id": job["job_id"], "wait_s": 50}))
        assert st["state"] == "done", st
        assert st["result"]["rendered_on"].startswith("ray local (1 node(s), 1 CPU(s)")
        assert st["result"]["frames"] == 5  # 4 s at 1 fps, both ends (the GIF merges the last, faded-out pair)
        assert iio.imread(st["result"]["files"][0], index=None).shape[1:] == (64, 64, 3)


@pytest.mark.anyio
async def test_two_tracks_reading_each_other_export_the_same_on_ray(ray_server, tmp_path):
    """Issue 12's ball and mug (the mug's code reads the ball's track through ctx.track_*): the cross-track
    ctx the server evaluates travels to the workers, and the video is the in-process one."""
    from tests.server.test_tracks_mcp import PHASES as ROLL_PHASES, ROLL, TIP_WHEN_HIT

    server, studios = ray_server
    async with Client(server) as c:
        scene = result_json(await c.call_tool("load_scene", {"path": "tabletop"}))["scene_id"]
        for name in ("ball", "mug"):
            await c.call_tool("select_gaussians", {"scene_id": scene, "label": name, "name": name, "preview": False})
        anim = result_json(await c.call_tool("propose_phases", {
            "scene_id": scene, "selection_id": "ball", "track": "ball", "duration": 4.0,
            "description": "the ball rolls into the mug, which tips over", "phases": ROLL_PHASES}))["animation_id"]
        r = await c.call_tool("propose_phases", {"animation_id": anim, "description": "", "track": "mug",
                                                 "selection_id": "mug", "reads": ["ball"]})
        assert not r.is_error, r.content[0].text
        for track, code in (("ball", ROLL), ("mug", TIP_WHEN_HIT)):
            r = await c.call_tool("set_field", {"animation_id": anim, "code": code, "track": track})
            assert not r.is_error, r.content[0].text
        kw = {"format": "mp4", "fps": 2, "width": 128, "height": 96}
        a, b = await _on_ray_then_in_process(c, studios[0], anim, **kw)
    assert a.shape == b.shape == (9, 96, 128, 3) and np.array_equal(a, b)
    assert np.abs(a[-1].astype(int) - a[0]).mean() > 1  # the ball rolled and the mug tipped
    from PIL import Image

    Image.fromarray(np.concatenate(list(a[::2]), axis=1)).save(tmp_path / "ball_and_mug_on_ray.png")


@pytest.mark.anyio
async def test_particles_and_several_tracks_export_the_same_on_ray(ray_server, tmp_path):
    """Issue 13's smoke (an emitter track: the count changes every frame) from the mug while the mug rises
    and fades and the ball spins (two selection tracks): the video on Ray is the in-process one."""
    from tests.server.common import SPIN
    from tests.server.test_emitters import PHASES as SMOKE_PHASES, example

    server, studios = ray_server
    async with Client(server) as c:
        scene = result_json(await c.call_tool("load_scene", {"path": "tabletop"}))["scene_id"]
        for name in ("ball", "mug"):
            await c.call_tool("select_gaussians", {"scene_id": scene, "label": name, "name": name, "preview": False})
        anim = result_json(await c.call_tool("propose_phases", {
            "scene_id": scene, "selection_id": "mug", "description": "the mug steams", "phases": SMOKE_PHASES}))[
            "animation_id"]
        for track, kind, sel in (("smoke", "emitter", "mug"), ("ball", "selection", "ball")):
            r = await c.call_tool("propose_phases", {"animation_id": anim, "description": track, "track": track,
                                                     "track_kind": kind, "selection_id": sel})
            assert not r.is_error, r.content[0].text
        for track, code in ((None, RISE_AND_FADE), ("smoke", example("smoke_mug")), ("ball", SPIN)):
            r = await c.call_tool("set_field", {"animation_id": anim, "code": code, **({"track": track} if track else {})})
            assert not r.is_error, r.content[0].text
        kw = {"format": "mp4", "fps": 2, "width": 128, "height": 96, "camera": "orbit"}
        a, b = await _on_ray_then_in_process(c, studios[0], anim, **kw)
    assert a.shape == b.shape == (9, 96, 128, 3) and np.array_equal(a, b)
    from PIL import Image

    Image.fromarray(np.concatenate(list(a[::2]), axis=1)).save(tmp_path / "smoke_on_ray.png")
