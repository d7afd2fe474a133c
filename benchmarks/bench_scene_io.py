"""Scene I/O: load time per format at 500k and 3M Gaussians (reader alone, and the whole load_scene_file).

    python benchmarks/bench_scene_io.py [--sizes 500k 3m] [--repeat 3] [--work /tmp/pvfx-bench-formats]

Inputs: ../shared/data/scenes/extra/playbot_lod0.ply (500,000 Gaussians, SH degree 2) and a 3M tiling of it
(../shared/tools/tile_ply.py, 3 x 2 copies), written under --work (cached between runs) in every format:
.splat and .spz v3 by pvfx's writers; .spz v4, .compressed.ply and .sog (SH dropped: splat-transform fits SH
palettes only on a GPU) by PlayCanvas's splat-transform where installed (PVFX_SPLAT_TRANSFORM or .ci/node);
SOG v2 with a full-size SH palette, bundled and unbundled, by the tests' encoder.

Prints, per file, the median reader time (``read_scene``: decode + dirty-data pass) and the median
``load_scene_file`` time (+ up detection, which another module owns), the ratio to the PLY reader in
the same run, and each against the targets (<= 5 s at 500k, <= 15 s at 3M in every format).
Machines are shared: compare ratios within one run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("PVFX_SHARED_DIR", ROOT.parent / "shared"))
SOURCE = SHARED / "data" / "scenes" / "extra" / "playbot_lod0.ply"
TARGET_S = {"500k": 5.0, "3m": 15.0}
sys.path.insert(0, str(ROOT))  # the tests' SOG encoder


def splat_transform() -> str | None:
    tool = os.environ.get("PVFX_SPLAT_TRANSFORM") or str(ROOT / ".ci/node/node_modules/.bin/splat-transform")
    return tool if Path(tool).exists() else None


def median_time(fn, repeat: int) -> tuple[float, float]:
    """Median wall-clock and median CPU seconds of this process (CPU time shows the work on a busy machine)."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def prepare(size: str, work: Path) -> list[tuple[str, Path]]:
    from pvfx_mcp.scene import read_scene, write_scene
    from tests.scene import sog_encode

    work.mkdir(parents=True, exist_ok=True)
    ply = SOURCE if size == "500k" else work / "tiled_3m.ply"
    if not ply.exists():
        subprocess.run([sys.executable, str(SHARED / "tools/tile_ply.py"), str(SOURCE), str(ply), "3", "2"], check=True)
    files = [("ply", ply)]
    cloud = None

    def made(label: str, path: Path, make) -> None:
        nonlocal cloud
        if not path.exists():
            if cloud is None:
                cloud = read_scene(ply).cloud
            print(f"  writing {path.name} ...", flush=True)
            make(cloud, path)
        files.append((label, path))

    made("splat (pvfx)", work / f"{size}.splat", lambda c, p: write_scene(c, p))
    made("spz v3 (pvfx)", work / f"{size}.spz", lambda c, p: write_scene(c, p))
    made("sog v2 + SH palette (encoder)", work / f"{size}.enc.sog",
         lambda c, p: sog_encode.write_bundle(sog_encode.encode(c, 2), p))
    made("sog v2 unbundled (encoder)", work / f"{size}_unbundled" / "meta.json",
         lambda c, p: sog_encode.write_folder(sog_encode.encode(c, 2), p.parent))
    tool = splat_transform()
    if tool:
        for label, name, extra in (("spz v4 (splat-transform)", f"{size}.st.spz", []),
                                   ("compressed.ply (splat-transform)", f"{size}.st.compressed.ply", []),
                                   ("sog v2, SH dropped (splat-transform)", f"{size}.st.sog", ["-H", "0"])):
            out = work / name
            if not out.exists():
                print(f"  writing {name} with splat-transform ...", flush=True)
                subprocess.run([tool, "-q", "-w", str(ply), *extra, str(out)], check=True)
            files.append((label, out))
    else:
        print("  (splat-transform not found: its .spz v4, .compressed.ply and .sog are not measured)")
    return files


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sizes", nargs="+", default=["500k", "3m"], choices=["500k", "3m"])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--work", type=Path, default=Path("/tmp/pvfx-bench-formats"))
    args = parser.parse_args()
    if not SOURCE.exists():
        raise SystemExit(f"{SOURCE} is absent: the benchmark reads the real captures from ../shared")
    from pvfx_mcp.scene import load_scene_file, read_scene

    rows, failures = [], []
    for size in args.sizes:
        print(f"== {size}: preparing inputs in {args.work}", flush=True)
        files = prepare(size, args.work)
        read_scene(files[0][1])  # warm-up (imports, page cache)
        ply_read = None
        for label, path in files:
            n = read_scene(path).cloud.n
            t_read, c_read = median_time(lambda: read_scene(path), args.repeat)
            t_load, c_load = median_time(lambda: load_scene_file(path), max(1, args.repeat - 1))
            ply_read = ply_read or t_read
            ok = t_read <= TARGET_S[size] and t_load <= TARGET_S[size]
            rows.append((size, label, n, path.stat().st_size if path.is_file() else 0, t_read, c_read, t_load,
                         c_load, t_read / ply_read, ok))
            if not ok:
                failures.append(f"{size} {label}")
            print(f"  {label:<38} {n:>9,}  read {t_read:6.2f} s (cpu {c_read:5.2f})  load_scene_file {t_load:6.2f} s "
                  f"(cpu {c_load:5.2f})", flush=True)
    print()
    print(f"{'size':<5} {'format':<38} {'gaussians':>10} {'MB':>7} {'read s':>7} {'cpu s':>6} {'load s':>7} "
          f"{'cpu s':>6} {'read/ply':>8}  target (wall)")
    for size, label, n, nbytes, t_read, c_read, t_load, c_load, ratio, ok in rows:
        print(f"{size:<5} {label:<38} {n:>10,} {nbytes / 1e6:>7.1f} {t_read:>7.2f} {c_read:>6.2f} {t_load:>7.2f} "
              f"{c_load:>6.2f} {ratio:>8.2f}  <= {TARGET_S[size]:.0f} s {'ok' if ok else 'MISSED'}")
    print("all formats within target" if not failures else "missed: " + ", ".join(failures))


if __name__ == "__main__":
    main()
