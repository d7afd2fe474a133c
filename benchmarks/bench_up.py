"""Up detection: how often it is right, how sure it is when wrong, and how long it takes.

    python benchmarks/bench_up.py [--extra PATH=UP ...] [--render DIR] [--repeat 5] [--no-tiled]

For every shared capture (../shared/data/scenes: the PLYs, extra/, the .splat
originals), every floorless object cut from them (tests/scene/up_cases.py) and
the built-in tabletop, it prints:

- as trained: the file as it is, read the way load_scene reads it (its path:
  the trainer's -y convention, cameras beside it, pvfx's header note);
- geometry alone on the 24 axis-aligned proper rotations (a rotated copy is not
  a file as trained, so the convention is off): right / 24, how many misses
  were flagged as low confidence, and the lowest confidence of a right answer;
- the same 24 rotations with the convention on (a file from a tool that does
  not keep the trainer's axes): right / 24, misses flagged.

Then detection and load times: medians on plant.ply (113k), playbot_lod0 (500k)
and a 3M-Gaussian tiled scene (six playbot_lod0 side by side, made with
../shared/tools/tile_ply.py in a temporary folder), with load_scene_file's total
on the 3M scene. Targets: >= 95% of rotations right per capture, every miss
flagged; the built-in scene right; detection well under 2 s and the whole load
<= 15 s at 3M. Machines are shared: timings are medians, compare within a run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("PVFX_SHARED_DIR", ROOT.parent / "shared"))
SCENES = SHARED / "data" / "scenes"
sys.path.insert(0, str(ROOT))

from tests.scene.up_cases import (  # noqa: E402
    TRUE_UP, floorless_objects, proper_rotations, shared_captures, turned, turned_axis,
)

TARGET_RIGHT = 0.95
DETECT_BUDGET_S = 2.0
LOAD_BUDGET_S = 15.0


def median_time(fn, repeat: int) -> tuple[float, float]:
    """Median wall-clock and CPU seconds (CPU time is the steadier figure on a shared machine)."""
    fn()
    walls, cpus = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus)


def rotations_row(cloud, true_up: str, convention: str | None) -> tuple[int, int, int, float]:
    from pvfx_mcp.scene.orientation import detect_up

    right = misses = flagged = 0
    lowest = 1.0
    for r in proper_rotations():
        found = detect_up(turned(cloud, r), convention=convention)
        if found.axis == turned_axis(r, true_up):
            right += 1
            lowest = min(lowest, found.confidence)
        else:
            misses += 1
            flagged += found.low_confidence
    return right, misses, flagged, lowest


def accuracy(cases: list[tuple[str, object, str, dict]], render_dir: Path | None) -> bool:
    from pvfx_mcp.scene.orientation import detect_up

    print(f"{'case':30s} {'as trained':>16s}   {'geometry alone, 24 rotations':>34s}   {'with -y convention':>22s}")
    ok = True
    for name, cloud, true_up, trained_kw in cases:
        found = detect_up(cloud, **trained_kw)
        right, misses, flagged, lowest = rotations_row(cloud, true_up, None)
        c_right, c_misses, c_flagged, _ = rotations_row(cloud, true_up, "-y")
        passed = right >= TARGET_RIGHT * 24 and flagged == misses and found.axis == true_up
        ok &= passed
        print(f"{name:30s} {found.axis:>3s} {found.confidence:4.2f} {'ok ' if found.axis == true_up else 'BAD'}   "
              f"{right:2d}/24 right, {flagged}/{misses} misses flagged, min conf {lowest:4.2f}   "
              f"{c_right:2d}/24, {c_flagged}/{c_misses} flagged   {'PASS' if passed else 'FAIL'}")
        if render_dir is not None:
            render_upright(name, cloud, found.axis, render_dir)
    return ok


def render_upright(name: str, cloud, up: str, out_dir: Path) -> None:
    from PIL import Image

    from pvfx_mcp.imaging import contact_sheet
    from pvfx_mcp.scene import scene_from_cloud
    from pvfx_mcp.studio.snapshots import render_cloud, robust_bounds, view_camera
    from pvfx_mcp.studio.view_words import view_caption

    scene = scene_from_cloud(cloud, up=up)
    lo, hi = robust_bounds(scene.cloud.means)
    views = ("front", "left", "front-left", "top")
    cells = [(render_cloud(scene.cloud, view_camera(v, lo, hi, 256), scene), view_caption(v)) for v in views]
    out_dir.mkdir(parents=True, exist_ok=True)
    safe = "".join(ch if ch.isalnum() else "_" for ch in name).strip("_")
    Image.fromarray(contact_sheet(cells, columns=4, title=f"{name}: up={up}")).save(out_dir / f"{safe}.png")


def timed_detection(path: Path, repeat: int) -> tuple[str, tuple[float, float]]:
    from pvfx_mcp.scene import load_ply
    from pvfx_mcp.scene.orientation import detect_up

    cloud = load_ply(path)
    return f"detect_up {path.name} ({cloud.n:,})", median_time(lambda: detect_up(cloud, source_path=path), repeat)


def tiled_rows(repeat: int) -> list[tuple[str, tuple[float, float]]]:
    """A 3M scene: six playbot_lod0 side by side; each stage of load_scene_file, then the whole."""
    from pvfx_mcp.scene import CanonicalFrame, load_scene_file
    from pvfx_mcp.scene.orientation import detect_up
    from pvfx_mcp.scene.ply_io import read_ply

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        big = Path(tmp) / "tiled_3m.ply"
        subprocess.run([sys.executable, str(SHARED / "tools" / "tile_ply.py"), str(SCENES / "extra" / "playbot_lod0.ply"),
                        str(big), "2", "3"], check=True, capture_output=True)
        rows.append(("  read_ply tiled", median_time(lambda: read_ply(big), 2)))
        cloud, _ = read_ply(big)
        rows.append((f"  detect_up tiled ({cloud.n:,})", median_time(lambda: detect_up(cloud, source_path=big),
                                                                    max(3, repeat // 2))))
        frame = CanonicalFrame.for_up("-y")
        rows.append(("  to_canonical tiled", median_time(lambda: frame.to_canonical(cloud), 2)))
        rows.append(("load_scene_file tiled (all of the above)", median_time(lambda: load_scene_file(big), 2)))
    return rows


def timings(repeat: int, tiled: bool) -> bool:
    rows = [timed_detection(SCENES / "plant.ply", repeat),
            timed_detection(SCENES / "extra" / "playbot_lod0.ply", repeat)]
    ok, verdict = True, ""
    if tiled:
        big = tiled_rows(repeat)
        rows += big
        detect, load = dict(big)[next(k for k, _ in big if "detect_up" in k)], big[-1][1]
        ok = detect[0] < DETECT_BUDGET_S and load[0] <= LOAD_BUDGET_S
        verdict = (f"3M: detection {detect[0]:.2f} s wall / {detect[1]:.2f} s CPU (target well under "
                   f"{DETECT_BUDGET_S:g} s), whole load {load[0]:.2f} s wall / {load[1]:.2f} s CPU "
                   f"(target <= {LOAD_BUDGET_S:g} s): {'PASS' if ok else 'FAIL'}")
    width = max(len(r[0]) for r in rows)
    print(f"\n{'step':<{width}}  median wall s  median CPU s")
    for name, (wall, cpu) in rows:
        print(f"{name:<{width}}  {wall:12.3f}  {cpu:12.3f}")
    if verdict:
        print(verdict)
    return ok


def main() -> None:
    from pvfx_mcp.scene import load_default_scene, load_scene_file

    parser = argparse.ArgumentParser()
    parser.add_argument("--extra", action="append", default=[], metavar="PATH=UP",
                        help="another capture and its true up axis (e.g. biker.ply=-y); read with load_scene_file")
    parser.add_argument("--render", type=Path, help="write each case, stood on its detected up, as a PNG here")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-tiled", action="store_true", help="skip the 3M tiled-scene timings")
    args = parser.parse_args()
    if not SCENES.exists():
        raise SystemExit(f"{SCENES} is absent: the benchmark reads the real captures from ../shared")

    cases = []
    for case in shared_captures(SCENES) + floorless_objects(SCENES):
        # A crop of a file as trained keeps its frame, so it gets the file's convention but not its sidecars.
        kw = {"source_path": case.path} if case.kind == "capture" else {"convention": TRUE_UP}
        cases.append((case.name, case.load(), TRUE_UP, kw))
    cases.append(("tabletop (built-in, +z)", load_default_scene().cloud, "+z", {"convention": None}))
    for spec in args.extra:
        path, _, up = spec.rpartition("=")
        scene = load_scene_file(path, up=up)  # read it in its file frame (the stated up is not used below)
        cases.append((Path(path).name, scene.file_cloud(), up, {"source_path": Path(path)}))
    ok = accuracy(cases, args.render)
    ok &= timings(args.repeat, not args.no_tiled)
    print("\nall targets met" if ok else "\nSOME TARGETS MISSED")


if __name__ == "__main__":
    main()
