"""Faults: a field worker killed mid-sample, a full disk during a save, the server SIGKILLed during an export.

Each time: nothing acknowledged is lost, nothing half-written is read back, and the next call works.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import sys
import time
from pathlib import Path

import anyio
import psutil
import pytest
from mcp import Client, StdioServerParameters

from pvfx_mcp.workspace import atomic
from pvfx_mcp.workspace.atomic import is_temp_name
from tests.server.common import RISE_AND_FADE, SPIN, error_text, result_json, serve_args, start_animation

# A few seconds of CPU per time sample on the ball (4,848 Gaussians): long enough to be caught mid-sample
# (the test's studio allows 120 s a sample, so a loaded machine does not turn it into a timeout).
SLOW = """\
def centers(t, xyz, ctx):
    out = xyz.copy()
    for i in range(4096):
        for j in range(16):
            out = out + np.sin(out) * 0.0
    return out
"""


def field_workers() -> list[psutil.Process]:
    me = psutil.Process()
    return [p for p in me.children(recursive=True) if "pvfx_mcp.executor.worker_main" in " ".join(p.cmdline())]


async def kill_the_busy_worker(timeout: float = 120.0) -> int:
    """SIGKILL the field worker that is burning CPU (the one evaluating a sample; the spare idles);
    returns its pid."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        workers = field_workers()
        before = {p.pid: sum(p.cpu_times()[:2]) for p in workers}
        await anyio.sleep(0.5)
        gains = []
        for p in workers:
            try:
                gains.append((sum(p.cpu_times()[:2]) - before[p.pid], p))
            except psutil.NoSuchProcess:
                continue
        if gains and max(g for g, _ in gains) > 0.02:
            busy = max(gains, key=lambda gp: gp[0])[1]
            busy.send_signal(signal.SIGKILL)
            return busy.pid
    raise AssertionError("no busy field worker found")


@pytest.mark.anyio
async def test_field_worker_killed_mid_sample(workspace_dir):
    from pvfx_mcp.server import build_server
    from pvfx_mcp.studio import Studio
    from pvfx_mcp.workspace import AllowedRoots, Workspace

    server = build_server(lambda: Studio(Workspace(workspace_dir), policy=AllowedRoots.of([workspace_dir]),
                                         field_timeout_s=120.0))
    async with Client(server) as c:
        _, _, anim = await start_animation(c, "ball")
        assert not (await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})).is_error
        results = {}

        async def slow_call():
            results["slow"] = await c.call_tool("set_field", {"animation_id": anim, "code": SLOW})

        async with anyio.create_task_group() as tg:
            tg.start_soon(slow_call)
            results["killed"] = await kill_the_busy_worker()
        text = error_text(results["slow"])
        assert "worker" in text and "internal error" not in text, text
        assert not psutil.pid_exists(results["killed"]) or \
            psutil.Process(results["killed"]).status() == psutil.STATUS_ZOMBIE
        versions = result_json(await c.call_tool("list_versions", {"animation_id": anim}))["versions"]
        assert [v["version"] for v in versions] == [1]  # the acknowledged version stands, nothing half-stored
        r = await c.call_tool("set_field", {"animation_id": anim, "code": SPIN})  # the next call works
        assert not r.is_error and result_json(r)["version"] == 2, r.content[0].text


class DiskFull:
    """Files opened for writing by the atomic writer fail with ENOSPC after half of the data."""

    def __init__(self):
        self.hits = 0

    def __call__(self, path, mode="r", *args, **kwargs):
        fh = open(path, mode, *args, **kwargs)
        if "w" not in mode:
            return fh
        outer = self

        class Full:
            def __enter__(self):
                return self

            def __exit__(self, *exc):
                fh.close()

            def write(self, data):
                outer.hits += 1
                fh.write(data[: len(data) // 2])
                fh.flush()
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

            def __getattr__(self, name):
                return getattr(fh, name)

        return Full()


def files_under(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.anyio
async def test_full_disk_during_a_save(make_server, workspace_dir, monkeypatch):
    async with Client(make_server()) as c:
        scene, sel, anim = await start_animation(c, "ball")
        assert not (await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})).is_error
        await c.call_tool("score", {"animation_id": anim, "hypothesis": "A", "score": 40})
        before = result_json(await c.call_tool("describe_animation", {"animation_id": anim}))
        disk_before = files_under(workspace_dir / "animations")

        full = DiskFull()
        monkeypatch.setattr(atomic, "open", full, raising=False)  # the atomic writer's own `open`
        calls = [("score", {"animation_id": anim, "hypothesis": "A", "score": 90}),
                 ("set_field", {"animation_id": anim, "code": SPIN, "hypothesis": "B"}),
                 ("revert_version", {"animation_id": anim, "hypothesis": "A", "version": 1}),
                 ("load_scene", {"path": "tabletop"}),
                 ("select_gaussians", {"scene_id": scene, "label": "mug", "preview": False}),
                 ("share_scene", {"scene_id": scene})]
        for name, args in calls:
            text = error_text(await c.call_tool(name, args))
            assert "No space left on device" in text and "nothing was changed" in text, (name, text)
        assert full.hits >= len(calls)

        # Nothing acknowledged changed, in memory or on disk, and no half-written file is left.
        assert result_json(await c.call_tool("describe_animation", {"animation_id": anim})) == before
        assert files_under(workspace_dir / "animations") == disk_before
        assert not [p for p in workspace_dir.rglob("*") if is_temp_name(p.name)]
        scenes = result_json(await c.call_tool("list_scenes", {}))["scenes"]
        assert [s["scene_id"] for s in scenes] == [scene] and scenes[0]["shared"] is False
        assert scenes[0]["selections"] == [sel]

        monkeypatch.undo()  # space again: the next call works
        r = await c.call_tool("score", {"animation_id": anim, "hypothesis": "A", "score": 90})
        assert not r.is_error and result_json(r)["ranking"][0]["score"] == 90
    async with Client(make_server()) as c:  # and a restart reads back exactly what was acknowledged
        desc = result_json(await c.call_tool("describe_animation", {"animation_id": anim}))
        assert desc["hypotheses"] == {"A": {"current": 1, "versions": 1, "latest_score": 90}}


def _server_pids(marker: str) -> list[int]:
    return [p.pid for p in psutil.process_iter(["cmdline"])
            if p.info["cmdline"] and marker in " ".join(p.info["cmdline"]) and "serve" in p.info["cmdline"]]


async def _wait_job(c, job_id: str, until, timeout: float = 240.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        st = result_json(await c.call_tool("job_status", {"job_id": job_id}))
        if until(st):
            return st
        await anyio.sleep(0.2)
    raise AssertionError(f"job {job_id} never got there: {st}")


@pytest.mark.anyio
async def test_server_killed_during_an_export(tmp_path):
    import imageio.v3 as iio

    ws = tmp_path / "ws-export-kill"
    params = StdioServerParameters(command=sys.executable, args=serve_args(ws, None), env={**os.environ})
    killed = False
    try:
        async with Client(params) as c:
            scene, sel, anim = await start_animation(c, "ball")
            assert not (await c.call_tool("set_field", {"animation_id": anim, "code": RISE_AND_FADE})).is_error
            await c.call_tool("score", {"animation_id": anim, "hypothesis": "A", "score": 70})
            bundle = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "bundle"}))
            done = await _wait_job(c, bundle["job_id"], lambda s: s["state"] == "done")
            video = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "mp4",
                                                                         "fps": 30, "width": 256, "height": 256}))
            running = await _wait_job(c, video["job_id"], lambda s: s["state"] == "running" and s["done"] >= 3)
            assert running["done"] < running["total"]
            killed = True
            for pid in _server_pids(str(ws)):
                os.kill(pid, signal.SIGKILL)
            await anyio.sleep(0.3)
    except BaseException:
        if not killed:
            raise

    out_dir = Path(video["output_dir"])
    left = {p.name for p in out_dir.iterdir() if not is_temp_name(p.name)}
    assert left == {Path(done["result"]["files"][0]).name}  # the bundle; no mp4 half-written under its name
    async with Client(params) as c:
        st = result_json(await c.call_tool("job_status", {"job_id": video["job_id"]}))
        assert st["state"] == "interrupted" and st["result"] == {"files": [], "complete": False}, st
        assert "interrupted" in st["message"] and "export again" in st["message"]
        assert result_json(await c.call_tool("job_status", {"job_id": bundle["job_id"]}))["result"] == done["result"]
        desc = result_json(await c.call_tool("describe_animation", {"animation_id": anim}))
        assert desc["hypotheses"]["A"]["latest_score"] == 70
        again = result_json(await c.call_tool("export_animation", {"animation_id": anim, "format": "mp4",
                                                                     "fps": 4, "width": 128, "height": 128}))
        st = await _wait_job(c, again["job_id"], lambda s: s["state"] in ("done", "failed"))
        assert st["state"] == "done", st
        frames = iio.imread(st["result"]["files"][0])
        assert frames.shape[0] == st["result"]["frames"] and frames.mean() > 5
    records = [json.loads(p.read_text()) for p in (ws / "jobs").glob("*.json")]
    assert {r["state"] for r in records} == {"done", "interrupted"}
