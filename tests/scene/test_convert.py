"""`pvfx-mcp convert IN OUT` and frame exports use the registry's readers and writers."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from pvfx_mcp.cli import main
from pvfx_mcp.export import write_ply_frames
from pvfx_mcp.scene import read_scene


def test_convert_between_formats_and_back(scenes_dir, tmp_path, capsys):
    src = scenes_dir / "extra/playbot_lod2.ply"
    assert main(["convert", str(src), str(tmp_path / "p.spz"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["gaussians"] == 125_000 and out["sh_degree"] == 2 and out["written_as"] == "Niantic SPZ"
    assert main(["convert", str(tmp_path / "p.spz"), str(tmp_path / "p.splat")]) == 0
    text = capsys.readouterr().out
    assert "125,000 Gaussians" in text and "SH degree 2 reduced to 0" in text
    back = read_scene(tmp_path / "p.splat").cloud
    assert back.n == 125_000 and back.sh_degree == 0


def test_convert_refusals_are_clear(scenes_dir, tmp_path, capsys):
    src = scenes_dir / "plant.ply"
    assert main(["convert", str(src), str(tmp_path / "p.sog")]) == 2
    assert "pvfx writes .ply, .splat, .spz" in capsys.readouterr().err
    (tmp_path / "there.spz").write_bytes(b"x")
    assert main(["convert", str(src), str(tmp_path / "there.spz")]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["convert", str(tmp_path / "missing.ply"), str(tmp_path / "m.spz")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_convert_runs_as_the_installed_command(scenes_dir, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "pvfx_mcp", "convert", str(scenes_dir / "plant.ply"),
                           str(tmp_path / "plant.spz")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert read_scene(tmp_path / "plant.spz").cloud.n == 113_648


def test_frames_can_be_written_in_any_writable_format(scenes_dir, tmp_path):
    cloud = read_scene(scenes_dir / "plant.ply").cloud.subset(slice(0, 1000))
    for fmt in ("spz", "splat", "ply"):
        paths = write_ply_frames([cloud, cloud], tmp_path / fmt, format=fmt)
        assert [p.name for p in paths] == [f"frame_0000.{fmt}", f"frame_0001.{fmt}"]
        assert read_scene(paths[1]).cloud.n == 1000
    assert np.array_equal(read_scene(tmp_path / "ply" / "frame_0000.ply").cloud.means, cloud.means)
