"""SPZ: the spec's byte layout decoded exactly, every version written and read back, raw axes kept."""

from __future__ import annotations

import gzip
import struct

import numpy as np
import pytest

from pvfx_mcp.scene import CanonicalFrame, load_ply, load_scene_file, read_scene, write_scene
from pvfx_mcp.scene.formats import spz
from tests.scene.render_compare import min_psnr

SQRT1_2 = np.sqrt(0.5)


def _hand_built_v2_and_v3(version: int) -> bytes:
    """Two Gaussians laid out byte by byte from Niantic's spec (not through pvfx's writer)."""
    n, fbits = 2, 12
    pos = [(1.0, -2.0, 0.5), (-0.25, 0.0, 2047.0)]
    fixed = b"".join(struct.pack("<i", round(v * 4096))[:3] for p in pos for v in p)
    alphas = bytes([0, 255])
    colors = bytes([round(0.5 * 255), 0, 255] * 2)  # DC = (c / 255 - 0.5) / 0.15
    scales = bytes([160, 0, 255] * 2)  # log-scale = b / 16 - 10: 0, -10, 5.9375
    if version == 2:
        # x y z as (q + 1) * 127.5, w derived: the identity and a 90 degree turn about z.
        rotations = bytes([128, 128, 128]) + bytes([128, 128, round((SQRT1_2 + 1) * 127.5)])
    else:
        # smallest three: the largest's index (of x y z w) in the top 2 bits, then sign + 9-bit magnitude
        # of the others, the last index in the lowest bits.
        ident = 3 << 30  # w largest, x y z = 0
        # (x, y, z, w) = (0.6, 0, -0.8, 0): z is largest and negative, so every stored sign flips.
        comp = 2
        for value in (0.6, 0.0, 0.0):  # x, y, w
            comp = (comp << 10) | (int(value > 0) << 9) | round(511 * abs(value) / SQRT1_2)
        rotations = struct.pack("<I", ident) + struct.pack("<I", comp)
    header = struct.pack("<IIIBBBB", 0x5053474E, version, n, 0, fbits, 0, 0)
    return gzip.compress(header + fixed + alphas + colors + scales + rotations)


@pytest.mark.parametrize("version", [2, 3])
def test_the_spec_layout_decodes_exactly(tmp_path, version):
    path = tmp_path / f"hand_v{version}.spz"
    path.write_bytes(_hand_built_v2_and_v3(version))
    loaded = read_scene(path)
    c = loaded.cloud
    assert loaded.notes[0] == f"read as SPZ v{version}" and c.n == 2 and c.sh_degree == 0
    np.testing.assert_array_equal(c.means, np.array([(1.0, -2.0, 0.5), (-0.25, 0.0, 2047.0)], np.float32))
    np.testing.assert_allclose(c.opacities, [0.0, 1.0])
    np.testing.assert_allclose(c.sh[0, 0], (np.array([128, 0, 255]) / 255 - 0.5) / 0.15, rtol=1e-6)
    np.testing.assert_allclose(c.scales[0], np.exp([0.0, -10.0, 5.9375]), rtol=1e-6)
    np.testing.assert_allclose(c.quats[0], [1, 0, 0, 0], atol=1e-2)
    if version == 2:
        expected = [SQRT1_2, 0, 0, SQRT1_2]  # w x y z
        np.testing.assert_allclose(c.quats[1], expected, atol=6e-3)
    else:
        q = c.quats[1] * np.sign(c.quats[1][3])  # (w, x, y, z) = +-(0, -0.6, 0, 0.8) after the sign flip
        np.testing.assert_allclose(q, [0, -0.6, 0, 0.8], atol=2e-3)


@pytest.mark.parametrize("version", [2, 3, 4])
def test_every_version_round_trips_within_its_quantisation(scenes_dir, tmp_path, version):
    src = load_ply(scenes_dir / "extra/playbot_lod2.ply").subset(np.arange(0, 125_000, 5))
    path = write_scene(src, tmp_path / "p.spz", version=version)
    loaded = read_scene(path)
    got = loaded.cloud
    assert loaded.notes[0] == f"read as SPZ v{version}" and got.n == src.n and got.sh_degree == 2
    assert np.abs(got.means - src.means).max() <= 0.5 / 4096 + 1e-7  # 12 fractional bits
    assert np.abs(got.opacities - src.opacities).max() <= 0.5 / 255 + 1e-6
    colour_step = 1 / (0.15 * 255)
    assert np.abs(got.sh[:, 0] - np.clip(src.sh[:, 0], -0.5 / 0.15, 0.5 / 0.15)).max() <= colour_step / 2 + 1e-5
    inside = (np.log(src.scales) > -10) & (np.log(src.scales) < 5.9)
    assert np.abs(np.log(got.scales) - np.log(src.scales))[inside].max() <= 1 / 32 + 1e-5
    dots = np.abs((got.quats.astype(np.float64) * src.quats).sum(axis=1))
    assert np.percentile(dots, 1) > (0.999 if version >= 3 else 0.99)
    # SH degree 1 keeps 5 bits (steps of 8/128), degrees 2+ keep 4 (16/128), on the [-1, 1] range.
    rest = np.clip(src.sh[:, 1:], -1, 127 / 128)
    assert np.abs(got.sh[:, 1:4] - rest[:, :3]).max() <= 4 / 128 + 1 / 256
    assert np.abs(got.sh[:, 4:] - rest[:, 3:]).max() <= 8 / 128 + 1 / 256


def test_large_coordinates_use_fewer_fractional_bits(scenes_dir, tmp_path):
    src = load_ply(scenes_dir / "plant.ply").subset(slice(0, 5000))
    src.means = src.means * 4000 + np.float32(3000)  # reaches ~5000 units: beyond 12 fractional bits
    back = read_scene(write_scene(src, tmp_path / "far.spz")).cloud
    assert np.abs(back.means - src.means).max() <= 0.5 / 1024 + 1e-3  # 10 fractional bits


def test_axes_are_kept_as_stored_and_a_flipped_file_loads_to_the_same_scene(scenes_dir, tmp_path):
    ply = load_scene_file(scenes_dir / "plant.ply")
    raw = read_scene(write_scene(ply.file_cloud(), tmp_path / "raw.spz")).cloud
    assert np.abs(raw.means - ply.file_cloud().means).max() < 2e-4  # no flip on write or read
    # The same capture packed into RUB (y and z negated, as an app converting from RDF writes it).
    flipped = CanonicalFrame.for_up("-z").to_canonical(ply.file_cloud())
    scene = load_scene_file(write_scene(flipped, tmp_path / "rub.spz"))
    assert scene.frame.up_axis == "+y" and ply.frame.up_axis == "-y"
    assert min_psnr(scene, ply) >= 40.0


def test_header_errors_name_the_problem(tmp_path):
    bad = tmp_path / "v9.spz"
    bad.write_bytes(gzip.compress(struct.pack("<IIIBBBB", 0x5053474E, 9, 10, 0, 12, 0, 0) + bytes(300)))
    with pytest.raises(Exception, match="spz version 9 in a gzip stream is not one pvfx reads"):
        read_scene(bad)
    deg = tmp_path / "deg.spz"
    deg.write_bytes(gzip.compress(struct.pack("<IIIBBBB", 0x5053474E, 3, 10, 7, 12, 0, 0) + bytes(300)))
    with pytest.raises(Exception, match="SH degree 7"):
        read_scene(deg)
    assert spz.layout(3, 10, 3) == {"positions": 90, "alphas": 10, "colors": 30, "scales": 30,
                                    "rotations": 40, "sh": 450}


def test_version_1_float16_positions(tmp_path):
    """v1 (Niantic's first layout): float16 positions, rotations as in v2."""
    n = 3
    pos = np.array([(0.5, -1.0, 2.0), (0.0, 0.25, -3.5), (100.0, 0.0, 1.0)], np.float16)
    body = pos.tobytes() + bytes([128] * n) + bytes([128] * 3 * n) + bytes([160] * 3 * n) + bytes([128] * 3 * n)
    path = tmp_path / "v1.spz"
    path.write_bytes(gzip.compress(struct.pack("<IIIBBBB", 0x5053474E, 1, n, 0, 0, 0, 0) + body))
    loaded = read_scene(path)
    assert loaded.notes[0] == "read as SPZ v1"
    np.testing.assert_array_equal(loaded.cloud.means, pos.astype(np.float32))
    np.testing.assert_allclose(loaded.cloud.scales, 1.0)
