"""Renderer speed: median seconds per frame, first-call cost, peak RSS.

    python benchmarks/bench_render.py [--compile] [--threads N] [--repeats R]

Scenes: plant.ply (real capture, 113,648 Gaussians) at 512x512 over the 8
named azimuth views, and 100k / 1M random Gaussians at 512x512. The machines
are shared: compare ratios within one run. Targets (2-core CPU): plant
<= 0.25 s/frame, 1M <= 1.0 s/frame, peak RSS <= 1.5 GB at 1M.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pvfx_mcp.renderer import NAMED_VIEWS, frame_bbox_camera, orbit_camera, render  # noqa: E402
from pvfx_mcp.renderer import composite as _composite  # noqa: E402

_STAGES = {}


def _peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # Linux reports KiB


def _random_cloud(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    means = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
    quats = rng.normal(size=(n, 4)).astype(np.float32)
    # Typical trained-scene sizes: log-normal around 1% of the box.
    scales = np.exp(rng.normal(np.log(0.01 * (1e5 / n) ** (1 / 3)), 0.5, (n, 3))).astype(np.float32)
    opac = rng.uniform(0.05, 1.0, n).astype(np.float32)
    sh = rng.normal(0, 0.5, (n, 1, 3)).astype(np.float32)
    return means, quats, scales, opac, sh


def _time_frames(args_list, compile_flag):
    times = []
    first = None
    for i, (cloud, cam) in enumerate(args_list):
        t0 = time.perf_counter()
        render(*cloud, cam, compile=compile_flag)
        dt = time.perf_counter() - t0
        if first is None:
            first = dt
        else:
            times.append(dt)
    return first, times


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--compile", action="store_true", help="torch.compile the compositing kernel")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=2, help="passes over the 8 plant views")
    ap.add_argument("--skip-1m", action="store_true")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, compile={args.compile}")

    scenes = ROOT.parent / "shared" / "data" / "scenes"
    rows = []
    if (scenes / "plant.ply").exists():
        from pvfx_mcp.scene import load_ply

        c = load_ply(scenes / "plant.ply")
        cloud = (c.means, c.quats, c.scales, c.opacities, c.sh)
        lo, hi = c.bbox()
        views = [frame_bbox_camera(lo, hi, az, el, 512, 512, up=(0, -1, 0))
                 for name, (az, el) in NAMED_VIEWS.items() if name != "top"]
        first, times = _time_frames([(cloud, views[0])] + [(cloud, v) for _ in range(args.repeats) for v in views],
                                    args.compile)
        rows.append(("plant.ply 512x512 (8 views)", first, times, _peak_rss_gb()))
    else:
        print(f"{scenes} absent: skipping plant.ply")

    for n in (100_000, 1_000_000):
        if n == 1_000_000 and args.skip_1m:
            continue
        cloud = _random_cloud(n)
        cams = [orbit_camera((0, 0, 0), az, 20, 3.2, width=512, height=512) for az in (0, 60, 120, 180)]
        first, times = _time_frames([(cloud, cams[0])] + [(cloud, c) for c in cams], args.compile)
        rows.append((f"{n // 1000}k random 512x512", first, times, _peak_rss_gb()))
        del cloud

    print(f"{'scene':32s} {'median s/frame':>15s} {'first call s':>13s} {'peak RSS GB':>12s}")
    for name, first, times, rss in rows:
        print(f"{name:32s} {statistics.median(times):15.3f} {first:13.3f} {rss:12.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
