"""The player in headless Chromium (software WebGL2, SwiftShader): time from the tool call to the first frame
on screen, frame rate while orbiting at 720p, payload, for plant.ply and the 500k playbot capture.

The app runs as in the browser tests: the real server over streamable HTTP, the MCP Apps SDK's AppBridge as
the host. The reference, measured in the same run: the server's own CPU render of one 720p frame of the
same animation (torch rasterizer), so the page's frame rate is also printed as a ratio to it.

    .venv/bin/python benchmarks/bench_player.py [--scenes plant playbot] [--orbit-seconds 6]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.player import browser as b  # noqa: E402
from tests.player.test_browser import TILT_RISE_GLOW  # noqa: E402

SCENES = {
    "plant": ("plant.ply", None),
    "playbot": ("extra/playbot_lod0.ply", None),
}
SESSION = "bench"
OWNER = f"hdr:{SESSION}"
W, H = 1280, 720


def setup_animation(studio, path: Path) -> str:
    info, _ = studio.load_scene(str(path), owner=OWNER, overview=False)
    z = studio.scene(info["scene_id"], OWNER).cloud.means[:, 2]
    sel = studio.add_selection(info["scene_id"], z > np.percentile(z, 80), "the top fifth", owner=OWNER)
    anim = studio.propose_phases(info["scene_id"], "tilt, rise and glow", duration=4.0, owner=OWNER, phases=[
        {"start": 0.0, "end": 4.0, "title": "tilt", "centers": "tilt and rise", "colors": "glow"}],
        selection_id=sel.id)["animation_id"]
    studio.set_field(anim, TILT_RISE_GLOW, owner=OWNER)
    return anim


def player_frame(page):
    from tests.player.test_browser import _player

    return _player(page)


def run_scene(name: str, scenes_dir: Path, chromium, host_dir: Path, orbit_seconds: float, repeats: int) -> dict:
    rel, _ = SCENES[name]
    tmp = Path(tempfile.mkdtemp())
    from pvfx_mcp.studio import Studio
    from pvfx_mcp.workspace import AllowedRoots, Workspace

    srv = b.AppServer(lambda: Studio(Workspace(tmp / "ws"), policy=AllowedRoots.of([scenes_dir, tmp])), host_dir)
    try:
        anim = setup_animation(srv.studio, scenes_dir / rel)
        first, payload, fps_runs, loaded_s = [], None, [], []
        for rep in range(repeats):
            page = chromium.new_page(viewport={"width": W + 40, "height": H + 260})
            page.goto(srv.host_url(args=json.dumps({"animation_id": anim}), session=SESSION, width=W + 24,
                                   height=H + 220))
            frame = player_frame(page)
            b.wait_for(frame, "window.pvfxPlayer.state().firstFrameAt !== null || window.pvfxPlayer.state().message",
                       600, "the first frame")
            state = frame.evaluate("window.pvfxPlayer.state()")
            assert not state["message"], state["message"]
            call = next(e["at"] for e in page.evaluate("window.hostLog.events") if e["what"] == "call")
            first.append((state["firstFrameAt"] - call) / 1000)
            b.wait_for(frame, "(() => { const s = window.pvfxPlayer.state(); return s.loaded[0] === s.frames; })()",
                       900, "every frame")
            loaded_s.append((time.time() * 1000 - call) / 1000)
            payload = frame.evaluate("window.pvfxPlayer.bytes()")
            manifest = frame.evaluate("window.pvfxPlayer.manifest()")
            frame.evaluate("window.pvfxPlayer.pause()")
            frame.evaluate(f"window.pvfxPlayer.setSize({W}, {H})")
            time.sleep(0.5)
            frame.evaluate("window.pvfxPlayer.autoOrbit(2)")
            # from the end of one orbit frame, for at least `orbit_seconds` and 3 frames (a slow draw counts whole)
            start = frame.evaluate("window.pvfxPlayer.state().drawCount")
            b.wait_for(frame, f"window.pvfxPlayer.state().drawCount > {start}", 300, "an orbit frame")
            d0, t0 = frame.evaluate("window.pvfxPlayer.state().drawCount"), time.time()
            while True:
                time.sleep(0.05)
                d1 = frame.evaluate("window.pvfxPlayer.state().drawCount")
                if (time.time() - t0 >= orbit_seconds and d1 - d0 >= 3) or time.time() - t0 > 300:
                    break
            t1 = time.time()
            frame.evaluate("window.pvfxPlayer.autoOrbit(0)")
            fps_runs.append((d1 - d0) / (t1 - t0))
            cam = frame.evaluate("window.pvfxPlayer.state()")
            page.close()
        # Reference: the server's own render of one 720p frame of the same animation (CPU torch rasterizer).
        ref_times = []
        for _ in range(3):
            t0 = time.perf_counter()
            b.server_frame(srv.studio, anim, "A", cam["time"], cam["camera"], OWNER)
            ref_times.append(time.perf_counter() - t0)
        return {"scene": name, "gaussians": manifest["scene"]["count"], "detail": manifest["detail"],
                "frames": manifest["frames"], "payload_mb": payload / 1e6,
                "first_frame_s": statistics.median(first), "all_frames_s": statistics.median(loaded_s),
                "orbit_fps": statistics.median(fps_runs), "server_frame_s": statistics.median(ref_times),
                "canvas": [cam["camera"]["width"], cam["camera"]["height"]]}
    finally:
        srv.stop()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", nargs="+", default=list(SCENES), choices=list(SCENES))
    ap.add_argument("--orbit-seconds", type=float, default=6.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    why = b.missing_browser_parts()
    if why:
        print(f"cannot run: {why}")
        return 2
    from tests.conftest import SHARED

    scenes_dir = SHARED / "data" / "scenes"
    from playwright.sync_api import sync_playwright

    host_dir = b.build_host(Path(tempfile.mkdtemp()) / "host")
    rows = []
    with sync_playwright() as p:
        chromium = b.launch(p)
        for name in args.scenes:
            rows.append(run_scene(name, scenes_dir, chromium, host_dir, args.orbit_seconds, args.repeats))
            r = rows[-1]
            print(f"{r['scene']}: {r['gaussians']:,} Gaussians (streamed {r['detail']['kept']:,}), {r['frames']} "
                  f"frames, payload {r['payload_mb']:.2f} MB; tool call -> first frame {r['first_frame_s']:.2f} s "
                  f"(all frames {r['all_frames_s']:.2f} s); orbit at {r['canvas'][0]}x{r['canvas'][1]}: "
                  f"{r['orbit_fps']:.2f} fps; server CPU render of one such frame {r['server_frame_s']:.2f} s "
                  f"(page/server speed {r['orbit_fps'] * r['server_frame_s']:.1f}x)", flush=True)
        chromium.close()
    print("\nmedians of", args.repeats, "runs; headless Chromium", "with SwiftShader (software WebGL2) on",
          "this machine's CPUs")
    print(f"{'scene':10} {'Gaussians':>10} {'streamed':>9} {'frames':>6} {'payload MB':>10} {'first frame s':>13} "
          f"{'all frames s':>12} {'orbit fps':>9} {'server s/frame':>14}")
    for r in rows:
        print(f"{r['scene']:10} {r['gaussians']:>10,} {r['detail']['kept']:>9,} {r['frames']:>6} "
              f"{r['payload_mb']:>10.2f} {r['first_frame_s']:>13.2f} {r['all_frames_s']:>12.2f} "
              f"{r['orbit_fps']:>9.2f} {r['server_frame_s']:>14.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
