"""Soak: 8 benign HTTP sessions (load, select, set_field, render, score, export) and 1 hostile one
(a stream of bad fields) against one `pvfx-mcp serve --http` on loopback, for PVFX_SOAK_S seconds
(default 300). No benign call may fail, every hostile one gets a clear refusal, and the memory of the
process tree (server plus field workers and encoders) may not grow more than 10% from the first to the
last minute. It stops by itself; it prints its figures.

Memory is the resident set of the server and all its children, sampled every second. "The first minute"
starts once every session has finished one round (imports, worker start-up and the scene cache filling
are warm-up, not growth); it needs PVFX_SOAK_S >= 180 to be apart from the last minute.
"""

from __future__ import annotations

import os
import socket
import statistics
import subprocess
import sys
import threading
import time

import anyio
import httpx2 as httpx
import psutil
import pytest
from mcp import Client
from mcp.client.streamable_http import streamable_http_client

from tests.server.common import PHASES, RISE_AND_FADE, SPIN, free_port, result_json, serve_args

DURATION_S = float(os.environ.get("PVFX_SOAK_S", "300"))
BENIGN = 8
MAX_GROWTH = 0.10
LABELS = ["ball", "vase", "mug", "bulldozer"]
HOSTILE = [
    "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    for i in range(4096):\n        for j in range(4096):\n"
    "            out = out + 0.0\n    return out\n",  # runs past the per-sample deadline
    "def centers(t, xyz, ctx):\n    a = np.ones(60000000)\n    b = a + a\n    c = b + a\n    d = c + b\n"
    "    e = d + c\n    f = e + d\n    return xyz + f[0]\n",  # ~3 GB of temporaries: the address-space cap
    "import os\ndef centers(t, xyz, ctx):\n    return xyz\n",
    "def centers(t, xyz, ctx):\n    return xyz.__class__\n",
    "def centers(t, xyz, ctx):\n    return xyz / 0.0 * 0.0\n",  # NaN results
    "def colors(t, rgb, ctx):\n    return rgb[:, :2]\n",  # wrong shape
    "def centers(t, xyz, ctx):\n    return np.zeros(10**12)\n",
]


class Memory(threading.Thread):
    """Samples the RSS of a process and all its descendants once a second."""

    def __init__(self, pid: int):
        super().__init__(daemon=True)
        self.root = psutil.Process(pid)
        self.samples: list[tuple[float, int]] = []  # (time, RSS of the tree)
        self.server: list[tuple[float, int]] = []  # (time, RSS of the server alone)
        self.stop = threading.Event()

    def run(self):
        while not self.stop.is_set():
            total = 0
            try:
                own = self.root.memory_info().rss
                for p in [self.root, *self.root.children(recursive=True)]:
                    try:
                        total += p.memory_info().rss
                    except (psutil.NoSuchProcess, psutil.AccessDenied):
                        pass
            except psutil.NoSuchProcess:
                return
            now = time.monotonic()
            self.samples.append((now, total))
            self.server.append((now, own))
            self.stop.wait(1.0)

    def between(self, t0: float, t1: float, which: str = "samples") -> list[int]:
        return [m for t, m in getattr(self, which) if t0 <= t < t1]


@pytest.fixture
def soak_server(tmp_path):
    port, token = free_port(), "soak-token"
    # The scene cache must be full before the first minute starts, as the module doc says: each round loads
    # the built-in tabletop as a new scene (about 3.2 MiB of Gaussians each), and warm-up ends after 8-16
    # loads. 64 MB held about 20 and kept filling into the first minute (growth up to +11% from that alone).
    env = {**os.environ, "PVFX_SCENE_MEMORY_MB": "16"}
    proc = subprocess.Popen([sys.executable, *serve_args(tmp_path / "ws", None, "--http", "--port", str(port),
                                                         "--token", token)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                break
        except OSError:
            assert proc.poll() is None, "the server did not start"
            time.sleep(0.2)
    yield proc, f"http://127.0.0.1:{port}/mcp", token
    proc.terminate()
    try:
        proc.wait(15)
    except subprocess.TimeoutExpired:
        proc.kill()


@pytest.mark.anyio
async def test_soak(soak_server, capsys):
    proc, url, token = soak_server
    memory = Memory(proc.pid)
    memory.start()
    start = time.monotonic()
    end = start + DURATION_S
    failures: list[str] = []
    rounds = [0] * BENIGN
    counts = {"benign calls": 0, "hostile fields": 0}
    round_times: list[float] = []

    def client(i: int, mode: str):
        headers = {"Authorization": f"Bearer {token}"}
        if mode == "auto":
            headers["X-Pvfx-Session"] = f"soak-{i}"
        return Client(streamable_http_client(url, http_client=httpx.AsyncClient(headers=headers, timeout=300)),
                      mode=mode)

    async def benign(i: int):
        async with client(i, "legacy" if i % 2 else "auto") as c:
            async def call(name, args):
                counts["benign calls"] += 1
                r = await c.call_tool(name, args)
                if r.is_error:
                    failures.append(f"session {i} {name}: {r.content[0].text[:300]}")
                    raise RuntimeError(name)
                return result_json(r)

            while time.monotonic() < end:
                scene = (await call("load_scene", {"path": "tabletop"}))["scene_id"]
                sel = (await call("select_gaussians", {"scene_id": scene, "label": LABELS[i % len(LABELS)],
                                                       "preview": False}))["selection_id"]
                anim = (await call("propose_phases", {"scene_id": scene, "selection_id": sel,
                                                      "description": "rise", "phases": PHASES}))["animation_id"]
                await call("set_field", {"animation_id": anim, "code": RISE_AND_FADE if rounds[i] % 2 else SPIN})
                await call("render_snapshots", {"animation_id": anim, "times": [0, 2], "size": 96})
                await call("score", {"animation_id": anim, "hypothesis": "A", "score": 50 + rounds[i] % 50})
                fmt = "gif" if rounds[i] % 2 else "bundle"
                job = (await call("export_animation", {"animation_id": anim, "format": fmt, "fps": 2,
                                                       "width": 64, "height": 64}))["job_id"]
                while (st := await call("job_status", {"job_id": job}))["state"] not in ("done", "failed",
                                                                                         "cancelled"):
                    await anyio.sleep(0.5)
                if st["state"] != "done":
                    failures.append(f"session {i} export {fmt}: {st}")
                    raise RuntimeError("export")
                rounds[i] += 1
                if rounds[i] == 1:
                    round_times.append(time.monotonic())

    async def hostile():
        async with client(99, "auto") as c:
            scene = result_json(await c.call_tool("load_scene", {"path": "tabletop"}))["scene_id"]
            sel = result_json(await c.call_tool("select_gaussians", {"scene_id": scene, "all": True,
                                                                     "preview": False}))["selection_id"]
            anim = result_json(await c.call_tool("propose_phases", {"scene_id": scene, "selection_id": sel,
                                                                    "description": "x", "phases": PHASES}))
            k = 0
            while time.monotonic() < end:
                code = HOSTILE[k % len(HOSTILE)]
                r = await c.call_tool("set_field", {"animation_id": anim["animation_id"], "code": code})
                counts["hostile fields"] += 1
                text = r.content[0].text
                if not r.is_error or "internal error" in text or "Traceback" in text:
                    failures.append(f"hostile field {k % len(HOSTILE)}: {text[:300]}")
                k += 1

    async def run_all():
        async with anyio.create_task_group() as tg:
            for i in range(BENIGN):
                tg.start_soon(guarded, benign, i)
            tg.start_soon(guarded, hostile)

    async def guarded(fn, *args):
        try:
            await fn(*args)
        except RuntimeError:
            pass  # recorded in failures
        except Exception as exc:  # noqa: BLE001 - a transport failure is a failure too
            failures.append(f"{fn.__name__}{args}: {type(exc).__name__}: {exc}"[:400])

    await run_all()
    finished = time.monotonic()
    memory.stop.set()
    memory.join(5)
    assert proc.poll() is None, "the server died"

    mib = 2**20

    def med(values):
        return statistics.median(values) / mib if values else float("nan")
    warm = round_times[-1] if len(round_times) == BENIGN else start
    first = memory.between(warm, warm + 60)
    last = memory.between(finished - 60, finished + 1)
    peak = max(m for _, m in memory.samples)
    final = memory.samples[-1][1]
    growth = statistics.median(last) / statistics.median(first) - 1 if first and last else float("nan")
    report = (f"soak {finished - start:.0f} s: {BENIGN} benign sessions, {sum(rounds)} rounds "
              f"({counts['benign calls']} calls), 1 hostile session ({counts['hostile fields']} fields); "
              f"{len(failures)} failures; warm-up {warm - start:.0f} s\n"
              f"  RSS of server + workers: peak {peak / mib:.0f} MiB, final {final / mib:.0f} MiB; "
              f"median first minute {statistics.median(first) / mib if first else float('nan'):.0f} MiB, "
              f"last minute {statistics.median(last) / mib if last else float('nan'):.0f} MiB, "
              f"growth {growth * 100:+.1f}%\n"
              f"  the server alone: median first minute {med(memory.between(warm, warm + 60, 'server')):.0f} MiB, "
              f"last minute {med(memory.between(finished - 60, finished + 1, 'server')):.0f} MiB, "
              f"final {memory.server[-1][1] / mib:.0f} MiB")
    with capsys.disabled():
        print("\n" + report)
    assert not failures, failures[:10]
    assert all(r >= 1 for r in rounds), rounds
    if DURATION_S >= 180:
        assert growth <= MAX_GROWTH, report
