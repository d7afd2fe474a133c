"""`pvfx-mcp convert IN OUT`: a scene file from one format to another, through the scene registry.

The same readers (and dirty-data pass) as ``load_scene`` and the same writers
as the frame exports. Coordinates are copied as stored (the file's own frame,
no up axis applied), as PlayCanvas's splat-transform and Niantic's converters do.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pvfx_mcp.errors import SceneFormatError

NAME = "convert"
HELP = "convert a 3DGS scene file between formats (reads any format pvfx reads, writes .ply, .splat, .spz)"


def _formats_epilog() -> str:
    from pvfx_mcp.scene.formats import formats_table

    return "formats:\n" + formats_table()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from pvfx_mcp.scene.formats import readable_text, writable_text

    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = _formats_epilog()
    parser.add_argument("input", metavar="IN", help=f"the scene to read: {readable_text()}, or a built-in scene")
    parser.add_argument("output", metavar="OUT", help=f"the file to write; its name picks the format: {writable_text()}")
    parser.add_argument("--spz-version", type=int, choices=(2, 3, 4), default=None,
                        help="SPZ version to write (default 3: gzip, read by every SPZ reader; 4: zstd)")
    parser.add_argument("-w", "--overwrite", action="store_true", help="replace OUT if it exists")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    from pvfx_mcp.scene import load_scene
    from pvfx_mcp.scene.formats import BY_NAME, check_path_text, format_for_name, read_scene, write_scene
    from pvfx_mcp.scene.formats.registry import writable_text

    check_path_text(args.input)
    check_path_text(args.output)
    out = Path(args.output)
    fmt = format_for_name(out.name)
    if fmt is None or fmt.writer is None:
        raise SceneFormatError(f"cannot write {out}: pvfx writes {writable_text()} (the name picks the format)")
    src = Path(args.input)
    if out.exists() and not args.overwrite:
        raise SceneFormatError(f"{out} exists; pass --overwrite to replace it")
    if src.exists() and out.exists() and src.resolve() == out.resolve():
        raise SceneFormatError(f"{out}: the output is the input; write to another file")
    options = {}
    if args.spz_version is not None:
        if fmt.name != "spz":
            raise SceneFormatError("--spz-version applies to .spz output only")
        options["version"] = args.spz_version
    if src.exists():
        loaded = read_scene(src)
        cloud, labels, notes, read_as = loaded.cloud, loaded.label_names, loaded.notes, loaded.format.title
    else:  # a built-in scene name (load_scene says what it accepts)
        scene = load_scene(args.input)
        cloud, labels, notes, read_as = scene.file_cloud(), scene.label_names, [], "built-in scene"
    written = write_scene(cloud, out, label_names=labels, comments=[f"converted by pvfx from {src.name}"],
                          **options)
    lost = []
    if fmt.name == "splat" and cloud.sh_degree > 0:
        lost.append(f"SH degree {cloud.sh_degree} reduced to 0 (.splat stores base colour only)")
    result = {
        "input": str(src), "read_as": read_as, "output": str(written), "written_as": fmt.title,
        "gaussians": cloud.n, "sh_degree": cloud.sh_degree if fmt.name != "splat" else 0,
        "bytes": written.stat().st_size, "writes": BY_NAME[fmt.name].writes, "notes": notes + lost,
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"{src} ({read_as}) -> {written} ({fmt.title}, {result['bytes'] / 1e6:,.1f} MB): "
          f"{cloud.n:,} Gaussians, SH degree {result['sh_degree']}")
    for note in result["notes"]:
        print(f"  {note}")
    return 0
