"""SOG v1 and v2, bundled (.sog), unbundled (a folder, or its meta.json): counts, values, the same scene."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene import load_ply, load_scene_file, read_scene
from pvfx_mcp.scene.formats import sog
from tests.scene import sog_encode
from tests.scene.render_compare import min_psnr


@pytest.fixture(scope="module")
def small(scenes_dir):
    return load_ply(scenes_dir / "extra/playbot_lod2.ply").subset(np.arange(0, 125_000, 25))


@pytest.mark.parametrize("version", [1, 2])
def test_bundled_and_unbundled_forms_read_alike(small, tmp_path, version):
    files = sog_encode.encode(small, version)
    bundle = sog_encode.write_bundle(files, tmp_path / "p.sog")
    meta = sog_encode.write_folder(files, tmp_path / "unbundled")
    clouds = {}
    for label, path in (("bundled", bundle), ("unbundled folder", meta.parent), ("unbundled meta.json", meta)):
        loaded = read_scene(path)
        assert loaded.format.name == "sog" and loaded.notes[0] == f"read as SOG v{version} ({label})"
        clouds[label] = loaded.cloud
    a, b, c = clouds.values()
    for name in ("means", "quats", "scales", "opacities", "sh"):
        assert np.array_equal(getattr(a, name), getattr(b, name)) and np.array_equal(getattr(a, name), getattr(c, name))
    assert a.n == small.n and a.sh_degree == 2  # both encoders carry the SH palette (shN)
    # 16-bit positions in log space: ~1e-5 here; quaternions 8 bits a component.
    assert np.abs(a.means - small.means).max() < 1e-4
    assert np.percentile(np.abs((a.quats.astype(np.float64) * small.quats).sum(axis=1)), 1) > 0.999
    assert np.abs(a.opacities - small.opacities).max() < 0.01


def test_a_scene_from_sog_renders_like_its_ply(scenes_dir, tmp_path):
    ply = load_scene_file(scenes_dir / "plant.ply", up="-y")
    files = sog_encode.encode(ply.file_cloud(), 2)
    scene = load_scene_file(sog_encode.write_bundle(files, tmp_path / "plant.sog"), up="-y")
    assert scene.name == "plant" and scene.cloud.n == ply.cloud.n
    assert min_psnr(scene, ply) >= 40.0
    folder = sog_encode.write_folder(files, tmp_path / "plant_sog").parent
    assert load_scene_file(folder, up="-y").name == "plant_sog"


def test_missing_images_and_bad_meta_are_named(small, tmp_path):
    files = sog_encode.encode(small, 2)
    del files["quats.webp"]
    with pytest.raises(SceneFormatError, match="has no 'quats.webp'"):
        read_scene(sog_encode.write_bundle(files, tmp_path / "noquats.sog"))
    files = sog_encode.encode(small, 2)
    meta = json.loads(files["meta.json"])
    meta["version"] = 7
    files["meta.json"] = json.dumps(meta).encode()
    with pytest.raises(SceneFormatError, match="version 7; pvfx reads versions 1 and 2"):
        read_scene(sog_encode.write_bundle(files, tmp_path / "v7.sog"))
    meta["version"], meta["count"] = 2, small.n * 10
    files["meta.json"] = json.dumps(meta).encode()
    with pytest.raises(SceneFormatError, match="texels"):
        read_scene(sog_encode.write_bundle(files, tmp_path / "count.sog"))


def test_a_folder_without_meta_json_is_not_a_scene(tmp_path):
    with pytest.raises(SceneFormatError, match="is a directory") as info:
        read_scene(tmp_path)
    assert ".spz" in str(info.value) and sog.META in str(info.value)
