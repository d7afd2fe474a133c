"""Every tool's argument space, the bundle parser and the scene loading entry point, fuzzed with hypothesis.

The rule: whatever comes in, the answer is a result or a clear error, never "internal error", never a
traceback, never a protocol crash; and the server keeps serving. Arguments come from each tool's own JSON
schema (mostly valid, so they reach the studio), with the session's live ids mixed in.
"""

from __future__ import annotations

import io
import json
import time
import zipfile
from pathlib import Path

import anyio
import numpy as np
import pytest
from anyio.from_thread import start_blocking_portal
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcp import Client, MCPError

from pvfx_mcp.errors import PvfxError
from pvfx_mcp.server import build_server
from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace
from tests.server.common import PHASES, RISE_AND_FADE, SPIN
from tests.server.schema_strategies import Strategies

TOOL_NAMES = sorted(t.name for t in anyio.run(build_server(lambda: None).list_tools))

CODES = [RISE_AND_FADE, SPIN, "def centers(t, xyz, ctx):\n    return xyz * 1e38\n",
         "def colors(t, rgb, ctx):\n    return rgb[:, :2]\n", "def opacities(t, alpha, ctx):\n    return alpha / 0\n",
         "import os\n", "def centers(t, xyz, ctx):\n    return np.zeros(10**12)\n", "def f(:\n", "x = 1\n"]
# Caps that keep each example cheap on two cores (the schema's own bounds are tested elsewhere).
LIMITS = {
    "find_objects": {"size": st.just(128)},
    "render_snapshots": {"size": st.integers(96, 128), "times": st.lists(st.floats(-1, 5), max_size=2),
                         "views": st.lists(st.sampled_from(["front", "top", "left"]), max_size=2),
                         "hypotheses": st.lists(st.sampled_from(["A", "B", "Z", ""]), max_size=2)},
    "refine": {"views": st.lists(st.sampled_from(["front", "top"]), max_size=1)},
    "refine_selection": {"size": st.integers(64, 128)},
    "set_field": {"code": st.one_of(st.sampled_from(CODES), st.text(max_size=200))},
    # PLY frames write the whole scene per frame (27 MB each here): covered by the export tests instead.
    "export_animation": {"format": st.sampled_from(["mp4", "gif", "bundle"]), "fps": st.integers(1, 2),
                         "width": st.integers(64, 96), "height": st.integers(64, 96)},
    "job_status": {"wait_s": st.floats(0, 0.3)},
}
EXAMPLES = {"find_objects": 3, "render_snapshots": 10, "refine": 6, "set_field": 15, "export_animation": 8,
            "load_scene": 10, "select_gaussians": 15, "refine_selection": 12, "import_bundle": 10,
            "list_scenes": 3, "list_animations": 3}
DEFAULT_EXAMPLES = 15


class Live:
    """One in-memory MCP session kept open across the examples (a blocking portal runs the client)."""

    def __init__(self, portal, client, folder: Path):
        self.portal, self.client, self.folder = portal, client, folder
        self.ids: list[str] = []
        self.schemas = {t.name: t.input_schema for t in portal.call(client.list_tools).tools}

    def call(self, name: str, args: dict):
        return self.portal.call(lambda: self.client.call_tool(name, args))

    def remember(self, result) -> None:
        try:
            data = json.loads(result.content[0].text)
        except (ValueError, IndexError, AttributeError):
            return
        for key in ("scene_id", "selection_id", "animation_id", "job_id"):
            if isinstance(data, dict) and isinstance(data.get(key), str) and data[key] not in self.ids:
                self.ids.append(data[key])


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz")
    server = build_server(lambda: Studio(Workspace(folder / "workspace"), policy=AllowedRoots.of([folder])))
    with start_blocking_portal() as portal, portal.wrap_async_context_manager(Client(server)) as client:
        s = Live(portal, client, folder)
        for name, args in [("load_scene", {"path": "tabletop"})]:
            s.remember(s.call(name, args))
        scene = s.ids[0]
        s.remember(s.call("select_gaussians", {"scene_id": scene, "label": "ball", "preview": False}))
        s.remember(s.call("propose_phases", {"scene_id": scene, "selection_id": s.ids[1], "description": "rise",
                                             "phases": PHASES}))
        anim = s.ids[2]
        s.call("set_field", {"animation_id": anim, "code": RISE_AND_FADE})
        s.call("set_field", {"animation_id": anim, "code": SPIN, "hypothesis": "B"})
        s.remember(s.call("export_animation", {"animation_id": anim, "format": "bundle"}))
        for _ in range(600):  # the bundle the parser tests start from
            if json.loads(s.call("job_status", {"job_id": s.ids[3]}).content[0].text)["state"] == "done":
                break
            time.sleep(0.1)
        yield s


def check(name: str, args: dict, result) -> None:
    text = " ".join(getattr(b, "text", "") for b in result.content)
    if result.is_error:
        assert "internal error" not in text and "Traceback" not in text, (name, args, text[:500])
        assert len(text) < 20_000, (name, args, "an error the model cannot read whole")


def test_every_tool_is_fuzzed(live):
    assert set(live.schemas) == set(TOOL_NAMES)


@pytest.mark.parametrize("name", TOOL_NAMES)
def test_tool_arguments(live, name):
    strategy = Strategies(lambda: list(live.ids), LIMITS.get(name)).for_tool(live.schemas[name])

    seen = {"ok": 0, "refused by the schema": 0, "refused by pvfx": 0}
    samples: list[str] = []

    @settings(max_examples=EXAMPLES.get(name, DEFAULT_EXAMPLES), deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(strategy)
    def one(args):
        if name == "import_bundle" and isinstance(args.get("path"), str) and args["path"].startswith("job_"):
            args["path"] = str(next(iter(sorted(live.folder.rglob("*.pvfx.zip"))), args["path"]))
        try:
            result = live.call(name, args)
        except MCPError as exc:  # a protocol error is a crash the model cannot read
            raise AssertionError((name, args, str(exc)[:500])) from None
        check(name, args, result)
        if not result.is_error:
            live.remember(result)
        text = result.content[0].text if result.content else ""
        kind = ("ok" if not result.is_error else
                "refused by the schema" if "validation error" in text else "refused by pvfx")
        seen[kind] += 1
        if kind == "refused by pvfx" and len(samples) < 3:
            samples.append(text[:160])

    one()
    print(f"\n{name}: {seen}", *samples, sep="\n    ")
    assert seen["ok"] + seen["refused by pvfx"] > 0, "no example got past argument validation"
    assert not live.call("list_scenes", {}).is_error  # still serving


# ---------------------------------------------------------------- parsers (in process, no MCP)

def _valid_bundle(live) -> bytes:
    paths = sorted(live.folder.rglob("*.pvfx.zip"))
    assert paths, "the session exported a bundle"
    return paths[0].read_bytes()


json_values = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                                        max_size=4), max_leaves=20)


def test_bundle_parser(live, tmp_path):
    from pvfx_mcp.export.bundle import load_bundle

    valid = _valid_bundle(live)
    with zipfile.ZipFile(io.BytesIO(valid)) as zf:
        doc = json.loads(zf.read("bundle.json"))
        npy = zf.read("selection.npy")
    target = tmp_path / "fuzz.pvfx.zip"

    def zipped(members: dict[str, bytes]) -> bytes:
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            for k, v in members.items():
                zf.writestr(k, v)
        return buf.getvalue()

    def patched(path: list, value):
        new = json.loads(json.dumps(doc))
        node = new
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
        return zipped({"bundle.json": json.dumps(new).encode(), "selection.npy": npy})

    paths = [["format"], ["version"], ["animation"], ["scene"], ["scene", "source"], ["scene", "up"],
             ["selection"], ["selection", "count"], ["extras"], ["animation", "duration"],
             ["animation", "hypotheses"], ["animation", "plans"], ["animation", "id"]]
    flips = st.tuples(st.integers(0, len(valid) - 1), st.integers(1, 255))
    data = st.one_of(
        st.binary(max_size=2000),
        st.lists(flips, min_size=1, max_size=8).map(
            lambda fl: bytes(b ^ dict(fl).get(i, 0) for i, b in enumerate(valid))),
        st.builds(lambda v: zipped({"bundle.json": json.dumps(v).encode()}), json_values),
        st.builds(patched, st.sampled_from(paths), json_values),
        st.builds(lambda b: zipped({"bundle.json": json.dumps(doc).encode(), "selection.npy": b}),
                  st.binary(max_size=300)),
    )

    @settings(max_examples=150, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(data)
    def one(blob):
        target.write_bytes(blob)
        try:
            bundle = load_bundle(target)
        except PvfxError:
            return
        assert bundle.animation.id and isinstance(bundle.scene, dict)  # what loads is well-formed

    one()


def test_scene_loading_entry_point(tmp_path):
    """pvfx_mcp.scene.load_scene on mangled files: a clear SceneFormatError/PvfxError, nothing else."""
    from pvfx_mcp.scene import load_default_scene, load_scene, save_ply, save_splat

    full = load_default_scene().cloud
    cloud = full.subset(np.arange(0, full.n, 2000))  # 56 real Gaussians with labels
    save_ply(cloud, tmp_path / "ok.ply")
    save_splat(cloud, tmp_path / "ok.splat")
    good = {".ply": (tmp_path / "ok.ply").read_bytes(), ".splat": (tmp_path / "ok.splat").read_bytes()}
    header_end = good[".ply"].index(b"end_header") + len(b"end_header\n")

    def mangle(ext, edits, cut):
        data = bytearray(good[ext])
        for i, v in edits:
            data[i % len(data)] = v
        return ext, bytes(data[: cut % (len(data) + 1)] if cut else data)

    header_lines = st.lists(st.sampled_from([b"element vertex 1000000000000", b"element vertex -5",
                                             b"property float x", b"property uchar x", b"property list uchar int x",
                                             b"format ascii 1.0", b"format binary_big_endian 1.0",
                                             b"element face 3", b"comment \xff\xfe", b"property float f_dc_0"]),
                            max_size=4)

    def with_header(lines):
        head = good[".ply"][:header_end].split(b"\n")
        head[2:2] = lines
        return ".ply", b"\n".join(head) + good[".ply"][header_end:]

    data = st.one_of(
        st.tuples(st.sampled_from([".ply", ".splat"]), st.binary(max_size=600)),
        st.builds(mangle, st.sampled_from([".ply", ".splat"]),
                  st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=6), st.integers(0, 10**6)),
        st.builds(with_header, header_lines),
    )

    @settings(max_examples=150, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(data)
    def one(case):
        ext, blob = case
        path = tmp_path / f"fuzz{ext}"
        path.write_bytes(blob)
        try:
            scene = load_scene(str(path))
        except PvfxError:
            return
        assert scene.cloud.n >= 0

    one()
