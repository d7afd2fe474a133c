"""Layout: median seconds of the layout build, the facts and each placement on the built-in scene (prints; not a test).

    python benchmarks/bench_layout.py [--repeat 5]

The layout build includes find_candidates (its reference, timed in the same run,
is the ratio column's denominator: the layout's own share is what is left). The
placements are the issue's three prompts plus the other relations. The machine
is shared: compare ratios within a run, not absolute numbers.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from pvfx_mcp.layout import NamedSelection, build_entities, build_layout, layout_facts, place, resolve_entity
from pvfx_mcp.scene import load_default_scene
from pvfx_mcp.scene.default_scene import BALL_AT, BULLDOZER_AT, MUG_AT, VASE_AT
from pvfx_mcp.selection.candidates import find_candidates


def median_s(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def named(layout):
    def near(xy, above=None, skip=()):
        pool = [c for c in layout.candidates.candidates if c.id not in skip and (above is None or c.center[2] > above)]
        return min(pool, key=lambda c: np.hypot(c.center[0] - xy[0], c.center[1] - xy[1]))

    sups = sorted(layout.candidates.supports, key=lambda s: s.height)
    vase = near(VASE_AT)
    plant = near(VASE_AT, above=0.95, skip=(vase.id,))
    return build_entities(layout, [
        NamedSelection("floor", "s1", sups[0].mask), NamedSelection("table", "s2", sups[-1].mask),
        NamedSelection("vase", "s3", vase.mask | plant.mask),
        NamedSelection("bulldozer", "s4", near(BULLDOZER_AT).mask, (1.0, 0.0, 0.0)),
        NamedSelection("ball", "s5", near(BALL_AT).mask), NamedSelection("mug", "s6", near(MUG_AT).mask)])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    cloud = load_default_scene().cloud
    ref = median_s(lambda: find_candidates(cloud), args.repeat)
    build = median_s(lambda: build_layout(cloud), args.repeat)
    layout = build_layout(cloud)
    entities = named(layout)
    rows = [("find_candidates (reference)", ref), ("build_layout (incl. find_candidates)", build),
            ("layout_facts", median_s(lambda: layout_facts(layout, entities), args.repeat))]
    cases = [("vase", "under", "table", None), ("ball", "beside", "mug", None),
             ("bulldozer", "at_edge", "table", "left"), ("ball", "in_front_of", "mug", None),
             ("ball", "on", "floor", None), ("mug", "left_of", "bulldozer", None)]
    for obj, rel, tgt, direction in cases:
        o, t = resolve_entity(entities, obj), resolve_entity(entities, tgt)
        rows.append((f"place {obj} {rel} {tgt}",
                     median_s(lambda: place(layout, entities, o, rel, t, direction=direction), args.repeat)))
    print(f"built-in tabletop, {cloud.n} Gaussians, grid {layout.grid.shape} of {layout.grid.cell:.4f}; "
          f"median of {args.repeat}")
    print(f"{'step':44s} {'median s':>9s} {'/ find_candidates':>18s}")
    for name, s in rows:
        print(f"{name:44s} {s:9.3f} {s / ref:18.2f}")


if __name__ == "__main__":
    main()
