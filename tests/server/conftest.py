"""Fixtures for driving the real MCP server through real clients."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pvfx_mcp.server import build_server
from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace
from tests.conftest import SHARED
from tests.server.common import free_port, serve_args


@pytest.fixture
def workspace_dir(tmp_path) -> Path:
    return tmp_path / "workspace"


@pytest.fixture
def make_server(workspace_dir):
    """A server over a fresh workspace; it may read the real captures where ../shared exists.

    Tests that need a capture also ask for `scenes_dir` (and skip without it); the
    others run on the built-in scene, so they run in a user's clone too.
    """
    scenes = SHARED / "data" / "scenes"

    def make():
        def factory():
            ws = Workspace(workspace_dir)
            return Studio(ws, policy=AllowedRoots.of([r for r in (scenes, ws.root) if r.exists()] or [ws.root]))

        return build_server(factory)

    return make


@pytest.fixture
def http_server(workspace_dir):
    """A real `pvfx-mcp serve --http` subprocess on a free loopback port, with a bearer token."""
    port = free_port()
    token = "test-token-123"
    proc = subprocess.Popen([sys.executable, *serve_args(workspace_dir, None, "--http", "--port", str(port),
                                                         "--token", token)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env={**os.environ})
    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                break
        except OSError:
            if proc.poll() is not None:
                raise RuntimeError(proc.stderr.read().decode())
            time.sleep(0.2)
    yield f"http://127.0.0.1:{port}/mcp", token
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
