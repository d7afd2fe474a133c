"""Bad scene files give a SceneFormatError naming the file and the problem."""

from __future__ import annotations

import shutil

import numpy as np
import plyfile
import pytest

from pvfx_mcp.errors import PvfxError, SceneFormatError
from pvfx_mcp.scene import load_ply, load_scene, load_scene_file, load_splat


def _raises(path, *fragments, loader=load_scene_file):
    with pytest.raises(SceneFormatError) as info:
        loader(path)
    msg = str(info.value)
    assert str(path) in msg
    for fragment in fragments:
        assert fragment in msg, msg
    return msg


def test_missing_file_and_directory(tmp_path):
    _raises(tmp_path / "nope.ply", "no such file")
    _raises(tmp_path, "directory")


def test_empty_file(tmp_path):
    (tmp_path / "e.ply").write_bytes(b"")
    _raises(tmp_path / "e.ply", "empty")
    (tmp_path / "e.splat").write_bytes(b"")
    _raises(tmp_path / "e.splat", "empty")


def test_truncated_ply_and_header_claiming_more(scenes_dir, tmp_path):
    data = (scenes_dir / "plant.ply").read_bytes()
    (tmp_path / "cut.ply").write_bytes(data[: len(data) // 2])
    _raises(tmp_path / "cut.ply", "truncated")
    (tmp_path / "hdr.ply").write_bytes(data[:300])  # cut inside the header
    _raises(tmp_path / "hdr.ply", "PLY header")
    (tmp_path / "more.ply").write_bytes(data.replace(b"element vertex 113648", b"element vertex 113700", 1))
    _raises(tmp_path / "more.ply", "more Gaussians than the file holds")


def test_not_a_ply(tmp_path):
    (tmp_path / "junk.ply").write_bytes(b"hello, I am not a PLY file\n" * 10)
    _raises(tmp_path / "junk.ply", "PLY header")


def test_ply_without_3dgs_properties_names_them(scenes_dir, tmp_path):
    data = plyfile.PlyData.read(str(scenes_dir / "plant.ply"))["vertex"].data[:100]
    keep = [n for n in data.dtype.names if n not in ("opacity", "scale_1", "rot_3")]
    table = np.empty(len(data), dtype=[(n, "<f4") for n in keep])
    for n in keep:
        table[n] = data[n]
    plyfile.PlyData([plyfile.PlyElement.describe(table, "vertex")]).write(str(tmp_path / "m.ply"))
    _raises(tmp_path / "m.ply", "missing vertex properties opacity, scale_1, rot_3")
    pts = np.zeros(5, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    plyfile.PlyData([plyfile.PlyElement.describe(pts, "vertex")]).write(str(tmp_path / "pts.ply"))
    _raises(tmp_path / "pts.ply", "not a 3DGS PLY", "f_dc_0")


def test_bad_f_rest_count(scenes_dir, tmp_path):
    data = plyfile.PlyData.read(str(scenes_dir / "plant.ply"))["vertex"].data[:10]
    names = list(data.dtype.names) + [f"f_rest_{i}" for i in range(5)]
    table = np.zeros(len(data), dtype=[(n, "<f4") for n in names])
    for n in data.dtype.names:
        table[n] = data[n]
    plyfile.PlyData([plyfile.PlyElement.describe(table, "vertex")]).write(str(tmp_path / "r.ply"))
    _raises(tmp_path / "r.ply", "5 f_rest_*", "0, 9, 24 or 45")


def test_nan_and_inf_are_dropped_or_clamped_and_counted(scenes_dir, tmp_path):
    data = plyfile.PlyData.read(str(scenes_dir / "plant.ply"))["vertex"].data[:1000].copy()
    data["opacity"][[1, 5, 9]] = np.nan
    data["x"][7] = np.inf
    data["scale_2"][3] = -np.inf  # a flat splat: clamped, kept
    plyfile.PlyData([plyfile.PlyElement.describe(data, "vertex")]).write(str(tmp_path / "nan.ply"))
    scene = load_scene_file(tmp_path / "nan.ply", up="-y")
    notes = " ".join(scene.load_notes)
    assert scene.cloud.n == 996, notes
    assert "dropped 4 of 1,000 Gaussians (1 with a non-finite position, 3 with a NaN opacity)" in notes, notes
    assert "1 zero scales (log-scale -inf) to 1e-12" in notes, notes
    assert np.isfinite(scene.cloud.scales).all() and (scene.cloud.scales > 0).all()
    rec = np.fromfile(scenes_dir / "originals/plant.splat", dtype=np.uint8)[: 32 * 100].copy()
    pos = rec.view(np.float32).reshape(100, 8)
    pos[4, 1] = np.nan
    rec.tofile(tmp_path / "nan.splat")
    assert load_splat(tmp_path / "nan.splat").n == 99


def test_nothing_usable_is_refused_with_the_reasons(scenes_dir, tmp_path):
    data = plyfile.PlyData.read(str(scenes_dir / "plant.ply"))["vertex"].data[:50].copy()
    data["opacity"] = np.nan
    plyfile.PlyData([plyfile.PlyElement.describe(data, "vertex")]).write(str(tmp_path / "void.ply"))
    _raises(tmp_path / "void.ply", "none of its 50 Gaussians is usable", "50 with a NaN opacity")


def test_nul_in_a_path_is_a_clear_error(tmp_path):
    for loader in (load_scene_file, load_scene, load_ply):
        with pytest.raises(SceneFormatError, match="NUL byte"):
            loader(str(tmp_path / "a\x00b.ply"))


def test_splat_size_not_multiple_of_32(scenes_dir, tmp_path):
    data = (scenes_dir / "originals/plant.splat").read_bytes()
    (tmp_path / "odd.splat").write_bytes(data[:-5])
    _raises(tmp_path / "odd.splat", "not a multiple of 32")


def test_unknown_extension_lists_every_readable_format(scenes_dir, tmp_path):
    (tmp_path / "plant.obj").write_bytes(b"o plant\nv 0 0 0\n")
    msg = _raises(tmp_path / "plant.obj", "unknown scene extension '.obj'")
    for suffix in (".ply", ".compressed.ply", ".splat", ".spz", ".sog", "meta.json"):
        assert suffix in msg, msg


def test_content_wins_over_a_wrong_name(scenes_dir, tmp_path):
    shutil.copy(scenes_dir / "plant.ply", tmp_path / "plant.obj")
    scene = load_scene_file(tmp_path / "plant.obj", up="-y")
    assert scene.format == "ply" and scene.cloud.n == 113_648
    assert "no known scene extension; read by its content as 3DGS PLY" in " ".join(scene.load_notes)
    shutil.copy(scenes_dir / "plant.ply", tmp_path / "plant.spz")
    scene = load_scene_file(tmp_path / "plant.spz", up="-y")
    assert scene.format == "ply" and "not the Niantic SPZ its name says" in " ".join(scene.load_notes)


def test_unknown_scene_name_lists_builtins():
    with pytest.raises(PvfxError, match="built-in scenes: tabletop"):
        load_scene("no_such_scene_anywhere")
    with pytest.raises(PvfxError, match="tabletop"):
        load_scene("builtin:castle")


def test_load_notes_reach_the_scene_facts(scenes_dir, tmp_path):
    from pvfx_mcp.studio.facts import scene_facts

    data = plyfile.PlyData.read(str(scenes_dir / "plant.ply"))["vertex"].data[:200].copy()
    data["scale_0"][:2] = np.nan
    plyfile.PlyData([plyfile.PlyElement.describe(data, "vertex")]).write(str(tmp_path / "d.ply"))
    facts = scene_facts(load_scene_file(tmp_path / "d.ply", up="-y"))
    assert facts["count"] == 198
    assert facts["load_notes"][0] == "read as PLY (binary little endian)"
    assert "dropped 2 of 200 Gaussians (2 with a NaN, negative, infinite or huge scale)" in facts["load_notes"][1]


def test_the_gaussian_cap_is_configurable(scenes_dir, monkeypatch):
    monkeypatch.setenv("PVFX_MAX_GAUSSIANS", "100000")
    for rel in ("plant.ply", "originals/plant.splat"):
        _raises(scenes_dir / rel, "claims 113,648 Gaussians, more than the limit of 100,000", "PVFX_MAX_GAUSSIANS")
    monkeypatch.setenv("PVFX_MAX_GAUSSIANS", "200000")
    assert load_scene_file(scenes_dir / "plant.ply", up="-y").cloud.n == 113_648
    monkeypatch.setenv("PVFX_MAX_GAUSSIANS", "lots")
    with pytest.raises(SceneFormatError, match="PVFX_MAX_GAUSSIANS='lots' is not an integer"):
        load_scene_file(scenes_dir / "plant.ply", up="-y")
