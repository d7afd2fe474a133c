"""`pvfx-mcp serve`: the MCP server over stdio (default) or streamable HTTP."""

from __future__ import annotations

import argparse
import errno
import hmac
import logging
import os
import socket
import sys
import time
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
    p.add_argument("--ray", default=os.environ.get("PVFX_RAY_ADDRESS"), metavar="ADDRESS",
                   help="render export frames as Ray tasks: 'local' (a Ray instance on this machine) or a cluster "
                        "address (default: $PVFX_RAY_ADDRESS; unset: in-process). Needs pip install 'pvfx[ray]'")
    p.add_argument("--log-level", default="WARNING", choices=["DEBUG", "INFO", "WARNING", "ERROR"])


def make_studio_factory(workspace: Path | None, allow_roots: list[str] | None, ray: str | None = None):
    def factory():
        from pvfx_mcp.export.ray_frames import from_environment
        from pvfx_mcp.studio import Studio
        from pvfx_mcp.workspace import AllowedRoots, Workspace

        ws = Workspace(workspace)  # None: $PVFX_WORKSPACE, else ~/.local/share/pvfx/workspace
        # Ray is joined lazily (first export), so the server starts as fast without it.
        return Studio(ws, policy=AllowedRoots.configure(allow_roots or (), workspace=ws.root),
                      ray_frames=from_environment(ray or ""))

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


def warn_missing_roots(roots: list[str] | None) -> list[str]:
    """Warn (stderr) about allowed roots that are not folders: load_scene could read nothing there."""
    from pvfx_mcp.workspace.paths import roots_from_env

    given = [("--allow-root", Path(os.path.expanduser(r))) for r in roots or ()]
    given += [("PVFX_ALLOWED_ROOTS", r) for r in roots_from_env()]
    warnings = []
    for source, root in given:
        if not root.is_dir():
            what = "is not a folder" if root.exists() else "does not exist"
            warnings.append(f"pvfx-mcp serve: warning: {source} {root} {what}; load_scene can read nothing there")
    for w in warnings:
        print(w, file=sys.stderr)
    return warnings


def bind_socket(host: str, port: int) -> socket.socket:
    """Bind the HTTP port before the server starts, so a taken port is one clear error (PortTaken)."""
    try:
        family, kind, proto, _, addr = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except socket.gaierror as exc:
        raise PortTaken(f"cannot listen on {host!r}: {exc.strerror or exc}; give --host an address such as "
                        "127.0.0.1") from None
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(addr)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise PortTaken(f"port {port} on {host} is already in use (another pvfx-mcp serve?); stop it or "
                            f"choose another port with --port") from None
        raise PortTaken(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    return sock


class PortTaken(Exception):
    """The HTTP address cannot be bound (in use, not permitted, unknown host)."""


MALLOC_ARENAS = 2
TRIM_EVERY_S = 10.0
# Blocks up to this come from the heap and stay there until the next trim (PVFX_HEAP_KEEP_MB). A thread's heap
# holds blocks up to 64 MB at most (larger ones are mapped whatever this says); 256 raised the 3M peak 0.2 GB.
HEAP_KEEP_MB = 64
_M_ARENA_MAX = -8  # glibc's mallopt parameters
_M_MMAP_THRESHOLD = -3
_M_TRIM_THRESHOLD = -1


def _libc():
    if not sys.platform.startswith("linux"):
        return None
    try:
        import ctypes

        return ctypes.CDLL("libc.so.6")
    except OSError:
        return None


HEAP_KEEP_MAX_MB = 2047  # mallopt takes a C int


def heap_keep_bytes() -> int:
    """``PVFX_HEAP_KEEP_MB`` (0: glibc's defaults, at most ``HEAP_KEEP_MAX_MB``) in bytes; default
    ``HEAP_KEEP_MB``. A value that is not a whole number in range is named on stderr and the default used."""
    raw = os.environ.get("PVFX_HEAP_KEEP_MB", "").strip()
    if not raw:
        return HEAP_KEEP_MB << 20
    if raw.isdigit() and int(raw) <= HEAP_KEEP_MAX_MB:
        return int(raw) << 20
    print(f"pvfx-mcp: PVFX_HEAP_KEEP_MB={raw!r} is not a whole number of MB from 0 to {HEAP_KEEP_MAX_MB}; "
          f"using {HEAP_KEEP_MB}", file=sys.stderr)
    return HEAP_KEEP_MB << 20


def bound_native_memory(arenas: int = MALLOC_ARENAS, trim_every_s: float = TRIM_EVERY_S,
                        heap_keep: int | None = None) -> bool:
    """Keep a long-running server's native heap from creeping, and its renders from faulting in fresh pages
    (glibc only; a no-op elsewhere).

    Tool calls run in a pool of worker threads; with glibc's default (8 arenas per core) each thread
    that renders keeps an arena of freed frame buffers, and freed pages stay resident until trimmed.
    So: at most ``arenas`` arenas for the threads started from now on (``MALLOC_ARENA_MAX`` in the
    environment wins), and a daemon thread that hands free pages back every ``trim_every_s`` seconds.
    In the soak test the server grew 19% in 150 s with glibc's defaults, 7% with 2 arenas.

    A render's temporaries are tens of MB each (a 1M-Gaussian frame: 6M tile pairs). glibc maps every
    block over 32 MB afresh and unmaps it when freed, and gives the heap's free top back past 128 KB, so
    each render faulted its pages in again: on a thread, 40 rounds of a 40 MB and a 10 MB tensor made 425k
    page faults, 71k with blocks up to ``heap_keep`` bytes (default ``heap_keep_bytes()``) kept in the heap.
    A warm 3M sheet took 16.9 CPU seconds instead of 19.1. The trim thread still hands the free pages back
    every ``trim_every_s`` (``MALLOC_MMAP_THRESHOLD_`` or ``GLIBC_TUNABLES`` in the environment win).
    Returns whether it applied."""
    libc = _libc()
    if libc is None or not hasattr(libc, "mallopt"):
        return False
    if not os.environ.get("MALLOC_ARENA_MAX"):
        libc.mallopt(_M_ARENA_MAX, int(arenas))
    tuned = "glibc.malloc" in os.environ.get("GLIBC_TUNABLES", "") or os.environ.get("MALLOC_MMAP_THRESHOLD_")
    keep = heap_keep_bytes() if heap_keep is None else int(heap_keep)
    if keep > 0 and not tuned:
        libc.mallopt(_M_MMAP_THRESHOLD, keep)
        libc.mallopt(_M_TRIM_THRESHOLD, keep)
    if hasattr(libc, "malloc_trim") and trim_every_s > 0:
        import threading

        def trim():
            while True:
                time.sleep(trim_every_s)
                libc.malloc_trim(0)

        threading.Thread(target=trim, name="pvfx-malloc-trim", daemon=True).start()
    return True


def run(args: argparse.Namespace) -> int:
    from pvfx_mcp.server import build_server

    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    warn_missing_roots(args.allow_root)
    bound_native_memory()
    if not args.http:
        server = build_server(make_studio_factory(args.workspace, args.allow_root, args.ray))
        server.run()  # stdio: stdout is the wire; logs go to stderr
        return 0
    import uvicorn

    if args.host not in ("127.0.0.1", "localhost", "::1") and not args.token:
        print("pvfx-mcp serve: refusing to listen beyond loopback without --token", file=sys.stderr)
        return 2
    try:
        sock = bind_socket(args.host, args.port)
    except PortTaken as exc:
        print(f"pvfx-mcp serve: error: {exc}", file=sys.stderr)
        return 2
    server = build_server(make_studio_factory(args.workspace, args.allow_root, args.ray))
    app = server.streamable_http_app(streamable_http_path=args.path, host=args.host)
    if args.token:
        app = BearerAuth(app, args.token)
    print(f"pvfx MCP server on http://{args.host}:{args.port}{args.path}", file=sys.stderr)
    config = uvicorn.Config(app, log_level=args.log_level.lower())
    uvicorn.Server(config).run(sockets=[sock])
    return 0
