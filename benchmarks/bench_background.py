"""Background completion + shadow lift on the built-in scene, per object (issue 11's measure).

Each object leaves (the bulldozer drives off, the others are lifted away); the final frame's support region
(footprint + cast shadow, from the default views) is compared with the scene generated without the object:
mean CIEDE2000 (target <= 3) and the largest cluster of pixels above 10 (target <= 10 px), with the
background track (auto) and without it (off). Run: .venv/bin/python benchmarks/bench_background.py [size]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.layout.background_compare import LEAVE, measure  # noqa: E402


def main() -> None:
    size = int(sys.argv[1]) if len(sys.argv) > 1 else 320
    print(f"{'object':10s} {'mode':5s} {'pixels':>7s} {'mean dE00':>9s} {'cluster>10':>10s} {'pass':>5s} {'s':>5s}")
    for name in LEAVE:
        for mode in ("off", "auto"):
            t0 = time.perf_counter()
            r = measure(name, size=size, background=mode)
            ok = r["mean_de2000"] <= 3.0 and r["largest_cluster_px"] <= 10
            print(f"{name:10s} {mode:5s} {r['pixels']:7d} {r['mean_de2000']:9.2f} {r['largest_cluster_px']:10d} "
                  f"{'yes' if ok else 'no':>5s} {time.perf_counter() - t0:5.1f}")


if __name__ == "__main__":
    main()
