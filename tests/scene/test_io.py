"""PLY / .splat reading and writing on the real captures."""

from __future__ import annotations

import numpy as np
import plyfile
import pytest

from pvfx_mcp.scene import SH_C0, load_ply, load_splat, read_ply, save_ply, save_splat

ARRAYS = ("means", "quats", "scales", "opacities", "sh")


def assert_clouds_identical(a, b):
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x.view(np.uint32), y.view(np.uint32)), f"{name} differs bitwise"


@pytest.mark.parametrize("rel", ["plant.ply", "extra/playbot_lod2.ply"])
def test_ply_roundtrip_is_bit_exact(scenes_dir, tmp_path, rel):
    first = load_ply(scenes_dir / rel)
    save_ply(first, tmp_path / "out.ply")
    second = load_ply(tmp_path / "out.ply")
    assert_clouds_identical(first, second)
    # The stored values themselves come back too (logits, log-scales, raw quaternions).
    orig = plyfile.PlyData.read(str(scenes_dir / rel))["vertex"].data
    back = plyfile.PlyData.read(str(tmp_path / "out.ply"))["vertex"].data
    for name in orig.dtype.names:
        assert np.array_equal(orig[name], back[name]), name


def test_activations_and_sh_layout(scenes_dir):
    cloud = load_ply(scenes_dir / "extra/playbot_lod2.ply")
    raw = plyfile.PlyData.read(str(scenes_dir / "extra/playbot_lod2.ply"))["vertex"].data
    assert cloud.sh_degree == 2 and cloud.sh.shape == (125_000, 9, 3)
    # f_rest is channel-major: f_rest_0..7 are the 8 red coefficients, 8..15 green, 16..23 blue.
    for c in range(3):
        for j in range(8):
            assert np.array_equal(cloud.sh[:, 1 + j, c], raw[f"f_rest_{c * 8 + j}"])
    assert np.array_equal(cloud.sh[:, 0, 1], raw["f_dc_1"])
    np.testing.assert_allclose(cloud.opacities, 1 / (1 + np.exp(-raw["opacity"].astype(np.float64))), rtol=1e-6)
    np.testing.assert_allclose(cloud.scales[:, 2], np.exp(raw["scale_2"].astype(np.float64)), rtol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(cloud.quats, axis=1), 1.0, atol=1e-6)
    assert cloud.sh.dtype == np.float32 and cloud.means.dtype == np.float32


def test_splat_matches_the_ply_of_the_same_capture(scenes_dir):
    ply = load_ply(scenes_dir / "plant.ply")
    splat = load_splat(scenes_dir / "originals/plant.splat")
    assert splat.n == ply.n and splat.sh_degree == 0
    assert np.array_equal(splat.means, ply.means)
    np.testing.assert_allclose(splat.scales, ply.scales, rtol=1e-6)
    # Colour quantised to 1/255 in rgb -> f_dc = (c - 0.5) / SH_C0; alpha = a / 255.
    np.testing.assert_allclose(splat.sh[:, 0], ply.sh[:, 0], atol=1e-6 / SH_C0)
    np.testing.assert_allclose(splat.opacities, ply.opacities, atol=1.01e-4)  # PLY clamps logit(0)
    # Same rotation up to the sign of the quaternion.
    dots = np.abs((splat.quats.astype(np.float64) * ply.quats).sum(axis=1))
    assert dots.min() > 1 - 1e-6


def test_splat_write_read_quantises_within_a_step(scenes_dir, tmp_path):
    ply = load_ply(scenes_dir / "academic_tarot_cards.ply")
    save_splat(ply, tmp_path / "t.splat")
    assert (tmp_path / "t.splat").stat().st_size == 32 * ply.n
    back = load_splat(tmp_path / "t.splat")
    assert np.array_equal(back.means, ply.means) and np.array_equal(back.scales, ply.scales)
    assert np.abs(back.base_rgb() - ply.base_rgb()).max() <= 0.5 / 255 + 1e-6
    assert np.abs(back.opacities - ply.opacities).max() <= 0.5 / 255 + 1e-6
    dots = np.abs((back.quats.astype(np.float64) * ply.quats).sum(axis=1))
    assert dots.min() > 0.999  # one byte per component: ~1 degree


def test_ascii_any_order_and_extra_properties(scenes_dir, tmp_path):
    cloud = load_ply(scenes_dir / "plant.ply").subset(np.arange(0, 113_648, 97))
    data = plyfile.PlyData.read(str(scenes_dir / "plant.ply"))["vertex"].data[::97]
    names = list(data.dtype.names)[::-1]  # reversed property order
    table = np.empty(len(data), dtype=[(n, "<f4") for n in names] + [("label", "<i4"), ("confidence", "<f4")])
    for n in names:
        table[n] = data[n]
    table["label"] = np.arange(len(data)) % 5
    table["confidence"] = 0.25
    plyfile.PlyData([plyfile.PlyElement.describe(table, "vertex")], text=True,
                    comments=["pvfx_label 3 vase", "pvfx_label 4 potted plant"]).write(str(tmp_path / "a.ply"))
    loaded, names_by_id = read_ply(tmp_path / "a.ply")
    assert np.array_equal(loaded.means, cloud.means)
    np.testing.assert_allclose(loaded.opacities, cloud.opacities, rtol=1e-6)  # ASCII floats round-trip %.9g
    assert np.array_equal(loaded.extra["label"], table["label"]) and loaded.extra["label"].dtype == np.int32
    assert np.all(loaded.extra["confidence"] == 0.25)
    assert names_by_id == {3: "vase", 4: "potted plant"}
    # Labels and names survive a write.
    save_ply(loaded, tmp_path / "b.ply", label_names=names_by_id)
    again, again_names = read_ply(tmp_path / "b.ply")
    assert np.array_equal(again.extra["label"], table["label"]) and again_names == names_by_id


def test_changed_parameters_are_written_through_the_inverse(scenes_dir, tmp_path):
    cloud = load_ply(scenes_dir / "plant.ply").subset(slice(0, 2000))
    cloud.opacities = np.full(cloud.n, 0.5, np.float32)
    cloud.scales = cloud.scales * 2
    save_ply(cloud, tmp_path / "c.ply")
    back = load_ply(tmp_path / "c.ply")
    np.testing.assert_allclose(back.opacities, 0.5, atol=1e-6)
    np.testing.assert_allclose(back.scales, cloud.scales, rtol=1e-6)


def test_zero_length_quaternion_becomes_identity(scenes_dir, tmp_path):
    data = plyfile.PlyData.read(str(scenes_dir / "plant.ply"))["vertex"].data[:50].copy()
    for k in ("rot_0", "rot_1", "rot_2", "rot_3"):
        data[k][:3] = 0.0
    plyfile.PlyData([plyfile.PlyElement.describe(data, "vertex")]).write(str(tmp_path / "q.ply"))
    cloud = load_ply(tmp_path / "q.ply")
    assert np.array_equal(cloud.quats[:3], np.tile([1, 0, 0, 0], (3, 1)).astype(np.float32))
    assert np.all(np.isfinite(cloud.quats))
