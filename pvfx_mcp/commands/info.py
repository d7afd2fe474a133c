"""`pvfx-mcp info SCENE`: what a scene file holds and which way is up."""

from __future__ import annotations

import argparse
import json

import numpy as np

from pvfx_mcp.scene import Scene, load_scene

from pvfx_mcp.commands.scene_args import add_scene_argument, add_up_argument

NAME = "info"
HELP = "Describe a 3DGS scene: Gaussian count, SH degree, bounding boxes, up axis, labels."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scene_argument(parser)
    add_up_argument(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def scene_info(scene: Scene) -> dict:
    file_lo, file_hi = scene.file_cloud().bbox()
    lo, hi = scene.cloud.bbox()
    info = {
        "name": scene.name,
        "source": scene.source,
        "format": scene.format,
        "gaussians": scene.cloud.n,
        "sh_degree": scene.cloud.sh_degree,
        "bbox_file": {"min": _r(file_lo), "max": _r(file_hi)},
        "bbox_canonical": {"min": _r(lo), "max": _r(hi)},
        "up": {
            "axis": scene.frame.up_axis,
            "confidence": round(float(scene.frame.confidence), 3),
            "method": scene.frame.method,
            "cue": scene.frame.cue,
        },
        "labels": None,
    }
    if scene.labels is not None:
        ids, counts = np.unique(scene.labels, return_counts=True)
        info["labels"] = [
            {"id": int(i), "name": scene.label_names.get(int(i), f"label_{int(i)}"), "gaussians": int(c)}
            for i, c in zip(ids, counts)
        ]
    return info


def _r(v) -> list[float]:
    return [round(float(x), 4) for x in v]


def run(args: argparse.Namespace) -> int:
    info = scene_info(load_scene(args.scene, up=args.up))
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    up = info["up"]
    lines = [
        f"scene      {info['name']} ({info['format']}, {info['source']})",
        f"gaussians  {info['gaussians']:,}",
        f"SH degree  {info['sh_degree']}",
        f"bbox file  {info['bbox_file']['min']} -> {info['bbox_file']['max']}",
        f"bbox canon {info['bbox_canonical']['min']} -> {info['bbox_canonical']['max']}  (+z up, +x forward, +y left)",
        f"up axis    {up['axis']} ({up['method']}, confidence {up['confidence']:.2f}): {up['cue']}",
    ]
    if info["labels"]:
        lines.append("labels     " + ", ".join(f"{x['id']}={x['name']} ({x['gaussians']:,})" for x in info["labels"]))
    print("\n".join(lines))
    return 0
