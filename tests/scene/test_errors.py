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


def test_nan_and_inf_are_counted_per_property(scenes_dir, tmp_path):
    data = plyfile.PlyData.read(str(scenes_dir / "plant.ply"))["vertex"].data[:1000].copy()
    data["opacity"][[1, 5, 9]] = np.nan
    data["x"][7] = np.inf
    data["scale_2"][3] = -np.inf
    plyfile.PlyData([plyfile.PlyElement.describe(data, "vertex")]).write(str(tmp_path / "nan.ply"))
    msg = _raises(tmp_path / "nan.ply", "non-finite", "3 in 'opacity'", "1 in 'position (x, y, z)'", "1 in 'scale'",
                  loader=load_ply)
    assert "f_dc" not in msg
    rec = np.fromfile(scenes_dir / "originals/plant.splat", dtype=np.uint8)[: 32 * 100].copy()
    pos = rec.view(np.float32).reshape(100, 8)
    pos[4, 1] = np.nan
    rec.tofile(tmp_path / "nan.splat")
    _raises(tmp_path / "nan.splat", "1 in 'position'", loader=load_splat)


def test_splat_size_not_multiple_of_32(scenes_dir, tmp_path):
    data = (scenes_dir / "originals/plant.splat").read_bytes()
    (tmp_path / "odd.splat").write_bytes(data[:-5])
    _raises(tmp_path / "odd.splat", "not a multiple of 32")


def test_unknown_extension(scenes_dir, tmp_path):
    shutil.copy(scenes_dir / "plant.ply", tmp_path / "plant.obj")
    _raises(tmp_path / "plant.obj", "unknown scene extension '.obj'", ".ply, .splat")


def test_unknown_scene_name_lists_builtins():
    with pytest.raises(PvfxError, match="built-in scenes: tabletop"):
        load_scene("no_such_scene_anywhere")
    with pytest.raises(PvfxError, match="tabletop"):
        load_scene("builtin:castle")
