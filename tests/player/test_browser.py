"""The player in a real browser: headless Chromium with software WebGL2, driven by Playwright.

The app is loaded through the MCP Apps SDK's own host side (ext-apps AppBridge + the MCP TypeScript client,
bundled into tests/player/host/host.js) talking to the real pvfx server over streamable HTTP. Screenshots
at two times and two orbit angles (orbited with the mouse) must differ where the animation moves and match
the server's own render of the same camera at >= 25 dB. The HTML export is opened from file:// with the
same checks. Bad data must give a readable message, never a blank iframe.

Needs Chromium, the Python playwright package and player/node_modules (.ci/run installs them all and sets
PVFX_REQUIRE_BROWSER=1, which turns a skip here into a failure).
"""

from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest

from tests.player import browser as b
from tests.server.common import SPIN

pytestmark = pytest.mark.slow
OWNER_SESSION = "player-test"
OWNER = f"hdr:{OWNER_SESSION}"
MIN_PSNR = 25.0

# Tilt forward about the base while rising and glowing: every part of the vase moves and changes colour.
TILT_RISE_GLOW = """\
def centers(t, xyz, ctx):
    a = 0.5 * np.sin(np.pi * t / ctx.duration)
    base = ctx.bbox_min[2]
    dx = xyz[:, 0] - ctx.center[0]
    dz = xyz[:, 2] - base
    out = xyz.copy()
    out[:, 0] = ctx.center[0] + np.cos(a) * dx + np.sin(a) * dz
    out[:, 2] = base - np.sin(a) * dx + np.cos(a) * dz + 0.05 * t
    return out

def colors(t, rgb, ctx):
    return lerp(rgb, [1.0, 0.45, 0.1], smoothstep(0.0, ctx.duration, t))
"""
PHASES = [{"start": 0.0, "end": 4.0, "title": "tilt", "centers": "tilt and rise", "colors": "glow"}]


@pytest.fixture(scope="module")
def parts():
    why = b.missing_browser_parts()
    if why:
        if os.environ.get("PVFX_REQUIRE_BROWSER") == "1":
            pytest.fail(why + " (PVFX_REQUIRE_BROWSER=1 makes the browser tests mandatory)")
        pytest.skip(why)


@pytest.fixture(scope="module")
def host_dir(parts, tmp_path_factory):
    return b.build_host(tmp_path_factory.mktemp("host"))


def _factory(root):
    def factory():
        from pvfx_mcp.studio import Studio
        from pvfx_mcp.workspace import AllowedRoots, Workspace
        from tests.conftest import SHARED

        ws = Workspace(root / "workspace")
        return Studio(ws, policy=AllowedRoots.of([r for r in (SHARED / "data" / "scenes", root) if r.exists()]))

    return factory


@pytest.fixture(scope="module")
def server(host_dir, tmp_path_factory):
    srv = b.AppServer(_factory(tmp_path_factory.mktemp("srv")), host_dir)
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def chromium(parts):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = b.launch(p)
        yield browser
        browser.close()


def _animation(studio, label="vase"):
    info, _ = studio.load_scene("tabletop", owner=OWNER, overview=False)
    sel, _ = studio.select(info["scene_id"], label=label, preview=False, owner=OWNER)
    anim = studio.propose_phases(info["scene_id"], "tilt, rise and glow", duration=4.0, phases=PHASES,
                                 selection_id=sel["selection_id"], owner=OWNER)["animation_id"]
    studio.set_field(anim, TILT_RISE_GLOW, hypothesis="A", owner=OWNER)
    studio.set_field(anim, SPIN, hypothesis="B", owner=OWNER)
    return anim


def _player(page):
    """The player's frame (the iframe the host made)."""
    b.wait_for(page, "document.querySelector('iframe') !== null && window.hostLog", 60, "the host page")
    deadline = time.time() + 60
    while time.time() < deadline:
        for f in page.frames:
            if f != page.main_frame:
                try:
                    if f.evaluate("!!window.pvfxPlayer"):
                        return f
                except Exception:  # noqa: BLE001 - the frame is still navigating
                    pass
        time.sleep(0.1)
    raise AssertionError(f"the player did not start; host log: {page.evaluate('window.hostLog')}")


def _loaded(frame, slots=1, timeout=180):
    js = ("(() => { const s = window.pvfxPlayer.state(); return s.message || (s.loaded.length >= %d && "
          "s.loaded.slice(0, %d).every(n => n === s.frames) && s.shown.every(x => x >= 0)); })()") % (slots, slots)
    got = b.wait_for(frame, js, timeout, "every frame")
    assert got is True, f"the player shows a message: {got}"


def _scrub_to(frame, index):
    """Move the time scrubber (the UI control) and wait until that frame is drawn."""
    frame.evaluate("""i => { const s = document.getElementById('scrub'); s.value = String(i);
                              s.dispatchEvent(new Event('input', {bubbles: true})); }""", index)
    b.wait_for(frame, f"(() => {{ const s = window.pvfxPlayer.state(); return !s.playing && s.frame === {index} "
                      f"&& s.shown.every(x => x === Math.min({index}, s.frames - 1)) && !s.dirty; }})()", 60, "the frame")
    frame.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")


def _shot(canvas) -> np.ndarray:
    return b.png_to_array(canvas.screenshot())


def _drag(page, canvas, dx, dy):
    box = canvas.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + dx, y + dy, steps=6)
    page.mouse.up()


def _check_times_and_angles(page, frame, canvas, studio, anim, owner, frames_at=(2, 20)):
    """Two times x two orbit angles: each matches the server's render; times differ where it moves."""
    results = []
    for angle in range(2):
        if angle == 1:
            before = frame.evaluate("window.pvfxPlayer.state().orbit")
            _drag(page, canvas, 140, 30)
            after = frame.evaluate("window.pvfxPlayer.state().orbit")
            assert abs(after["azimuth"] - before["azimuth"]) > 30, (before, after)
        shots = []
        for i in frames_at:
            _scrub_to(frame, i)
            state = frame.evaluate("window.pvfxPlayer.state()")
            img = _shot(canvas)
            ref = b.server_frame(studio, anim, "A", state["time"], state["camera"], owner)
            assert img.shape == ref.shape
            non_background = (np.abs(img.astype(int) - 255).max(axis=2) > 12).mean()
            assert non_background > 0.1, "the canvas is blank"
            db = b.psnr(img, ref)
            results.append((angle, i, round(db, 2)))
            assert db >= MIN_PSNR, f"t={state['time']}: {db:.2f} dB against the server's render"
            shots.append((img, ref))
        (img1, ref1), (img2, ref2) = shots
        moving = np.abs(ref1.astype(int) - ref2.astype(int)).max(axis=2) > 40
        still = np.abs(ref1.astype(int) - ref2.astype(int)).max(axis=2) == 0
        assert moving.mean() > 0.01, "the animation should move visibly between the two times"
        page_diff = np.abs(img1.astype(int) - img2.astype(int)).max(axis=2)
        assert page_diff[moving].mean() > 25, "the page's frames do not differ where the animation moves"
        assert page_diff[still].mean() < 3, "the page's frames differ where nothing moves"
    print("\n(angle, frame, PSNR dB):", results)
    return results


def test_app_plays_in_the_sdk_host_and_matches_the_server(server, chromium):
    anim = _animation(server.studio)
    page = chromium.new_page(viewport={"width": 720, "height": 720})
    page.goto(server.host_url(args=json.dumps({"animation_id": anim, "fps": 6}), session=OWNER_SESSION))
    frame = _player(page)
    _loaded(frame)
    log = page.evaluate("window.hostLog")
    assert log["error"] is None and [e["what"] for e in log["events"]][:2] == ["resource", "loaded"]
    assert any(e["what"] == "result" and not e["isError"] for e in log["events"])
    canvas = page.frame_locator("iframe").locator("canvas").first
    _check_times_and_angles(page, frame, canvas, server.studio, anim, OWNER)

    # play/pause and loop: playing advances the time, pausing stops it
    frame.click("#play")
    time.sleep(1.5)
    s1 = frame.evaluate("window.pvfxPlayer.state()")
    assert s1["playing"] and s1["frame"] != 20
    frame.click("#play")
    s2 = frame.evaluate("window.pvfxPlayer.state()")
    time.sleep(0.5)
    assert not s2["playing"] and frame.evaluate("window.pvfxPlayer.state().frame") == s2["frame"]

    # hypothesis/version switcher, then two side by side
    frame.locator("#version").select_option("B@1")
    b.wait_for(frame, "window.pvfxPlayer.state().streams[0] === 'B@1'", 60, "the switch to B")
    _loaded(frame)
    frame.check("#compare")
    b.wait_for(frame, "window.pvfxPlayer.state().streams.length === 2", 30, "a second viewer")
    _loaded(frame, slots=2)
    assert frame.evaluate("window.pvfxPlayer.state().streams") == ["B@1", "A@1"]
    _scrub_to(frame, 20)
    canvases = page.frame_locator("iframe").locator("canvas")
    assert canvases.count() == 2
    left, right = _shot(canvases.nth(0)), _shot(canvases.nth(1))
    assert np.abs(left.astype(int) - right.astype(int)).max(axis=2).mean() > 1, "the two versions look the same"

    # feedback reaches the host as a ui/message from the user, naming what they watched
    frame.fill("#feedback-text", "slower at the end, and only the top should move")
    frame.click("#send")
    b.wait_for(page, "window.hostLog.messages.length === 1", 30, "the message at the host")
    message = page.evaluate("window.hostLog.messages[0]")
    text = message["content"][0]["text"]
    assert message["role"] == "user" and "slower at the end, and only the top should move" in text
    assert anim in text and "hypothesis B v1" in text and "refine(" in text
    assert "sent" in frame.inner_text("#feedback-status")
    page.close()


def _message(frame, timeout=90) -> str:
    b.wait_for(frame, "!document.getElementById('message').hidden", timeout, "a message in the page")
    return frame.inner_text("#message")


def test_bad_data_gives_a_readable_message(server, chromium):
    studio = server.studio
    # a missing animation
    page = chromium.new_page(viewport={"width": 720, "height": 720})
    page.goto(server.host_url(args=json.dumps({"animation_id": "anim_gone"}), session=OWNER_SESSION))
    text = _message(_player(page))
    assert "could not be opened" in text and "anim_gone" in text
    page.close()

    # an empty selection (a bundle whose selection no longer matches anything)
    from pvfx_mcp.export.bundle import load_bundle, write_bundle

    anim = _animation(studio, label="ball")
    job = studio.export(anim, format="bundle", owner=OWNER)["job_id"]
    b.wait_for_job(studio, job, OWNER)
    bundle = load_bundle(studio.job_status(job, OWNER)["result"]["files"][0])
    path = write_bundle(studio.workspace.root / "empty.pvfx.zip", bundle.animation, bundle.scene,
                        selection=np.zeros(0, np.int64))
    empty = studio.import_bundle(str(path), owner=OWNER)["animation_id"]
    page = chromium.new_page(viewport={"width": 720, "height": 720})
    page.goto(server.host_url(args=json.dumps({"animation_id": empty}), session=OWNER_SESSION))
    text = _message(_player(page))
    assert "empty" in text and "selection" in text
    page.close()


def test_lost_connection_gives_a_readable_message(host_dir, chromium, tmp_path):
    srv = b.AppServer(_factory(tmp_path), host_dir)  # a server of its own: this test stops it
    try:
        anim = _animation(srv.studio)
        page = chromium.new_page(viewport={"width": 720, "height": 720})
        page.goto(srv.host_url(args=json.dumps({"animation_id": anim, "fps": 4}), session=OWNER_SESSION))
        frame = _player(page)
        _loaded(frame)
    finally:
        srv.stop()
    frame.locator("#version").select_option("B@1")  # needs the server, which is gone
    text = _message(frame)
    assert "Lost the connection to the pvfx server" in text and "retry" in text.lower()
    assert frame.locator("#message button").is_visible()  # Retry
    assert _shot(page.frame_locator("iframe").locator("canvas").first).std() > 5  # the last frame stays
    page.close()


@pytest.mark.shared_data
def test_html_export_opens_from_file_and_matches_the_server(chromium, scenes_dir, tmp_path, parts):
    from pvfx_mcp.studio import Studio
    from pvfx_mcp.workspace import AllowedRoots, Workspace

    studio = Studio(Workspace(tmp_path / "ws"), policy=AllowedRoots.of([scenes_dir, tmp_path]))
    try:
        info, _ = studio.load_scene(str(scenes_dir / "plant.ply"), overview=False)
        z = studio.scene(info["scene_id"]).cloud.means[:, 2]
        sel = studio.add_selection(info["scene_id"], z > np.percentile(z, 70), "the top of the leaves")
        anim = studio.propose_phases(info["scene_id"], "tilt and glow", duration=4.0, phases=PHASES,
                                     selection_id=sel.id)["animation_id"]
        studio.set_field(anim, TILT_RISE_GLOW)
        job = studio.export(anim, format="html", fps=6)["job_id"]
        b.wait_for_job(studio, job, "local")
        path = studio.job_status(job)["result"]["files"][0]
        page = chromium.new_page(viewport={"width": 720, "height": 720})
        page.goto("file://" + path)
        b.wait_for(page, "!!window.pvfxPlayer", 60, "the exported player")
        _loaded(page.main_frame)
        canvas = page.locator("canvas").first
        _check_times_and_angles(page, page.main_frame, canvas, studio, anim, "local")
        page.close()
    finally:
        studio.close()
