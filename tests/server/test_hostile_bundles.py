"""Every hostile bundle is refused with a clear error in < 10 s, with the server under 1.5 GB, and the server
goes on working. Driven over stdio against a real `pvfx-mcp serve` process."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest
from mcp import Client, StdioServerParameters

from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace
from tests.export.hostile_bundles import make_all
from tests.server.common import RISE_AND_FADE, result_json, serve_args
from tests.studio.conftest import start

MAX_SECONDS = 10.0
MAX_PEAK_RSS = 1.5 * 2**30


def server_pid(marker: str) -> int:
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) != os.getpid():
            try:
                cmd = (d / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if marker.encode() in cmd and b"serve" in cmd:
                return int(d.name)
    raise AssertionError("server process not found")


def peak_rss(pid: int) -> int:
    """The process's high-water mark of resident memory (VmHWM), in bytes."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    raise AssertionError("no VmHWM")


def valid_bundle(tmp: Path) -> bytes:
    studio = Studio(Workspace(tmp / "maker"), policy=AllowedRoots.of([tmp]))
    try:
        _, _, anim = start(studio, code=RISE_AND_FADE)
        job = studio.export(anim, format="bundle")["job_id"]
        return Path(studio.jobs.wait(job, 60)["result"]["files"][0]).read_bytes()
    finally:
        studio.close()


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads peak memory from /proc (Linux)")
@pytest.mark.anyio
async def test_hostile_bundles_are_refused_quickly_and_cheaply(tmp_path):
    valid = valid_bundle(tmp_path)
    folder = tmp_path / "bundles"
    cases = make_all(folder, valid)
    (folder / "good.pvfx.zip").write_bytes(valid)
    ws = tmp_path / "ws-hostile"
    params = StdioServerParameters(command=sys.executable, args=serve_args(ws, folder), env={**os.environ})
    slowest = (0.0, "")
    async with Client(params) as c:
        pid = server_pid(str(ws))
        for name, (path, words) in cases.items():
            t0 = time.perf_counter()
            r = await c.call_tool("import_bundle", {"path": str(path)})
            took = time.perf_counter() - t0
            slowest = max(slowest, (took, name))
            text = r.content[0].text
            assert r.is_error, (name, text[:300])
            assert "internal error" not in text and "Traceback" not in text, (name, text)
            for w in words:
                assert w in text, (name, w, text)
            assert took < MAX_SECONDS, (name, took)
        peak = peak_rss(pid)
        # Nothing was half-imported, and the server still works.
        assert result_json(await c.call_tool("list_animations", {}))["animations"] == []
        r = await c.call_tool("import_bundle", {"path": str(folder / "good.pvfx.zip")})
        assert not r.is_error, r.content[0].text
        assert result_json(r)["hypotheses"]["A"]["versions"] == 1
    print(f"\n{len(cases)} hostile bundles: slowest {slowest[0]:.2f} s ({slowest[1]}), "
          f"server peak RSS {peak / 2**20:.0f} MiB")
    assert peak < MAX_PEAK_RSS
