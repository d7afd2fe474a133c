"""What a 50k-particle emitter adds to a 16-cell render_snapshots sheet on a real capture (target: <= 30%).

    python benchmarks/bench_particles.py [--scene ../shared/data/scenes/plant.ply] [--repeats 3] [--k 50000]

Through the Studio (the core the MCP tools call): one animation whose first track moves the capture's
first candidate, rendered as a 16-cell sheet (16 times x the front view); then the same animation with an
emitter track of K particles from that candidate, rendered again. Prints the median seconds of each (after
one warm-up render each) and the ratio, and the particle field's own share (its evaluation alone).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace

ROOT = Path(__file__).resolve().parents[1]
SWAY = """
def centers(t, xyz, ctx):
    a = 0.15 * np.sin(2.0 * np.pi * t / ctx.duration)
    d = xyz - ctx.center
    out = xyz.copy()
    out[:, 0] = ctx.center[0] + np.cos(a) * d[:, 0] - np.sin(a) * d[:, 1]
    out[:, 1] = ctx.center[1] + np.sin(a) * d[:, 0] + np.cos(a) * d[:, 1]
    return out
"""
EMITTER = """
PARTICLES = {k}

def life(t, ctx):  # every particle alive over the whole clip: K splats in every cell
    return particle_life(t, ctx, start=-2.0, end=0.0, lifetime=8.0, spread=0.0)

def particle_centers(t, ctx):
    age, frac, alive = life(t, ctx)
    s = ctx.extent.max()
    a = np.maximum(age, 0.0)
    src = ctx.xyz[(ctx.pid * 7919) % ctx.n]
    p = src + np.stack([0.0 * a, 0.0 * a, 0.4 * s * a], axis=1)
    return p + 0.2 * s * a[:, None] * curl_noise(p, t, scale=0.3 * s)

def particle_colors(t, ctx):
    age, frac, alive = life(t, ctx)
    return fire_ramp(frac)

def particle_opacities(t, ctx):
    age, frac, alive = life(t, ctx)
    return alive * 0.4 * (1.0 - 0.5 * frac)

def particle_sizes(t, ctx):
    return np.full(ctx.k, 0.01 * ctx.extent.max())
"""
TIMES = [round(4.0 * i / 15, 4) for i in range(16)]


def timed(fn, repeats: int) -> list[float]:
    fn()  # warm-up: static passes, workers, layout
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", type=Path, default=ROOT.parent / "shared" / "data" / "scenes" / "plant.ply")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--k", type=int, default=50_000)
    args = ap.parse_args()
    ws = Path(tempfile.mkdtemp()) / "ws"
    studio = Studio(Workspace(ws), policy=AllowedRoots.of([args.scene.resolve().parent, ws]))
    try:
        scene_id = studio.load_scene(str(args.scene), overview=False)[0]["scene_id"]
        sel = studio.select(scene_id, candidate=1, preview=False)[0]
        anim = studio.propose_phases(scene_id, "sway", phases=[{"title": "sway", "start": 0.0, "end": 4.0}],
                                     selection_id=sel["selection_id"], duration=4.0)["animation_id"]
        studio.set_field(anim, SWAY)
        sheet = lambda: studio.render_snapshots(anim, times=TIMES, views=["front"])  # noqa: E731
        base = timed(sheet, args.repeats)
        studio.propose_phases(None, "sway and emit", animation_id=anim, track="fx", track_kind="emitter",
                              selection_id=sel["selection_id"])
        studio.set_field(anim, EMITTER.format(k=args.k), track="fx")
        info, _ = sheet()
        with_fx = timed(sheet, args.repeats)
        a = studio.animation(anim)
        tl = studio.timeline(a, a.hypothesis("A").current_version())
        fx = next(s for s in tl.sources if s.kind == "emitter")
        t0 = time.perf_counter()
        clouds = fx.clouds(TIMES)
        field_s = time.perf_counter() - t0
        live = [c.n for c in clouds]
    finally:
        studio.close()
    b, w = statistics.median(base), statistics.median(with_fx)
    print(f"scene {args.scene.name}: {sel['count']:,} Gaussians selected; sheet {info['width']}x{info['height']}, "
          f"16 cells (machine shared and loaded: compare the ratio, not the seconds)")
    print(f"sheet without emitter: median {b:.2f} s  {[round(x, 2) for x in base]}")
    print(f"sheet with a {args.k:,}-particle emitter: median {w:.2f} s  {[round(x, 2) for x in with_fx]}")
    print(f"live particles per cell: min {min(live):,} median {int(np.median(live)):,} max {max(live):,}")
    print(f"particle fields + splats alone for the 16 times: {field_s:.2f} s")
    print(f"added: {100.0 * (w - b) / b:+.1f}% (target <= +30%)")


if __name__ == "__main__":
    main()
