"""One registry of formats feeds detection, loading, writing, the CLI, the tool texts and the README."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene import load_ply, read_scene, write_scene
from pvfx_mcp.scene.formats import FORMATS, detect, format_for_name, readable_text, writable_text
from tests.scene import sog_encode

ROOT = Path(__file__).resolve().parents[2]


def test_names_pick_formats_longest_suffix_first():
    assert format_for_name("a.compressed.ply").name == "compressed-ply"
    assert format_for_name("A.PLY").name == "ply"
    assert format_for_name("x.spz").name == "spz" and format_for_name("x.sog").name == "sog"
    assert format_for_name("meta.json").name == "sog" and format_for_name("x.obj") is None
    assert writable_text() == ".ply, .splat, .spz"
    for f in FORMATS:
        assert f.suffixes[0] in readable_text()


def test_bytes_decide_where_the_name_is_silent_or_wrong(scenes_dir, tmp_path):
    cloud = load_ply(scenes_dir / "plant.ply").subset(slice(0, 500))
    made = {
        "ply": write_scene(cloud, tmp_path / "a.ply"),
        "spz": write_scene(cloud, tmp_path / "a.spz"),
        "sog": sog_encode.write_bundle(sog_encode.encode(cloud), tmp_path / "a.sog"),
    }
    for name, path in made.items():
        assert detect(path)[0].name == name
        hidden = shutil.copy(path, tmp_path / f"{name}.bin")
        fmt, notes = detect(Path(hidden))
        assert fmt.name == name and "read by its content" in notes[0]
        assert read_scene(hidden).cloud.n == 500
    with pytest.raises(SceneFormatError, match="lod-meta.json"):
        (tmp_path / "lod-meta.json").write_text("{}")
        read_scene(tmp_path / "lod-meta.json")


def test_writers_refuse_what_they_cannot_write(scenes_dir, tmp_path):
    cloud = load_ply(scenes_dir / "plant.ply").subset(slice(0, 10))
    with pytest.raises(SceneFormatError, match=re.escape("pvfx writes .ply, .splat, .spz")):
        write_scene(cloud, tmp_path / "x.sog")
    with pytest.raises(SceneFormatError, match="does not exist"):
        write_scene(cloud, tmp_path / "no" / "x.spz")


def test_ply_load_save_load_stays_bit_exact_through_the_registry(scenes_dir, tmp_path):
    first = read_scene(scenes_dir / "extra/playbot_lod2.ply").cloud
    second = read_scene(write_scene(first, tmp_path / "again.ply")).cloud
    for name in ("means", "quats", "scales", "opacities", "sh"):
        a, b = getattr(first, name), getattr(second, name)
        assert np.array_equal(a.view(np.uint32), b.view(np.uint32)), name


def test_tool_texts_cli_and_readme_agree_with_the_registry():
    from pvfx_mcp.cli import build_parser
    from pvfx_mcp.server.app import INSTRUCTIONS

    assert readable_text() in INSTRUCTIONS
    assert "convert" in build_parser().format_help()
    readme = (ROOT / "README.md").read_text()
    limits = readme[readme.index("## Limits"):]
    scenes_line = limits[: limits.index("- Field code")]
    for f in FORMATS:
        for suffix in f.suffixes:
            assert suffix in scenes_line, f"README Limits does not name {suffix}"
    assert "pvfx-mcp convert IN OUT" in readme
    tools = readme[readme.index("## Tools"):readme.index("Prompts (slash commands")]
    assert "load_scene(path" in tools and all(f.suffixes[0] in tools for f in FORMATS)
