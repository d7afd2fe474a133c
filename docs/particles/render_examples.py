"""Renders the README's particle sheets: each worked example of prompts/particles.md on the built-in scene.

    python docs/particles/render_examples.py [--out docs/particles]

Through the Studio (what the MCP tools call): an animation per prompt, a selection track (at rest, or the
debris) and an emitter track, render_snapshots (front view, six times), saved as the JPEG the client gets.
"""

from __future__ import annotations

import argparse
import re
import tempfile
from pathlib import Path

from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace

ROOT = Path(__file__).resolve().parents[2]
STILL = "def centers(t, xyz, ctx):\n    return xyz.copy()\n"
# name: (label of the source, the example for the first track (None: at rest), the emitter's example, views)
SHEETS = {
    "smoke_mug": ("mug", None, "smoke_mug", ["front-right"]),
    "sparks_bulldozer": ("bulldozer", None, "sparks_bulldozer", ["left"]),
    "fire_vase": ("vase", None, "fire_vase", ["front"]),
    "snow_plant": ("plant", None, "snow_plant", ["front"]),
    "powder_keg": ("mug", "powder_keg_debris", "powder_keg_smoke", ["front-left"]),
}
TIMES = [0.0, 0.8, 1.4, 2.2, 3.0, 4.0]


def example(name: str) -> str:
    md = (ROOT / "prompts" / "particles.md").read_text()
    return re.search(rf"^## {name}:.*?```python\n(.*?)```", md, re.S | re.M).group(1)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "particles")
    ap.add_argument("--only", nargs="*")
    args = ap.parse_args()
    ws = Path(tempfile.mkdtemp()) / "ws"
    studio = Studio(Workspace(ws), policy=AllowedRoots.of([ws]))
    try:
        scene_id = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
        for name, (label, first, emitter, views) in SHEETS.items():
            if args.only and name not in args.only:
                continue
            sel = studio.select(scene_id, label=label, preview=False)[0]["selection_id"]
            anim = studio.propose_phases(scene_id, name.replace("_", " "), selection_id=sel, duration=4.0,
                                         phases=[{"title": "still", "start": 0.0, "end": 1.0},
                                                 {"title": "effect", "start": 1.0, "end": 4.0}])["animation_id"]
            studio.set_field(anim, example(first) if first else STILL)
            studio.propose_phases(None, name, animation_id=anim, track="fx", track_kind="emitter", selection_id=sel)
            print(studio.set_field(anim, example(emitter), track="fx")["summary"])
            info, (image,) = studio.render_snapshots(anim, times=TIMES, views=views, size=300)
            path = args.out / f"{name}.jpg"
            path.write_bytes(image.data)
            print(f"{path}: {info['width']}x{info['height']}, {len(image.data) // 1024} KiB")
    finally:
        studio.close()


if __name__ == "__main__":
    main()
