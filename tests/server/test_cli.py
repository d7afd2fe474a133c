"""The console script, as a user meets it: version, piped output, serve's warnings and errors."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

from pvfx_mcp import __version__
from pvfx_mcp.commands.serve import warn_missing_roots

CLI = [sys.executable, "-m", "pvfx_mcp"]


def run(*args, **kw):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=300, **kw)


def test_version():
    p = run("--version")
    assert p.returncode == 0 and p.stdout.strip() == f"pvfx-mcp {__version__}"


def test_output_into_a_closed_pipe_ends_quietly():
    """`pvfx-mcp info X | head -1`: the reader goes away; no BrokenPipe traceback."""
    proc = subprocess.Popen([*CLI, "info", "tabletop"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before the first write
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 141, err.decode()
    assert b"Traceback" not in err and b"BrokenPipe" not in err, err.decode()


def test_missing_allowed_root_warns(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("PVFX_ALLOWED_ROOTS", str(tmp_path / "gone-too"))
    (tmp_path / "a-file").write_text("x")
    warnings = warn_missing_roots([str(tmp_path), str(tmp_path / "nope"), str(tmp_path / "a-file")])
    err = capsys.readouterr().err
    assert len(warnings) == 3 and err.count("warning") == 3
    assert f"--allow-root {tmp_path / 'nope'} does not exist" in err
    assert "is not a folder" in err and f"PVFX_ALLOWED_ROOTS {tmp_path / 'gone-too'} does not exist" in err


def test_taken_port_is_one_clear_error(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        p = run("serve", "--http", "--port", str(port), "--workspace", str(tmp_path / "ws"),
                env={**os.environ, "PVFX_ALLOWED_ROOTS": str(tmp_path)})
    assert p.returncode == 2
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert lines == [f"pvfx-mcp serve: error: port {port} on 127.0.0.1 is already in use (another pvfx-mcp "
                     "serve?); stop it or choose another port with --port"], p.stderr
