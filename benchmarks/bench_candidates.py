"""Candidate objects: median seconds of find_candidates per scene (prints; not a test).

    python benchmarks/bench_candidates.py [--repeat 5] [--scenes ../shared/data/scenes]

Scenes: the built-in tabletop (110,878 Gaussians), plant.ply (113,648),
academic_tarot_cards.ply (114,865), extra/playbot_lod2.ply (125,000), and the
tabletop tiled to ~150k Gaussians (the target size). Target: under 2 s for
150k Gaussians on the 2-core CPU. The machine is shared: compare the ratio
column (median / target scaled to the scene's size), not absolute numbers.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from pvfx_mcp.scene import GaussianCloud, load_default_scene, load_scene_file
from pvfx_mcp.selection.candidates import find_candidates

ROOT = Path(__file__).resolve().parents[1]
TARGET_S_PER_150K = 2.0


def tiled(cloud: GaussianCloud, n: int) -> GaussianCloud:
    """A second copy of the scene beside the first, cut to n Gaussians (two tabletops)."""
    shift = np.array([float(np.ptp(cloud.means[:, 0])) * 1.2, 0, 0], np.float32)
    other = cloud.subset(np.arange(n - cloud.n))
    other.means = other.means + shift
    return GaussianCloud(np.vstack([cloud.means, other.means]), np.vstack([cloud.quats, other.quats]),
                         np.vstack([cloud.scales, other.scales]), np.concatenate([cloud.opacities, other.opacities]),
                         np.vstack([cloud.sh, other.sh]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenes", default=str(ROOT.parent / "shared" / "data" / "scenes"))
    args = ap.parse_args()
    scenes = [("tabletop (built-in)", load_default_scene().cloud)]
    scenes.append(("tabletop x2 cut to 150k", tiled(load_default_scene().cloud, 150_000)))
    base = Path(args.scenes)
    for rel in ("plant.ply", "academic_tarot_cards.ply", "extra/playbot_lod2.ply"):
        if (base / rel).exists():
            scenes.append((rel, load_scene_file(base / rel, up="-y").cloud))
        else:
            print(f"skip {rel}: {base / rel} is absent")
    print(f"{'scene':<26} {'gaussians':>9} {'median s':>9} {'min s':>7} {'cands':>5} {'supports':>8} {'vs target':>9}")
    for name, cloud in scenes:
        find_candidates(cloud)  # warm-up (imports, allocator)
        times, res = [], None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            res = find_candidates(cloud)
            times.append(time.perf_counter() - t0)
        med = statistics.median(times)
        target = TARGET_S_PER_150K * cloud.n / 150_000
        print(f"{name:<26} {cloud.n:>9,} {med:>9.3f} {min(times):>7.3f} {len(res.candidates):>5} "
              f"{len(res.supports):>8} {med / target:>8.2f}x")


if __name__ == "__main__":
    main()
