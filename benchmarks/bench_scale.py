"""Issue 10 at real-scene scale: tool calls through the official MCP client, stage by stage, against the targets.

    python benchmarks/bench_scale.py [--scenes plant,500k,3m] [--repeats 2] [--skip-peer] [--skip-session]

Scenes: plant.ply (113k, real capture), playbot_lod0 (500k, SH 2) and a 3M scene made by
../shared/tools/tile_ply.py (6 playbot tiles) under /tmp (never in the repository).

For each scene:
  1. a session against `pvfx-mcp serve` over stdio (the SDK's client, a separate server process):
     every tool call timed, the peak memory of the server and its field workers summed (PSS, so
     shared input segments count once), the first render of the session against later ones;
  2. the 16-cell sheet (2 hypotheses x 2 views x 4 times at 256 px, every Gaussian selected and
     moving, each call at times never rendered before): median of the warm calls, for a rigid sway
     (one affine map) and a bend (per-Gaussian Jacobians), and for a one-object selection;
  3. in process, the same sheet stage by stage, and load_scene stage by stage;
then (on plant, ``--skip-concurrency`` leaves it out) two sessions against one `pvfx-mcp serve --http` process
(one field-worker pool, the fair scheduler between sessions): a 16-cell sheet of session A alone against A
and B at once (target <= 1.3x), and session A's calls (a sheet + a set_field) alone against the same calls
while a third session renders a field that takes ~1 s a sample (target <= 1.2x);
then the renderer against the peer (benchmarks/bench_render.py) in the same run.
The machines are shared: the load average is printed beside the numbers.
"""

from __future__ import annotations

import pvfx_mcp  # noqa: F401  (first: its thread-pool settings must precede numpy and torch, as in the server)

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import anyio
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
SCENES = SHARED / "data" / "scenes"
TILED = Path(tempfile.gettempdir()) / "pvfx_bench_playbot_3m.ply"

SHEET_TARGET = {"plant": 3.0, "500k": 6.0, "3m": 10.0}
CALL_LIMIT_S = 30.0
LOAD_TARGET_3M = 15.0
MEMORY_TARGET_GB = 4.0

SWAY = """
def centers(t, xyz, ctx):
    # the whole capture sways about the middle of its base: one rotation per frame
    a = {amp} * np.sin(2.0 * np.pi * t / ctx.duration)
    px, pz = ctx.center[0], ctx.bbox_min[2]
    dx, dz = xyz[:, 0] - px, xyz[:, 2] - pz
    out = xyz.copy()
    out[:, 0] = px + np.cos(a) * dx + np.sin(a) * dz
    out[:, 2] = pz - np.sin(a) * dx + np.cos(a) * dz
    return out

def colors(t, rgb, ctx):
    return lerp(rgb, {tint}, 0.5 * smoothstep(0.0, ctx.duration, t))
"""
BEND = """
def centers(t, xyz, ctx):
    # bends over, more the higher up: a different Jacobian at every height
    h = (xyz[:, 2] - ctx.bbox_min[2]) / ctx.extent[2]
    out = xyz.copy()
    out[:, 0] += {amp} * np.sin(2.0 * np.pi * t / ctx.duration) * ctx.extent[2] * h * h
    return out
"""
PHASES = [{"start": 0.0, "end": 4.0, "title": "sway", "centers": "sway about the base"}]
SHEET_TIMES = ([0.1, 1.1, 2.1, 3.1], [0.35, 1.35, 2.35, 3.35], [0.6, 1.6, 2.6, 3.6], [0.85, 1.85, 2.85, 3.85])


def load_average() -> str:
    return "load %.1f %.1f %.1f" % os.getloadavg()


# ---- memory of the server and its workers -------------------------------------------------------------------

def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
                if int(fields[1]) == pid:
                    out.append(int(d))
            except (OSError, IndexError, ValueError):
                pass
    return out


def _pss_kb(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            for line in f:
                if line.startswith("Pss:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def tree_cpu_s(pids: list[int]) -> float:
    """User + system CPU seconds of these live processes (workers stay alive, so they are counted here)."""
    total = 0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])
        except (OSError, IndexError, ValueError):
            pass
    return total / os.sysconf("SC_CLK_TCK")


class TreeMemory:
    """Samples the summed PSS of a process and all its descendants (psutil is not a dependency here)."""

    def __init__(self, root_pid: int, every_s: float = 0.25):
        self.root, self.every = root_pid, every_s
        self.peak_kb = 0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def _tree(self) -> list[int]:
        todo, seen = [self.root], []
        while todo:
            p = todo.pop()
            seen.append(p)
            todo.extend(_children(p))
        return seen

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak_kb = max(self.peak_kb, sum(_pss_kb(p) for p in self._tree()))
            self._stop.wait(self.every)

    def __enter__(self):
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()


def _server_pid() -> int | None:
    for p in _children(os.getpid()):
        try:
            with open(f"/proc/{p}/cmdline", "rb") as f:
                cmd = f.read()
                if b"pvfx_mcp" in cmd and b"serve" in cmd:
                    return p
        except OSError:
            pass
    return None


# ---- one session through the official client -------------------------------------------------------------------

async def session(scene_path: Path, label: str, repeats: int, workspace: Path, kinds=("sway", "bend")) -> dict:
    from mcp import Client, StdioServerParameters

    params = StdioServerParameters(command=sys.executable,
                                   args=["-m", "pvfx_mcp", "serve", "--workspace", str(workspace),
                                         "--allow-root", str(scene_path.parent)], env={**os.environ})
    calls: list[tuple[str, float]] = []
    res: dict = {"calls": calls}

    async with Client(params) as c:
        mem = TreeMemory(_server_pid() or os.getpid())
        cpu = res["cpu"] = {}  # CPU seconds of the server and its workers per call: the machine's load aside

        async def call(name, args, key=None):
            c0 = tree_cpu_s(mem._tree())
            t0 = time.perf_counter()
            r = await c.call_tool(name, args)
            dt = time.perf_counter() - t0
            if r.is_error:
                raise RuntimeError(f"{name}: {r.content[0].text}")
            calls.append((key or name, dt))
            cpu.setdefault(key or name, []).append(tree_cpu_s(mem._tree()) - c0)
            return json.loads(r.content[0].text), dt

        with mem:
            scene, res["load_s"] = await call("load_scene", {"path": str(scene_path)})
            sid = scene["scene_id"]
            sel, res["select_all_s"] = await call("select_gaussians", {"scene_id": sid, "all": True},
                                                  "select_gaussians all")
            _, res["find_objects_s"] = await call("find_objects", {"scene_id": sid})
            _, res["scene_sheet_s"] = await call("render_snapshots", {"scene_id": sid,
                                                                      "views": ["front", "left", "top"]},
                                                 "render_snapshots scene")
            for kind, src in [k for k in (("sway", SWAY), ("bend", BEND)) if k[0] in kinds]:
                anim, _ = await call("propose_phases", {"scene_id": sid, "selection_id": sel["selection_id"],
                                                        "description": f"the whole capture: {kind}",
                                                        "phases": PHASES})
                aid = anim["animation_id"]
                await call("set_field", {"animation_id": aid, "hypothesis": "A",
                                         "code": src.format(amp=0.2, tint="[1.0, 0.8, 0.2]")})
                await call("set_field", {"animation_id": aid, "hypothesis": "B",
                                         "code": src.format(amp=0.35, tint="[0.2, 0.5, 1.0]")})
                times = []
                for k in range(repeats + 1):
                    info, dt = await call("render_snapshots", {"animation_id": aid, "views": ["front", "left"],
                                                               "size": 256, "times": SHEET_TIMES[k]},
                                          f"render_snapshots 16 cells ({kind}{', first' if k == 0 else ''})")
                    assert info["cells"] == 16
                    times.append(dt)
                    res.setdefault("simplified", info.get("simplified"))
                res[f"sheet_{kind}_first_s"], res[f"sheet_{kind}_s"] = times[0], statistics.median(times[1:] or times)
            # one object: the top third (plant's leaves, the robots), everything else static
            lo, hi = np.array(scene["bbox_min"]), np.array(scene["bbox_max"])
            box_min = [float(lo[0]), float(lo[1]), float(lo[2] + 0.66 * (hi[2] - lo[2]))]
            one, _ = await call("select_gaussians", {"scene_id": sid, "box_min": box_min,
                                                     "box_max": [float(v) for v in hi], "preview": False},
                                "select_gaussians box")
            anim, _ = await call("propose_phases", {"scene_id": sid, "selection_id": one["selection_id"],
                                                    "description": "one part sways", "phases": PHASES})
            aid = anim["animation_id"]
            await call("set_field", {"animation_id": aid, "hypothesis": "A",
                                     "code": SWAY.format(amp=0.2, tint="[1.0, 0.8, 0.2]")})
            await call("set_field", {"animation_id": aid, "hypothesis": "B",
                                     "code": SWAY.format(amp=0.35, tint="[0.2, 0.5, 1.0]")})
            times = []
            for k in range(repeats + 1):
                _, dt = await call("render_snapshots", {"animation_id": aid, "views": ["front", "left"], "size": 256,
                                                        "times": SHEET_TIMES[k]},
                                  f"render_snapshots 16 cells (one part{', first' if k == 0 else ''})")
                times.append(dt)
            res["sheet_one_s"] = statistics.median(times[1:] or times)
            res["one_count"] = one["count"]
            if scene["count"] < 1_000_000:  # cold start: the session's first render (load_scene's overview) again
                _, res["load_again_s"] = await call("load_scene", {"path": str(scene_path)}, "load_scene again")
        res["peak_gb"] = mem.peak_kb / 1024**2
        res["count"] = scene["count"]
    return res


# ---- concurrency: several sessions against one HTTP server ------------------------------------------------------

SLOW_FIELD = """
def centers(t, xyz, ctx):
    # about 1 s a sample: a loop of whole-array numpy calls (calibrated on this machine)
    k = 0.0
    for i in range({loops}):
        for j in range(8):
            k = k + np.sin(xyz[:, 0] + i + j).mean()
    return xyz + 0.0 * k
"""
_fresh = iter(range(10_000))


def fresh_times() -> list[float]:
    """Four times never rendered before in this run (no result cache can serve them)."""
    k = next(_fresh)
    off = 0.05 + (0.0137 * k) % 0.9
    return [round(off + i, 4) for i in range(4)]


def calibrate_slow(scene_path: Path) -> tuple[int, float]:
    """Loops of SLOW_FIELD that take ~1 s a sample on this scene's points, in a worker like the server's."""
    from pvfx_mcp.executor import FieldExecutor, compile_field
    from pvfx_mcp.scene import load_ply

    xyz = np.ascontiguousarray(load_ply(scene_path).means, np.float32)
    rgb, alpha = np.full_like(xyz, 0.5), np.ones(len(xyz), np.float32)
    with FieldExecutor(timeout_s=30.0) as ex:
        def once(loops: int) -> float:
            t0 = time.perf_counter()
            ex.evaluate(compile_field(SLOW_FIELD.format(loops=loops)), xyz, rgb, alpha, [0.0], 4.0, 7,
                        owner="calibrate")
            return time.perf_counter() - t0

        once(2)  # the worker's first call
        loops = 10
        for _ in range(2):
            loops = max(2, int(loops / max(once(loops), 1e-3)))
        return loops, once(loops)


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def concurrency(scene_path: Path, workspace: Path, rounds: int) -> dict:
    import contextlib
    import socket

    import httpx2 as httpx
    from mcp import Client
    from mcp.client.streamable_http import streamable_http_client

    loops, per = calibrate_slow(scene_path)
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "pvfx_mcp", "serve", "--http", "--port", str(port),
                             "--workspace", str(workspace), "--allow-root", str(scene_path.parent)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ})
    res: dict = {"slow_loops": loops, "slow_sample_s": per}
    try:
        deadline = time.time() + 120
        while True:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                    break
            except OSError:
                if proc.poll() is not None or time.time() > deadline:
                    raise RuntimeError("pvfx-mcp serve --http did not start")
                time.sleep(0.3)
        url = f"http://127.0.0.1:{port}/mcp"
        async with contextlib.AsyncExitStack() as stack:
            sessions = iter(range(100))

            async def open_session():
                # a 2026-07-28 client is stateless: without this header two of them would share one namespace
                # (and one owner's share of the field workers), as the README says
                http = httpx.AsyncClient(timeout=600, headers={"X-Pvfx-Session": f"bench-{next(sessions)}"})
                await stack.enter_async_context(http)
                return await stack.enter_async_context(Client(streamable_http_client(url, http_client=http)))

            async def call(c, name, args):
                t0 = time.perf_counter()
                r = await c.call_tool(name, args)
                if r.is_error:
                    raise RuntimeError(f"{name}: {r.content[0].text}")
                return json.loads(r.content[0].text), time.perf_counter() - t0

            async def animated(c, codes):
                scene, _ = await call(c, "load_scene", {"path": str(scene_path)})
                sel, _ = await call(c, "select_gaussians", {"scene_id": scene["scene_id"], "all": True,
                                                             "preview": False})
                anim, _ = await call(c, "propose_phases", {"scene_id": scene["scene_id"],
                                                           "selection_id": sel["selection_id"],
                                                           "description": "the whole capture sways", "phases": PHASES})
                for hyp, code in codes.items():
                    await call(c, "set_field", {"animation_id": anim["animation_id"], "hypothesis": hyp, "code": code})
                return anim["animation_id"]

            async def sheet(c, aid):
                _, dt = await call(c, "render_snapshots", {"animation_id": aid, "views": ["front", "left"],
                                                           "size": 256, "times": fresh_times()})
                return dt

            two_hyp = {"A": SWAY.format(amp=0.2, tint="[1.0, 0.8, 0.2]"), "B": SWAY.format(amp=0.35, tint="[0.2, 0.5, 1.0]")}
            a, b = await open_session(), await open_session()
            aid_a, aid_b = await animated(a, two_hyp), await animated(b, two_hyp)
            await sheet(a, aid_a), await sheet(b, aid_b)  # warm both

            async def both() -> float:
                ends: list[float] = []

                async def one(c, aid):
                    ends.append(await sheet(c, aid))

                t0 = time.perf_counter()
                async with anyio.create_task_group() as tg:
                    tg.start_soon(one, a, aid_a)
                    tg.start_soon(one, b, aid_b)
                return time.perf_counter() - t0

            alone, together = [], []
            for _ in range(rounds):  # interleaved: both see the same machine load
                alone.append(await sheet(a, aid_a))
                together.append(await both())
            res["sheet_alone_s"], res["sheet_two_s"] = statistics.median(alone), statistics.median(together)

            # a session whose field takes ~1 s a sample, rendering over and over
            s = await open_session()
            for _ in range(4):  # on a loaded machine a sample may pass the 2 s limit: fewer loops then
                try:
                    aid_s = await animated(s, {"A": SLOW_FIELD.format(loops=loops)})
                    break
                except RuntimeError as exc:
                    if "TIMEOUT" not in str(exc):
                        raise
                    loops, per = max(2, int(loops * 0.6)), per * 0.6
            res["slow_loops"], res["slow_sample_s"] = loops, per

            async def calls_of_a() -> float:
                t0 = time.perf_counter()
                await sheet(a, aid_a)
                await call(a, "set_field", {"animation_id": aid_a, "hypothesis": "A",
                                            "code": SWAY.format(amp=0.25, tint="[1.0, 0.7, 0.2]")})
                return time.perf_counter() - t0

            stop = anyio.Event()
            slow_calls: list[float] = []

            async def hog():
                while not stop.is_set():
                    t0 = time.perf_counter()
                    try:
                        await call(s, "render_snapshots", {"animation_id": aid_s, "views": ["front"], "size": 256,
                                                           "times": fresh_times()})
                    except RuntimeError:
                        pass  # its budget ran out: it is only there to keep the workers busy
                    slow_calls.append(time.perf_counter() - t0)

            quiet, beside = [], []
            for _ in range(rounds):
                quiet.append(await calls_of_a())
                stop = anyio.Event()
                async with anyio.create_task_group() as tg:
                    tg.start_soon(hog)
                    await anyio.sleep(1.0)  # its field is running
                    beside.append(await calls_of_a())
                    stop.set()
            res["calls_alone_s"], res["calls_beside_slow_s"] = statistics.median(quiet), statistics.median(beside)
            res["slow_call_s"] = statistics.median(slow_calls) if slow_calls else float("nan")
    finally:
        proc.terminate()
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
    return res


# ---- in process: stages ------------------------------------------------------------------------------------------

def stage_breakdown(scene_path: Path, executor) -> dict:
    from pvfx_mcp.executor import compile_field
    from pvfx_mcp.renderer.timing import recording
    from pvfx_mcp.scene.frame import CanonicalFrame
    from pvfx_mcp.scene.ply_io import read_ply
    from pvfx_mcp.scene.scene import scene_from_cloud
    from pvfx_mcp.scene.up_detect import detect_up
    from pvfx_mcp.view import snapshots

    out: dict = {}
    t0 = time.perf_counter()
    cloud, names = read_ply(scene_path)
    out["load: read"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    found = detect_up(cloud)
    out["load: up detection"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    scene = scene_from_cloud(cloud, frame=CanonicalFrame.for_up(found.axis, found.confidence, "detected", found.cue),
                             source=str(scene_path), format="ply", label_names=names)
    out["load: canonical frame"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    snapshots.scene_overview(scene)
    out["load: overview render"] = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        from pvfx_mcp.workspace import Workspace

        t0 = time.perf_counter()
        Workspace(Path(tmp) / "ws").save_scene_record("scn_bench", {"id": "scn_bench", "source": str(scene_path)})
        out["load: record save"] = time.perf_counter() - t0
    mask = np.ones(scene.cloud.n, bool)
    progs = [("A v1", compile_field(SWAY.format(amp=0.2, tint="[1.0, 0.8, 0.2]"))),
             ("B v1", compile_field(SWAY.format(amp=0.35, tint="[0.2, 0.5, 1.0]")))]
    snapshots.animation_sheet(scene, mask, progs, executor, SHEET_TIMES[0], ["front", "left"], 256, 4.0, 7)
    with recording() as st:
        t0 = time.perf_counter()
        _, meta = snapshots.animation_sheet(scene, mask, progs, executor, SHEET_TIMES[1], ["front", "left"], 256,
                                            4.0, 7)
        out["sheet total (in process)"] = time.perf_counter() - t0
    out["sheet stages"] = dict(st)
    out["simplified"] = meta.get("simplified")
    return out


def ensure_tiled() -> Path:
    if not TILED.exists():
        subprocess.run([sys.executable, str(SHARED / "tools" / "tile_ply.py"), str(SCENES / "extra" / "playbot_lod0.ply"),
                        str(TILED), "3", "2"], check=True, capture_output=True)
    return TILED


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="plant,500k,3m")
    ap.add_argument("--repeats", type=int, default=2, help="warm sheets per kind (after the first; 0: the first only)")
    ap.add_argument("--skip-peer", action="store_true")
    ap.add_argument("--skip-session", action="store_true")
    ap.add_argument("--skip-stages", action="store_true")
    ap.add_argument("--skip-concurrency", action="store_true")
    ap.add_argument("--rounds", type=int, default=2, help="rounds of the concurrency measurements")
    ap.add_argument("--kinds", default="sway,bend", help="whole-capture motions to time (sway: rigid, bend: "
                    "per-Gaussian Jacobians)")
    args = ap.parse_args()
    if not SCENES.exists():
        print(f"{SCENES} absent: the benchmark needs ../shared beside the project")
        return 1
    paths = {"plant": SCENES / "plant.ply", "500k": SCENES / "extra" / "playbot_lod0.ply"}
    wanted = [s.strip() for s in args.scenes.split(",") if s.strip()]
    if "3m" in wanted:
        paths["3m"] = ensure_tiled()
    from pvfx_mcp.executor import FieldExecutor

    print(f"pvfx bench_scale, {load_average()}, {os.cpu_count()} cores")
    results, stages = {}, {}
    executor = FieldExecutor()
    try:
        for name in wanted:
            path = paths[name]
            if not args.skip_stages:
                stages[name] = stage_breakdown(path, executor)
                print(f"[{name}] stages done ({load_average()}): " + json.dumps(stages[name], default=float),
                      flush=True)
            if not args.skip_session:
                with tempfile.TemporaryDirectory() as ws:
                    results[name] = anyio.run(session, path, name, args.repeats, Path(ws) / "ws",
                                              tuple(args.kinds.split(",")))
                r = results[name]
                print(f"[{name}] session done ({load_average()}): load {r['load_s']:.1f}, select all "
                      f"{r['select_all_s']:.1f}, find_objects {r['find_objects_s']:.1f}, scene sheet "
                      f"{r['scene_sheet_s']:.1f}, sheet sway {r['sheet_sway_s']:.2f} (first {r['sheet_sway_first_s']:.2f})"
                      f", bend {r.get('sheet_bend_s', float('nan')):.2f}, one part {r['sheet_one_s']:.2f}, peak {r['peak_gb']:.2f} GB; "
                      f"calls: " + ", ".join(f"{k} {v:.1f}" for k, v in r["calls"]), flush=True)
        conc = None
        if not args.skip_concurrency:
            with tempfile.TemporaryDirectory() as ws:
                conc = anyio.run(concurrency, paths.get("plant", SCENES / "plant.ply"), Path(ws) / "ws", args.rounds)
            print(f"[concurrency] done ({load_average()})", flush=True)
    finally:
        executor.close()

    if stages:
        print("\nStage breakdown of one warm 16-cell sheet (in process, seconds; the renderer's stages summed "
              "over the 16 cells):")
        keys = ["field evaluation", "jacobian", "covariance", "framing", "projection", "sh colour", "binning",
                "compositing", "lod", "encoding"]
        print(f"{'scene':8s} " + " ".join(f"{k[:11]:>11s}" for k in keys) + f" {'total':>7s}")
        for name, st in stages.items():
            s = st["sheet stages"]
            print(f"{name:8s} " + " ".join(f"{s.get(k, 0.0):11.2f}" for k in keys)
                  + f" {st['sheet total (in process)']:7.2f}")
        print("\nload_scene stage by stage (in process, seconds):")
        for name, st in stages.items():
            print(f"  {name:6s} " + ", ".join(f"{k[6:]} {v:.2f}" for k, v in st.items() if k.startswith("load: ")))
    if results:
        print(f"\nThrough stdio with the official client (seconds; {load_average()}):")
        print(f"{'scene':6s} {'N':>9s} {'load':>6s} {'sel all':>7s} {'objects':>7s} {'sheet':>6s} {'target':>6s} "
              f"{'bend':>6s} {'1 part':>6s} {'first':>6s} {'max call':>8s} {'peak GB':>8s}")
        for name, r in results.items():
            worst = max(r["calls"], key=lambda c: c[1])
            tgt = SHEET_TARGET.get(name, 0.0)
            ok = r["sheet_sway_s"] <= tgt and worst[1] <= CALL_LIMIT_S
            print(f"{name:6s} {r['count']:9d} {r['load_s']:6.1f} {r['select_all_s']:7.1f} {r['find_objects_s']:7.1f} "
                  f"{r['sheet_sway_s']:6.2f} {'<=' + str(tgt):>6s} {r.get('sheet_bend_s', float('nan')):6.2f} {r['sheet_one_s']:6.2f} "
                  f"{r['sheet_sway_first_s']:6.2f} {worst[1]:8.1f} {r['peak_gb']:8.2f}  {'ok' if ok else 'MISSED'}")
            cpu = {k: statistics.median(v) for k, v in r["cpu"].items()}
            print("        CPU seconds (server + workers, median per call): "
                  + ", ".join(f"{k} {v:.1f}" for k, v in cpu.items()))
            print(f"        slowest call: {worst[0]} {worst[1]:.1f} s; cold start: first sheet "
                  f"{r['sheet_sway_first_s']:.2f} s = {r['sheet_sway_first_s'] / r['sheet_sway_s']:.2f}x a warm one "
                  f"(target <= 2x); simplified: {json.dumps(r.get('simplified'))}")
            if "load_again_s" in r:
                print(f"        cold start: the session's first render (load_scene, overview included) {r['load_s']:.2f} s, "
                      f"the same call warm {r['load_again_s']:.2f} s = {r['load_s'] / r['load_again_s']:.2f}x "
                      f"(target <= 2x)")
        if "3m" in results:
            r = results["3m"]
            print(f"  3M: load_scene {r['load_s']:.1f} s (target <= {LOAD_TARGET_3M:g}), peak {r['peak_gb']:.2f} GB "
                  f"(target <= {MEMORY_TARGET_GB:g})")
    if conc:
        print(f"\nConcurrency, plant, one `serve --http` process, sessions through the official client "
              f"({load_average()}):")
        r2 = conc["sheet_two_s"] / conc["sheet_alone_s"]
        print(f"  16-cell sheet: one session {conc['sheet_alone_s']:.2f} s, two sessions at once "
              f"{conc['sheet_two_s']:.2f} s = {r2:.2f}x (target <= 1.3x)  {'ok' if r2 <= 1.3 else 'MISSED'}")
        r3 = conc["calls_beside_slow_s"] / conc["calls_alone_s"]
        print(f"  a sheet + a set_field: alone {conc['calls_alone_s']:.2f} s, while another session renders a field of "
              f"{conc['slow_sample_s']:.2f} s a sample {conc['calls_beside_slow_s']:.2f} s = {r3:.2f}x "
              f"(target <= 1.2x)  {'ok' if r3 <= 1.2 else 'MISSED'}; its calls took {conc['slow_call_s']:.1f} s")
    if not args.skip_peer:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        import bench_render

        print(f"\nRenderer against the peer, same run ({load_average()}):")
        sys.argv = [sys.argv[0], "--repeats", "1"]
        bench_render.main()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
