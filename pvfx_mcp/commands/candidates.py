"""`pvfx-mcp candidates SCENE`: split a scene into candidate objects and draw a set-of-marks image.

Prints the candidate table (id, Gaussians, colour, centre, bbox) and the support
surfaces that were removed (floor, table top, mat); ``--out`` writes the
set-of-marks views side by side (each candidate tinted and numbered).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene import load_scene

from pvfx_mcp.commands.scene_args import add_scene_argument, add_up_argument

NAME = "candidates"
HELP = "List candidate objects of a scene (supports removed, clusters numbered) and write a set-of-marks image."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scene_argument(parser)
    add_up_argument(parser)
    parser.add_argument("--out", help="write the set-of-marks image here (.png or .jpg)")
    parser.add_argument("--views", default="front-left,front-right,top",
                        help="comma-separated named views for --out (default front-left,front-right,top)")
    parser.add_argument("--size", type=int, default=512, help="pixels per view for --out (default 512)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:+.3f}" for x in v) + ")"


def run(args) -> int:
    from pvfx_mcp.selection.candidates import find_candidates

    out_path = Path(args.out) if args.out else None
    if out_path is not None and out_path.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise InvalidArgument(f"--out {out_path}: use a .png or .jpg file name")
    views = [v.strip() for v in str(args.views).split(",") if v.strip()]
    scene = load_scene(args.scene, up=args.up)
    t0 = time.perf_counter()
    cands = find_candidates(scene.cloud)
    seconds = time.perf_counter() - t0
    if out_path is not None:
        from PIL import Image

        from pvfx_mcp.selection.marks import set_of_marks, side_by_side

        marked = set_of_marks(scene.cloud, cands, views=views, size=args.size)
        out_path.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(side_by_side([m.image for m in marked])).save(out_path)
    if args.json:
        data = {"scene": scene.source, "gaussians": scene.cloud.n, "seconds": round(seconds, 3), **cands.as_dict()}
        if out_path is not None:
            data["marks"] = str(out_path)
        print(json.dumps(data, indent=2))
        return 0
    print(f"{scene.source}: {scene.cloud.n:,} Gaussians, {len(cands.candidates)} candidates, "
          f"{len(cands.supports)} support surfaces, {int(cands.floaters.sum()):,} floaters ({seconds:.2f} s)")
    print(f"{'id':>3} {'gaussians':>9}  {'colour':<13} {'centre':<26} bbox")
    for c in cands.candidates:
        print(f"{c.id:>3} {c.count:>9,}  {c.color:<13} {_fmt(c.center):<26} {_fmt(c.bbox_min)} .. {_fmt(c.bbox_max)}")
    for s in cands.supports:
        print(f"support {s.id}: {s.count:,} Gaussians, {s.color}, top at z = {s.height:+.3f}, "
              f"extent {_fmt(s.bbox_min)} .. {_fmt(s.bbox_max)}")
    if not cands.candidates:
        print("warning: no candidate objects found (is the up axis right? see --up)")
    if out_path is not None:
        print(f"set-of-marks image: {out_path} (views: {', '.join(views)})")
    return 0
