"""`pvfx-mcp serve`: the MCP server over stdio (default) or streamable HTTP."""

from __future__ import annotations

import argparse
import hmac
import logging
import os
import sys
from pathlib import Path

NAME = "serve"
HELP = "Run the MCP server (stdio by default; --http for streamable HTTP on loopback)."


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--http", action="store_true", help="serve streamable HTTP instead of stdio")
    p.add_argument("--host", default="127.0.0.1", help="HTTP bind address (default 127.0.0.1, loopback only)")
    p.add_argument("--port", type=int, default=8765, help="HTTP port (default 8765)")
    p.add_argument("--path", default="/mcp", help="HTTP endpoint path (default /mcp)")
    p.add_argument("--token", default=os.environ.get("PVFX_TOKEN"),
                   help="require 'Authorization: Bearer TOKEN' on HTTP (default: $PVFX_TOKEN, none if unset)")
    p.add_argument("--workspace", type=Path, default=None,
                   help="where state, renders and exports live (default: $PVFX_WORKSPACE, else "
                        "$XDG_DATA_HOME/pvfx/workspace or ~/.local/share/pvfx/workspace)")
    p.add_argument("--allow-root", action="append", default=None, metavar="DIR",
                   help="a directory load_scene may read below (repeatable; default: $PVFX_ALLOWED_ROOTS, "
                        "else the current directory and your home)")
    p.add_argument("--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"])


def make_studio_factory(workspace: Path | None, allow_roots: list[str] | None):
    def factory():
        from pvfx_mcp.studio import Studio
        from pvfx_mcp.workspace import AllowedRoots, Workspace

        ws = Workspace(workspace)  # None: $PVFX_WORKSPACE, else ~/.local/share/pvfx/workspace
        return Studio(ws, policy=AllowedRoots.configure(allow_roots or (), workspace=ws.root))

    return factory


class BearerAuth:
    """ASGI middleware: reject requests without the expected bearer token (constant-time compare)."""

    def __init__(self, app, token: str):
        self.app = app
        self.expected = f"Bearer {token}".encode()

    async def __call__(self, scope, receive, send):
        if scope["type"] == "http":
            got = dict(scope.get("headers") or []).get(b"authorization", b"")
            if not hmac.compare_digest(got, self.expected):
                await send({"type": "http.response.start", "status": 401,
                            "headers": [(b"content-type", b"application/json"),
                                        (b"www-authenticate", b"Bearer")]})
                await send({"type": "http.response.body",
                            "body": b'{"error": "missing or wrong bearer token"}'})
                return
        await self.app(scope, receive, send)


def run(args: argparse.Namespace) -> int:
    from pvfx_mcp.server import build_server

    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    server = build_server(make_studio_factory(args.workspace, args.allow_root))
    if not args.http:
        server.run()  # stdio: stdout is the wire; logs go to stderr
        return 0
    import uvicorn

    if args.host not in ("127.0.0.1", "localhost", "::1") and not args.token:
        print("pvfx-mcp serve: refusing to listen beyond loopback without --token", file=sys.stderr)
        return 2
    app = server.streamable_http_app(streamable_http_path=args.path, host=args.host)
    if args.token:
        app = BearerAuth(app, args.token)
    print(f"pvfx MCP server on http://{args.host}:{args.port}{args.path}", file=sys.stderr)
    uvicorn.run(app, host=args.host, port=args.port, log_level=args.log_level.lower())
    return 0
