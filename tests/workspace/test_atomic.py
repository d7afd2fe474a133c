import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from pvfx_mcp.workspace import Workspace, atomic_write_text
from pvfx_mcp.workspace import atomic as atomic_mod


def test_crash_between_temp_write_and_replace_keeps_old_file(tmp_path, monkeypatch):
    dest = tmp_path / "rec.json"
    atomic_write_text(dest, '{"v": 1}')

    def crash(src, dst):
        raise KeyboardInterrupt("killed before rename")

    monkeypatch.setattr(atomic_mod.os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_text(dest, '{"v": 2, "big": "' + "x" * 100_000 + '"}')
    assert json.loads(dest.read_text()) == {"v": 1}
    # the interrupted writer cleaned its temp file up
    assert [p.name for p in tmp_path.iterdir()] == ["rec.json"]


def test_leftover_temp_file_is_ignored_and_later_removed(tmp_path):
    ws = Workspace(tmp_path / "ws")
    ws.save_animation("anim_1", '{"a": 1}')
    # what a SIGKILL between write and rename leaves behind: a half-written temp
    stale = tmp_path / "ws" / "animations" / ".anim_2.json.abcd1234.tmp"
    stale.write_text('{"a": ')
    state = ws.load_all()
    assert state.animations == {"anim_1": '{"a": 1}'}
    assert ws.skipped == []
    os.utime(stale, (0, 0))  # old enough to be a crash leftover
    Workspace(tmp_path / "ws")
    assert not stale.exists()


def test_records_round_trip(tmp_path):
    ws = Workspace(tmp_path)
    sid = ws.new_id("scn")
    assert sid.startswith("scn_") and len(sid) == 10
    ws.save_scene_record(sid, {"source": "/data/plant.ply", "up": "-y", "center": True})
    ws.save_scene_record("scn_default", {"source": "builtin:default", "up": "+z", "center": False})
    sparse = np.array([5, 1, 99, 5])
    ws.save_selection(sid, "sel_a", sparse, {"name": "pot", "recipe": {"box": [0, 0, 0, 1, 1, 1]}}, n_total=1000)
    dense = np.zeros(1000, dtype=bool)
    dense[100:900] = True
    ws.save_selection(sid, "sel_b", dense, {"name": "most"})
    ws.save_animation("anim_x", json.dumps({"prompt": "melt", "versions": [{"code": "def centers(): ..."}]}))

    scenes, selections, animations = Workspace(tmp_path).load_all()
    assert scenes[sid] == {"source": "/data/plant.ply", "up": "-y", "center": True}
    assert scenes["scn_default"]["source"] == "builtin:default"
    np.testing.assert_array_equal(selections[(sid, "sel_a")].indices, [1, 5, 99])
    assert selections[(sid, "sel_a")].meta["recipe"]["box"][3] == 1
    np.testing.assert_array_equal(selections[(sid, "sel_b")].indices, np.arange(100, 900))
    assert json.loads(animations["anim_x"])["prompt"] == "melt"
    # the dense selection went to packed bits (125 bytes), not 800 uint32 (3200 bytes)
    with np.load(tmp_path / "selections" / sid / "sel_b.npz") as z:
        assert "bits" in z and z["bits"].nbytes == 125
    with np.load(tmp_path / "selections" / sid / "sel_a.npz") as z:
        assert "indices" in z


def test_ids_are_unique_and_validated(tmp_path):
    ws = Workspace(tmp_path)
    ids = {ws.new_id("sel") for _ in range(500)}
    assert len(ids) == 500
    from pvfx_mcp.errors import InvalidArgument

    for bad in ("../x", "a/b", "", ".hidden", "x" * 65):
        with pytest.raises(InvalidArgument):
            ws.save_animation(bad, "{}")
    with pytest.raises(InvalidArgument):
        ws.save_animation("ok", "not json")


WRITER = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from pvfx_mcp.workspace import Workspace
    ws = Workspace(sys.argv[1])
    blob = "x" * 300_000   # large records: the kill likely lands inside a write
    i = 0
    while True:
        ws.save_animation(f"anim_{i}", json.dumps({"i": i, "blob": blob}))
        ws.save_selection("scn_a", f"sel_{i}", np.arange(i, i + 50_000), {"i": i})
        print(i, flush=True)   # acknowledged
        i += 1
    """
)


def test_sigkill_mid_run_keeps_every_acknowledged_record(tmp_path):
    root = tmp_path / "ws"
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(root)], stdout=subprocess.PIPE, text=True
    )
    acked = -1
    try:
        for line in proc.stdout:
            acked = int(line)
            if acked >= 15:
                break
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert acked >= 15
    ws = Workspace(root)
    _, selections, animations = ws.load_all()
    assert ws.skipped == []  # no half-written record anywhere
    for i in range(acked + 1):
        assert json.loads(animations[f"anim_{i}"])["i"] == i
        rec = selections[("scn_a", f"sel_{i}")]
        assert rec.meta == {"i": i}
        np.testing.assert_array_equal(rec.indices, np.arange(i, i + 50_000))
    # every file that is not a temp leftover is complete
    for p in (root / "animations").glob("anim_*.json"):
        json.loads(p.read_text())


def test_export_and_render_paths_stay_inside(tmp_path):
    from pvfx_mcp.workspace import PathNotAllowed

    ws = Workspace(tmp_path)
    assert ws.export_path("melt/orbit.mp4", (".mp4",)) == (tmp_path / "exports" / "melt" / "orbit.mp4").resolve()
    p = ws.save_render("latest_front.png", b"\x89PNG...")
    assert p.read_bytes() == b"\x89PNG..." and p.parent == (tmp_path / "renders").resolve()
    with pytest.raises(PathNotAllowed):
        ws.save_render("../scenes/x.png", b"")
    with pytest.raises(PathNotAllowed):
        ws.save_render("x.json", b"")


def test_default_root_and_unusable_root(tmp_path):
    from pvfx_mcp.errors import PvfxError
    from pvfx_mcp.workspace import default_workspace_root

    assert default_workspace_root({"PVFX_WORKSPACE": str(tmp_path / "w")}) == tmp_path / "w"
    assert default_workspace_root({"XDG_DATA_HOME": "/xdg"}) == Path("/xdg/pvfx/workspace")
    (tmp_path / "file").write_text("x")
    with pytest.raises(PvfxError, match="cannot use workspace"):
        Workspace(tmp_path / "file" / "ws")
