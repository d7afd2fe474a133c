"""`pvfx-mcp demo`: the paper's five prompts played through the MCP tools by a scripted model."""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

NAME = "demo"
HELP = ("Play a whole session (five prompts, two hypotheses each, scores, a refinement, MP4s) on the built-in "
        "scene or --scene PATH, through the real MCP tools.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    from pvfx_mcp.scene.formats import readable_text

    p.add_argument("--scene", default=None,
                   help=f"a scene file ({readable_text()}) to animate instead of the built-in tabletop")
    p.add_argument("--up", default=None, help="the scene file's up axis (+x -x +y -y +z -z); default: detected")
    p.add_argument("--out", type=Path, default=Path("pvfx-out"), help="output folder (default ./pvfx-out)")


def run(args: argparse.Namespace) -> int:
    import anyio

    from pvfx_mcp.demo.runner import ProgressBar, play, write_report
    from pvfx_mcp.errors import InvalidArgument
    from pvfx_mcp.server import build_server
    from pvfx_mcp.studio import Studio
    from pvfx_mcp.workspace import AllowedRoots, Workspace

    out = args.out.resolve()
    roots = [Path.cwd()]
    scene = None
    if args.scene:
        path = Path(args.scene).expanduser().resolve()
        if not path.is_file():
            raise InvalidArgument(f"{args.scene}: no such scene file")
        roots.append(path.parent)
        scene = str(path)
    ws_dir = out / "workspace"
    if ws_dir.exists():  # each demo run starts from a clean workspace
        shutil.rmtree(ws_dir)

    def factory():
        ws = Workspace(ws_dir)
        return Studio(ws, policy=AllowedRoots.of(roots + [ws.root]))

    server = build_server(factory)
    bar = ProgressBar(total=2 + 5 * 6 + 1)
    start = time.monotonic()
    results = anyio.run(play, server, out, scene, bar, args.up)
    for r in results:  # the videos beside the report, where a person looks first
        if r.video:
            dest = out / f"{r.key}.mp4"
            shutil.copyfile(r.video, dest)
            r.video = str(dest)
    report = write_report(results, out, scene or "built-in tabletop", time.monotonic() - start)
    print(f"\nDemo finished in {time.monotonic() - start:.0f} s. Outputs in {out}:")
    for r in results:
        print(f"  {r.key:<11} best {r.best:<6} {Path(r.sheet).name:<28} {Path(r.video).name}")
    print(f"  report: {report}")
    return 0
