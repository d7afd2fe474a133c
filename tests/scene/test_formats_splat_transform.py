"""PlayCanvas's splat-transform (npm) as the third-party reference for every format.

- What splat-transform writes (.spz v3 and v4, .sog, an unbundled SOG, .compressed.ply) loads in pvfx with
  the same count, decodes to the values splat-transform itself decodes, and renders like the PLY it came
  from (>= 40 dB).
- What pvfx writes (.ply, .splat, .spz v2-v4, and SOG v1 from the tests' encoder) loads back in
  splat-transform with the same count and values.

The tool comes from PVFX_SPLAT_TRANSFORM (``.ci/run`` installs it into .ci/node) or .ci/node itself;
where it is absent these tests skip (PVFX_REQUIRE_SPLAT_TRANSFORM=1 makes that a failure).
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pvfx_mcp.scene import load_ply, load_scene_file, read_scene, write_scene
from tests.scene import sog_encode
from tests.scene.render_compare import min_psnr

ROOT = Path(__file__).resolve().parents[2]
ARRAYS = ("means", "scales", "opacities", "sh")


@pytest.fixture(scope="module")
def splat_transform() -> str:
    tool = os.environ.get("PVFX_SPLAT_TRANSFORM") or str(ROOT / ".ci/node/node_modules/.bin/splat-transform")
    if not Path(tool).exists():
        msg = f"splat-transform not found at {tool} (npm install @playcanvas/splat-transform; .ci/run does)"
        if os.environ.get("PVFX_REQUIRE_SPLAT_TRANSFORM") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    return tool


def run(tool: str, *args) -> None:
    proc = subprocess.run([tool, "-q", "-w", *map(str, args)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]


def assert_same_values(ours, theirs, opacity_tol=1.1e-6):
    """pvfx's decode of a file vs splat-transform's decode of it (written out as a PLY), Gaussian by Gaussian."""
    assert ours.n == theirs.n and ours.sh_degree == theirs.sh_degree
    np.testing.assert_allclose(ours.means, theirs.means, atol=1e-6)
    np.testing.assert_allclose(ours.scales, theirs.scales, rtol=2e-6)
    np.testing.assert_allclose(ours.opacities, theirs.opacities, atol=opacity_tol)
    np.testing.assert_allclose(ours.sh, theirs.sh, atol=1e-6)
    dots = np.abs((ours.quats.astype(np.float64) * theirs.quats).sum(axis=1))
    assert dots.min() > 1 - 1e-6


@pytest.fixture(scope="module")
def converted(splat_transform, scenes_dir, tmp_path_factory):
    """plant.ply written by splat-transform in every format it writes."""
    d = tmp_path_factory.mktemp("st")
    src = scenes_dir / "plant.ply"
    outs = {"spz v4": d / "plant.spz", "spz v3": d / "plant_v3.spz", "sog": d / "plant.sog",
            "unbundled sog": d / "unbundled" / "meta.json", "compressed ply": d / "plant.compressed.ply"}
    outs["unbundled sog"].parent.mkdir()
    for label, out in outs.items():
        run(splat_transform, *(["--spz-version", "3"] if label == "spz v3" else []), src, out)
    return outs


def test_splat_transform_files_load_with_the_same_count_and_render_like_the_ply(converted, scenes_dir):
    ply = load_scene_file(scenes_dir / "plant.ply")
    for label, path in converted.items():
        scene = load_scene_file(path)
        assert scene.cloud.n == ply.cloud.n, label
        assert scene.frame.up_axis == ply.frame.up_axis, label  # the same canonical frame
        assert min_psnr(scene, ply) >= 40.0, label


def test_pvfx_decodes_each_format_as_splat_transform_does(splat_transform, converted, tmp_path):
    for label, path in converted.items():
        back = tmp_path / f"{label.replace(' ', '_')}.ply"
        run(splat_transform, path, back)
        ours, theirs = read_scene(path).cloud, read_scene(back)
        if label == "compressed ply":
            # splat-transform decodes an opacity byte of 0 to a logit of -inf; pvfx drops those as dirty data.
            assert any("opacity logit of -inf" in n for n in theirs.notes)
            ours = ours.subset(ours.opacities > 0)
        assert_same_values(ours, theirs.cloud)


def test_sh_survives_spz_and_compressed_ply_both_ways(splat_transform, scenes_dir, tmp_path):
    src = scenes_dir / "extra/playbot_lod2.ply"
    for out in (tmp_path / "pb.spz", tmp_path / "pb.compressed.ply"):
        run(splat_transform, src, out)
        back = tmp_path / (out.name + ".ply")
        run(splat_transform, out, back)
        ours, theirs = read_scene(out).cloud, read_scene(back).cloud
        if out.name.endswith("compressed.ply"):
            ours = ours.subset(ours.opacities > 0)
        assert ours.sh_degree == 2
        assert_same_values(ours, theirs)


def test_what_pvfx_writes_loads_back_in_splat_transform(splat_transform, scenes_dir, tmp_path):
    cloud = load_ply(scenes_dir / "extra/playbot_lod2.ply").subset(np.arange(0, 125_000, 10))
    written = [write_scene(cloud, tmp_path / "p.ply"), write_scene(cloud, tmp_path / "p.splat")]
    written += [write_scene(cloud, tmp_path / f"p_v{v}.spz", version=v) for v in (2, 3, 4)]
    for v in (1, 2):
        written.append(sog_encode.write_bundle(sog_encode.encode(cloud, v), tmp_path / f"p_v{v}.sog"))
    for path in written:
        back = tmp_path / f"{path.name}.st.ply"
        run(splat_transform, path, back)
        ours, theirs = read_scene(path).cloud, read_scene(back).cloud
        assert theirs.n == cloud.n, path.name
        # A stored PLY comes back as written; quantised formats as both tools decode them.
        assert_same_values(ours, theirs, opacity_tol=2e-6)
