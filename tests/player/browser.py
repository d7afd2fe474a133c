"""Shared by the browser tests and the benchmark: the in-process server + test host, Chromium, image checks."""

from __future__ import annotations

import io
import os
import shutil
import socket
import subprocess
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
PLAYER_DIR = ROOT / "player"
HOST_HTML = """<!doctype html><html><head><meta charset="utf-8"><title>pvfx test host</title></head>
<body style="margin:0;background:#eee"><script src="host.js"></script></body></html>"""
CHROMIUM = os.environ.get("PVFX_CHROMIUM", "/usr/bin/chromium")
# Software WebGL2 (SwiftShader through ANGLE), enabled explicitly: there is no GPU here, and without these
# flags headless Chromium may give no WebGL at all (a blank canvas fails the tests).
CHROMIUM_ARGS = [
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", "--no-sandbox",
    "--disable-dev-shm-usage", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--disable-quic", "--no-first-run", "--allow-file-access-from-files",
]


def missing_browser_parts() -> str | None:
    """Why the browser tests cannot run here (None when they can)."""
    try:
        import playwright  # noqa: F401
    except ImportError:
        return "the Python package playwright is not installed (.ci/run installs it)"
    if not Path(CHROMIUM).exists():
        return f"no Chromium at {CHROMIUM} (apt-get install -y chromium; .ci/run installs it)"
    if not (PLAYER_DIR / "node_modules" / "@modelcontextprotocol" / "ext-apps").is_dir():
        return "player/node_modules is missing (pip install -e . runs npm install there)"
    from pvfx_mcp.player import assets

    if not assets.built():
        return assets.BUILD_HINT
    return None


def build_host(out_dir: Path) -> Path:
    """The test host page: tests/player/host/host.js bundled with the SDK's host side (AppBridge, Client)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    node = shutil.which("node")
    subprocess.run([node, str(PLAYER_DIR / "build.mjs"), "--out", str(out_dir / "player.html"), "--host",
                    str(out_dir)], check=True, capture_output=True, text=True)
    (out_dir / "host.html").write_text(HOST_HTML)
    return out_dir


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class AppServer:
    """The real pvfx MCP server (streamable HTTP) and the test host page on one loopback origin."""

    def __init__(self, studio_factory, host_dir: Path):
        import uvicorn
        from starlette.responses import FileResponse

        from pvfx_mcp.server import build_server

        self._studio = None

        def factory():  # keep the Studio the server's lifespan makes, so tests can reach it
            self._studio = studio_factory()
            return self._studio

        self.mcp = build_server(factory)
        mcp_app = self.mcp.streamable_http_app(streamable_http_path="/mcp", host="127.0.0.1")

        async def app(scope, receive, send):
            path = scope.get("path", "")
            if scope["type"] == "http" and path.startswith("/host/"):
                name = path.rsplit("/", 1)[-1]
                file = host_dir / name
                if name in ("host.html", "host.js") and file.is_file():
                    await FileResponse(file)(scope, receive, send)
                    return
            await mcp_app(scope, receive, send)

        self.port = free_port()
        self.server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="warning",
                                                    lifespan="on"))
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        deadline = time.time() + 30
        while not self.server.started:
            if time.time() > deadline or not self.thread.is_alive():
                raise RuntimeError("the test server did not start")
            time.sleep(0.05)

    @property
    def studio(self):
        if self._studio is None:
            raise RuntimeError("the server has not started its Studio yet")
        return self._studio

    def host_url(self, **query) -> str:
        from urllib.parse import urlencode

        return f"http://127.0.0.1:{self.port}/host/host.html?{urlencode(query)}"

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(15)


def launch(playwright):
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)


def png_to_array(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float("inf") if mse == 0 else float(10 * np.log10(255.0 ** 2 / mse))


def server_frame(studio, animation_id: str, hypothesis: str, t: float, camera_json: dict, owner: str,
                 version: int | None = None) -> np.ndarray:
    """The server's own render of the animation at time t through the page's camera."""
    from pvfx_mcp.animation import iter_frames
    from pvfx_mcp.renderer import Camera
    from pvfx_mcp.view import cloud_image, sh_transform

    anim = studio.animation(animation_id, owner)
    _, _, program = studio._program_for(anim, hypothesis, version)
    scene, mask = studio._evaluation_inputs(anim, owner)
    frame = next(iter_frames(scene.cloud, mask, program, studio.executor, [t], anim.duration, anim.seed))
    return cloud_image(frame, Camera.from_json(camera_json), sh_dir_transform=sh_transform(scene))


def wait_for(page, predicate_js: str, timeout_s: float = 120.0, what: str = "the page"):
    """Poll a JS expression (evaluated in the player's frame or the page) until it is truthy."""
    deadline = time.time() + timeout_s
    last = None
    while time.time() < deadline:
        last = page.evaluate(predicate_js)
        if last:
            return last
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}: {predicate_js} -> {last!r}")


def wait_for_job(studio, job_id: str, owner: str, timeout_s: float = 300.0) -> dict:
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        status = studio.job_status(job_id, owner)
        if status["state"] in ("done", "failed", "cancelled"):
            assert status["state"] == "done", status
            return status
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} did not finish in {timeout_s} s")
