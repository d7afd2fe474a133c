"""Fixtures for the player tests: a Studio over a fresh workspace that may read the real captures."""

from __future__ import annotations

import pytest

from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace
from tests.conftest import SHARED


@pytest.fixture
def studio(tmp_path):
    ws = Workspace(tmp_path / "workspace")
    roots = [r for r in (SHARED / "data" / "scenes", tmp_path) if r.exists()]
    s = Studio(ws, policy=AllowedRoots.of(roots))
    yield s
    s.close()


# The server tests' fixtures (a real MCPServer over a fresh workspace).
from tests.server.conftest import make_server, workspace_dir  # noqa: E402,F401
