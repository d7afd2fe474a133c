"""Tracks: median seconds of a contact sheet and of whole-scene frames for one track vs two (prints; not a test).

    python benchmarks/bench_tracks.py [--repeat 3]

The built-in scene's ball rolls into the mug, the mug tips when the ball reaches it (its code reads
the ball's track: the centroid path is evaluated first). Rows: the ball alone (one track: the
single-object path, with level of detail on large scenes), the same through the timeline with the mug
at rest (a second track without code), and both moving. The ratio column is each row over the first,
measured in the same run (the machine is shared: compare ratios, not absolute numbers).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pvfx_mcp.studio import Studio  # noqa: E402
from pvfx_mcp.workspace import AllowedRoots, Workspace  # noqa: E402
from tests.server.test_tracks_mcp import PHASES, ROLL, TIP_WHEN_HIT  # noqa: E402

TIMES = [0.0, 1.0, 2.0, 2.6, 4.0]


def median_s(fn, repeat: int) -> float:
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        studio = Studio(Workspace(Path(tmp) / "ws"), policy=AllowedRoots.of([Path(tmp)]))
        try:
            scene = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
            for name in ("ball", "mug"):
                studio.select(scene, label=name, name=name, preview=False)
            one = studio.propose_phases(scene, "ball", phases=PHASES, selection_id="ball", track="ball")
            one = one["animation_id"]
            studio.set_field(one, ROLL)
            rest = studio.propose_phases(scene, "ball", phases=PHASES, selection_id="ball", track="ball")
            rest = rest["animation_id"]
            studio.set_field(rest, ROLL)
            studio.put_track(rest, "mug", selection_id="mug", reads=["ball"])
            both = studio.propose_phases(scene, "ball", phases=PHASES, selection_id="ball", track="ball")
            both = both["animation_id"]
            studio.set_field(both, ROLL)
            studio.put_track(both, "mug", selection_id="mug", reads=["ball"])
            studio.set_field(both, TIP_WHEN_HIT, track="mug")
            cases = []
            for label, anim in (("ball alone (1 track)", one), ("ball + mug at rest", rest),
                                ("ball + mug tipping (reads ball)", both)):
                a = studio.animation(anim)
                ver = a.hypothesis("A").current_version()

                def sheet(anim=anim):
                    studio.render_snapshots(anim, times=TIMES, views=["front", "left"], size=256)

                def frames(a=a, ver=ver):
                    for _ in studio.timeline(a, ver).iter_frames(TIMES):
                        pass

                sheet()  # warm: workers, static passes
                cases.append((label, sheet, frames, [], []))
            for _ in range(args.repeat):  # interleaved, so the shared machine's drift hits every row alike
                for _, sheet, frames, ts, tf in cases:
                    ts.append(median_s(sheet, 1))
                    tf.append(median_s(frames, 1))
            rows = [(label, statistics.median(ts), statistics.median(tf)) for label, _, _, ts, tf in cases]
            base_sheet, base_frames = rows[0][1], rows[0][2]
            print(f"tabletop ({studio.scene(scene).cloud.n:,} Gaussians), 2 views x {len(TIMES)} times at 256 px, "
                  f"median of {args.repeat}; machine shared")
            print(f"{'':36s} {'sheet s':>9s} {'ratio':>6s} {'frames s':>9s} {'ratio':>6s}")
            for label, s, f in rows:
                print(f"{label:36s} {s:9.3f} {s / base_sheet:6.2f} {f:9.3f} {f / base_frames:6.2f}")
        finally:
            studio.close()


if __name__ == "__main__":
    main()
