"""`pvfx-mcp` console script: one sub-command per module in pvfx_mcp.commands.

Each command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``. User errors (PvfxError) print one line, exit status 2.
Output piped into a reader that stops early (``pvfx-mcp info X | head -1``)
ends quietly with status 141, as a SIGPIPE would.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from pvfx_mcp import __version__
from pvfx_mcp.errors import PvfxError

EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a writer whose reader went away

COMMAND_MODULES = [
    "pvfx_mcp.commands.info",
    "pvfx_mcp.commands.render",
    "pvfx_mcp.commands.check_field",
    "pvfx_mcp.commands.candidates",
    "pvfx_mcp.commands.convert",
    "pvfx_mcp.commands.serve",
    "pvfx_mcp.commands.demo",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pvfx-mcp",
        description="Animate 3D Gaussian Splatting scenes from text (MCP server and tools).",
    )
    parser.add_argument("--version", action="version", version=f"pvfx-mcp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a command still being built
            if exc.name == name:
                continue
            raise
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        status = int(args._run(args) or 0)
        sys.stdout.flush()  # a closed pipe shows up here, inside the handler below, not at exit
        return status
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except PvfxError as exc:
        print(f"pvfx-mcp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush does not raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    raise SystemExit(main())
