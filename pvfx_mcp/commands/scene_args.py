"""Arguments shared by the commands that read a scene (info, render, candidates)."""

from __future__ import annotations

import argparse

from pvfx_mcp.scene import AXES, DEFAULT_SCENE_NAMES, readable_text


def add_scene_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scene", help=f"a scene file ({readable_text()}), or a built-in scene ({', '.join(DEFAULT_SCENE_NAMES)}, "
                      "builtin:NAME)"
    )


def add_up_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--up", choices=AXES,
                        help="the file's up axis, detected when omitted (write --up=-y: a bare -y reads as an option)")
