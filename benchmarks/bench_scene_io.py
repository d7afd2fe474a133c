"""Scene I/O timings: load/save PLY and .splat, up detection, default-scene generation.

    python benchmarks/bench_scene_io.py [--repeat 7]

Prints the median of each step (wall-clock seconds). Target: loading plant.ply
(113k Gaussians) well under a second. Machines are shared, so compare ratios
within one run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENES = Path(os.environ.get("PVFX_SHARED_DIR", ROOT.parent / "shared")) / "data" / "scenes"


def median_time(fn, repeat: int) -> float:
    fn()  # warm-up (page cache, imports)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    from pvfx_mcp.scene import detect_up, load_ply, load_scene_file, load_splat, save_ply, save_splat
    from pvfx_mcp.scene.default_scene import generate_tabletop

    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    plant = SCENES / "plant.ply"
    if not plant.exists():
        raise SystemExit(f"{plant} is absent: the benchmark reads the real captures from ../shared")
    cloud = load_ply(plant)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        rows.append(("load_ply plant.ply (113,648)", median_time(lambda: load_ply(plant), args.repeat)))
        rows.append(("load_ply playbot_lod2.ply (125,000, SH 2)",
                     median_time(lambda: load_ply(SCENES / "extra/playbot_lod2.ply"), args.repeat)))
        rows.append(("load_splat plant.splat", median_time(lambda: load_splat(SCENES / "originals/plant.splat"), args.repeat)))
        rows.append(("load_scene_file plant.ply (+ up detection)",
                     median_time(lambda: load_scene_file(plant), args.repeat)))
        rows.append(("detect_up plant", median_time(lambda: detect_up(cloud), args.repeat)))
        rows.append(("save_ply plant", median_time(lambda: save_ply(cloud, Path(tmp) / "p.ply"), args.repeat)))
        rows.append(("save_splat plant", median_time(lambda: save_splat(cloud, Path(tmp) / "p.splat"), args.repeat)))
        rows.append(("generate default tabletop", median_time(lambda: generate_tabletop(0), max(3, args.repeat // 2))))
    width = max(len(r[0]) for r in rows)
    print(f"{'step':<{width}}  median s")
    for name, t in rows:
        print(f"{name:<{width}}  {t:8.4f}")
    print(f"load_ply plant vs the 1 s budget: {rows[0][1]:.3f} s = {rows[0][1] / 1.0:.1%} of it")


if __name__ == "__main__":
    main()
