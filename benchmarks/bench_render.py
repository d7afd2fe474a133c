"""Renderer speed against the CPU peer (../shared/tools/peer_render.py), measured in the same run.

    python benchmarks/bench_render.py [--threads N] [--repeats R] [--skip-1m] [--peer-runs K] [--heap-keep-mb M]

Scenes, both renderers on the same cameras, alternating:
  plant.ply 512x512 over the 8 named azimuth views (real capture, 113,648 Gaussians);
  1M random Gaussians (../shared/tools/make_synthetic_ply.py, written under /tmp) 512x512, 4 orbit views.
Prints medians (seconds per frame), the ratio peer / pvfx, the first call and peak RSS. Issue 10's bar: plant >= 12x the peer, 1M >= 4x.
The machines are shared: only ratios measured in one run mean anything.
"""

from __future__ import annotations

import pvfx_mcp  # noqa: F401  (first: its thread-pool settings must precede numpy and torch, as in the server)

import argparse
import importlib.util
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"

from pvfx_mcp.renderer import NAMED_VIEWS, Camera, frame_bbox_camera, orbit_camera, render  # noqa: E402


def peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # Linux reports KiB


def load_peer():
    path = SHARED / "tools" / "peer_render.py"
    spec = importlib.util.spec_from_file_location("peer_render", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def bench_scene(name: str, ply: Path, cams: list[Camera], peer, repeats: int, peer_runs: int) -> dict:
    from pvfx_mcp.scene import load_ply

    c = load_ply(ply)
    arrays = (c.means, c.quats, c.scales, c.opacities, c.sh)
    g = peer.load_ply(str(ply))
    first = timed(lambda: render(*arrays, cams[0], need_top=False))
    times = {"pvfx": [], "peer": []}
    for r in range(repeats):
        for i, cam in enumerate(cams):
            times["pvfx"].append(timed(lambda: render(*arrays, cam, need_top=False)))
            if r == 0 and i < peer_runs:
                V = torch.tensor(cam.viewmat, dtype=torch.float32)
                K = torch.tensor(cam.K, dtype=torch.float32)
                times["peer"].append(timed(lambda: peer.render(g, V, K, cam.width, cam.height, convention="inria")))
    med = {k: statistics.median(v) for k, v in times.items() if v}
    return {"name": name, "n": c.n, "first": first, "median": med, "rss": peak_rss_gb()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=2, help="passes over the views (pvfx)")
    ap.add_argument("--peer-runs", type=int, default=8, help="views the peer renders (it is slow)")
    ap.add_argument("--skip-1m", action="store_true")
    ap.add_argument("--heap-keep-mb", type=int, default=None,
                    help="the server's allocator setting (pvfx_mcp.commands.serve.bound_native_memory) for both "
                         "renderers: blocks up to this stay in the heap (default: the server's; 0: glibc's defaults)")
    args = ap.parse_args()
    from pvfx_mcp.commands.serve import bound_native_memory, heap_keep_bytes

    keep = heap_keep_bytes() if args.heap_keep_mb is None else args.heap_keep_mb << 20
    bound_native_memory(trim_every_s=0, heap_keep=keep)
    if args.threads:
        torch.set_num_threads(args.threads)
    scenes = SHARED / "data" / "scenes"
    if not (scenes / "plant.ply").exists():
        print(f"{scenes} absent: the benchmark needs ../shared beside the project")
        return 1
    peer = load_peer()
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, heap keeps blocks up to {keep >> 20} MB; "
          f"peer: {SHARED / 'tools' / 'peer_render.py'}")
    rows = []
    from pvfx_mcp.scene import load_ply

    plant = scenes / "plant.ply"
    lo, hi = load_ply(plant).bbox()
    views = [frame_bbox_camera(lo, hi, az, el, 512, 512, up=(0, -1, 0))
             for name, (az, el) in NAMED_VIEWS.items() if name != "top"]
    rows.append(bench_scene("plant.ply 512x512 (8 views)", plant, views, peer, args.repeats, args.peer_runs))
    if not args.skip_1m:
        with tempfile.TemporaryDirectory() as tmp:
            syn = Path(tmp) / "syn_1m.ply"
            subprocess.run([sys.executable, str(SHARED / "tools" / "make_synthetic_ply.py"), "--n", "1000000",
                            "--sh-degree", "0", "--out", str(syn)], check=True, capture_output=True)
            cams = [orbit_camera((0, 0, 0), az, 20, 3.5, width=512, height=512) for az in (0, 60, 120, 180)]
            rows.append(bench_scene("1M random 512x512 (4 views)", syn, cams, peer, args.repeats, 4))
    print(f"{'scene':30s} {'pvfx s':>8s} {'peer s':>8s} {'ratio':>6s} {'target':>7s} {'first s':>8s} {'RSS GB':>7s}")
    for r, target in zip(rows, (12.0, 4.0)):
        m = r["median"]
        ratio = m["peer"] / m["pvfx"]
        print(f"{r['name']:30s} {m['pvfx']:8.3f} {m['peer']:8.3f} {ratio:5.1f}x {'>=' + str(int(target)) + 'x':>7s} "
              f"{r['first']:8.3f} {r['rss']:7.2f}  {'ok' if ratio >= target else 'MISSED'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
