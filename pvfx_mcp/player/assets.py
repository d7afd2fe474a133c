"""The built player page (``player/`` bundled by ``player/build.mjs`` at install time)."""

from __future__ import annotations

import html
from pathlib import Path

PLAYER_HTML = Path(__file__).parent / "static" / "player.html"
BUILD_HINT = ("the player page was not built: install Node.js 20+ and npm, then reinstall pvfx "
              "(pip install -e .) or run `npm install && node build.mjs` in player/")


def built() -> bool:
    return PLAYER_HTML.is_file()


def player_html() -> str:
    """The page; where it was not built, a page that says so (the tools still return images and text)."""
    if built():
        return PLAYER_HTML.read_text(encoding="utf-8")
    return ("<!doctype html><meta charset='utf-8'><title>pvfx player</title>"
            "<body style='font:14px system-ui;padding:12px'><strong>The pvfx player is not installed</strong>"
            f"<p>{html.escape(BUILD_HINT)}.</p></body>")


def require_built() -> str:
    from pvfx_mcp.errors import PvfxError

    if not built():
        raise PvfxError(BUILD_HINT)
    return PLAYER_HTML.read_text(encoding="utf-8")
