"""pvfx's one build step: the player page (player/, its npm packages) bundled into one HTML file.

pyproject.toml holds the project; this file only adds the step, which every install of a clone runs
(`pip install -e .`, `pip install .`, a wheel build): `npm ci` in player/ (when its packages are missing or
older than the lock file), then `node player/build.mjs`, writing pvfx_mcp/player/static/player.html.
Without Node.js 20+ and npm it stops with a message saying so; PVFX_SKIP_PLAYER_BUILD=1 installs without
the player (its tools then return images and text only, and say how to build it).
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
PLAYER = ROOT / "player"
OUT = ROOT / "pvfx_mcp" / "player" / "static" / "player.html"
SKIP = "PVFX_SKIP_PLAYER_BUILD"


def _fail(message: str) -> None:
    raise SystemExit(f"\npvfx: building the player page failed: {message}\n"
                     f"Install Node.js 20 or newer with npm (e.g. `apt-get install nodejs npm`) and try again, "
                     f"or set {SKIP}=1 to install pvfx without the in-chat player.\n")


def build_player() -> None:
    if os.environ.get(SKIP) == "1":
        print(f"pvfx: {SKIP}=1: the player page is not built", file=sys.stderr)
        return
    if not (PLAYER / "package.json").is_file():
        if OUT.is_file():
            return  # an sdist or wheel that already carries the built page
        _fail("player/package.json is missing from this source tree")
    node, npm = shutil.which("node"), shutil.which("npm")
    if not node or not npm:
        _fail("`node` and `npm` were not found on PATH")
    version = subprocess.run([node, "--version"], capture_output=True, text=True).stdout.strip()
    if not version.startswith("v") or int(version[1:].split(".")[0]) < 20:
        _fail(f"Node.js {version or '(unknown)'} is too old: the player's packages need 20 or newer")
    lock = PLAYER / "package-lock.json"
    installed = PLAYER / "node_modules" / ".package-lock.json"
    if not installed.is_file() or installed.stat().st_mtime < lock.stat().st_mtime:
        done = subprocess.run([npm, "ci", "--no-audit", "--no-fund", "--loglevel=error"], cwd=PLAYER,
                              capture_output=True, text=True)
        if done.returncode != 0:
            _fail(f"`npm ci` in player/ exited with {done.returncode}:\n{done.stderr.strip()[-2000:]}")
    done = subprocess.run([node, str(PLAYER / "build.mjs"), "--out", str(OUT)], cwd=PLAYER,
                          capture_output=True, text=True)
    if done.returncode != 0:
        _fail(f"`node player/build.mjs` exited with {done.returncode}:\n{done.stderr.strip()[-2000:]}")
    print(done.stdout.strip(), file=sys.stderr)


class BuildPyWithPlayer(build_py):
    def run(self):
        build_player()
        super().run()


setup(cmdclass={"build_py": BuildPyWithPlayer})
