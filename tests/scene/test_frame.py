"""CanonicalFrame: proper rotations, means and orientations move together, exports invert."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.scene import AXES, CanonicalFrame, load_ply, load_scene_file, save_ply
from pvfx_mcp.scene.frame import axis_vector, perpendicular_axes, rotation_for_up
from pvfx_mcp.scene.orientation import thin_axes


def covariances(cloud):
    w, x, y, z = cloud.quats.astype(np.float64).T
    r = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], 1)
    s = cloud.scales.astype(np.float64)
    return np.einsum("nij,nj,nkj->nik", r, s * s, r)


@pytest.mark.parametrize("axis", AXES)
def test_rotation_is_proper_and_takes_up_to_z(axis):
    r = rotation_for_up(axis)
    assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
    assert np.array_equal(r @ axis_vector(axis), [0.0, 0.0, 1.0])


def test_unknown_axis_is_a_clear_error():
    with pytest.raises(InvalidArgument, match=r"\+x, -x, \+y, -y, \+z, -z"):
        CanonicalFrame.for_up("up")


@pytest.mark.parametrize("axis", ["-y", "+x", "-z"])
def test_means_and_covariances_rotate_together(scenes_dir, axis):
    cloud = load_ply(scenes_dir / "plant.ply").subset(slice(0, 5000))
    frame = CanonicalFrame.for_up(axis)
    canon = frame.to_canonical(cloud)
    r = frame.rotation
    np.testing.assert_allclose(canon.means, cloud.means @ r.T, atol=1e-7)
    np.testing.assert_allclose(covariances(canon), r @ covariances(cloud) @ r.T, rtol=1e-5, atol=1e-10)
    back = frame.to_file(canon)
    np.testing.assert_allclose(back.means, cloud.means, atol=1e-7)
    np.testing.assert_allclose(covariances(back), covariances(cloud), rtol=1e-5, atol=1e-10)
    assert np.array_equal(canon.sh, cloud.sh) and np.array_equal(canon.opacities, cloud.opacities)
    np.testing.assert_allclose(frame.sh_dir_transform @ r, np.eye(3), atol=1e-12)


def test_plant_stands_up_in_the_canonical_frame(scenes_dir):
    scene = load_scene_file(scenes_dir / "plant.ply")
    lo, hi = scene.cloud.bbox()
    assert scene.frame.up_axis == "-y" and scene.frame.method == "detected"
    # The white pot is below the green leaves in canonical coordinates.
    rgb = scene.cloud.base_rgb()
    white = (rgb.min(axis=1) > 0.75) & (rgb.max(axis=1) - rgb.min(axis=1) < 0.08)
    green = rgb[:, 1] - np.maximum(rgb[:, 0], rgb[:, 2]) > 0.05
    z = (scene.cloud.means[:, 2] - lo[2]) / (hi[2] - lo[2])
    assert white.sum() > 1000 and green.sum() > 1000
    assert np.median(z[white]) < 0.35 < 0.55 < np.median(z[green])


@pytest.mark.parametrize("center", ["bbox", "bottom", True])
def test_centring_and_export_back_to_the_file_frame(scenes_dir, tmp_path, center):
    scene = load_scene_file(scenes_dir / "academic_tarot_cards.ply", up="-y", center=center)
    lo, hi = scene.cloud.bbox()
    mid = (lo + hi) / 2
    np.testing.assert_allclose(mid[:2], 0.0, atol=1e-6)
    assert abs(lo[2] if center == "bottom" else mid[2]) < 1e-6
    original = load_ply(scenes_dir / "academic_tarot_cards.ply")
    scene.save_ply(tmp_path / "export.ply")
    exported = load_ply(tmp_path / "export.ply")
    np.testing.assert_allclose(exported.means, original.means, atol=1e-6)
    np.testing.assert_allclose(np.abs((exported.quats * original.quats).sum(1)), 1.0, atol=1e-6)
    assert np.array_equal(exported.opacities, original.opacities)  # untouched parameters stay bit-exact
    assert np.array_equal(exported.scales, original.scales)


def test_thin_axis_of_flat_gaussians_follows_the_rotation(scenes_dir):
    cloud = load_ply(scenes_dir / "academic_tarot_cards.ply")
    mat = cloud.means[:, 1] > 0.45  # the speckled mat under the box (file frame, up = -y)
    canon = CanonicalFrame.for_up("-y").to_canonical(cloud)
    thin, ratio = thin_axes(canon.quats[mat], canon.scales[mat])
    flat = ratio < 0.3
    assert np.median(np.abs(thin[flat, 2])) > 0.9  # the mat is horizontal: thin axis along +z


def test_save_ply_refuses_missing_directory(scenes_dir, tmp_path):
    cloud = load_ply(scenes_dir / "plant.ply").subset(slice(0, 10))
    with pytest.raises(Exception, match="does not exist"):
        save_ply(cloud, tmp_path / "missing" / "x.ply")


# ------------------------------------------------------------------ forward (which way the object faces)
@pytest.mark.parametrize("up", AXES)
def test_forward_goes_to_plus_x_by_a_proper_rotation(up):
    for forward in perpendicular_axes(up):
        frame = CanonicalFrame.for_up(up, forward=forward)
        r = frame.rotation
        assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
        assert np.array_equal(r @ axis_vector(up), [0, 0, 1]) and np.array_equal(r @ axis_vector(forward), [1, 0, 0])
        assert frame.forward_axis == forward and frame.forward_stated
    default = CanonicalFrame.for_up(up)
    assert not default.forward_stated
    assert np.array_equal(CanonicalFrame.for_up(up, forward=default.forward_axis).rotation, default.rotation)


def test_forward_along_up_is_a_clear_error():
    with pytest.raises(InvalidArgument, match=r"forward '\+y' is not perpendicular to up '-y'; use one of \+x, -x, \+z, -z"):
        CanonicalFrame.for_up("-y", forward="+y")
    with pytest.raises(InvalidArgument, match="unknown forward axis 'ahead'"):
        CanonicalFrame.for_up("-y", forward="ahead")


def test_forward_brings_the_side_seen_from_the_left_to_the_front_view(scenes_dir):
    from pvfx_mcp.view import cloud_image, robust_bounds, sh_transform, view_camera

    default = load_scene_file(scenes_dir / "plant.ply")
    left_side = default.frame.file_axis_of("+y")  # the file axis the 'left' view looks at
    turned = load_scene_file(scenes_dir / "plant.ply", forward=left_side)
    assert turned.frame.forward_axis == left_side and turned.frame.up_axis == default.frame.up_axis

    def view(scene, name):
        lo, hi = robust_bounds(scene.cloud.means)
        return cloud_image(scene.cloud, view_camera(name, lo, hi, 128), sh_dir_transform=sh_transform(scene)).astype(np.float64)

    a, b = view(default, "left"), view(turned, "front")
    psnr = 10 * np.log10(255.0**2 / max(np.mean((a - b) ** 2), 1e-12))
    assert psnr > 40, psnr
    assert np.mean(np.abs(view(default, "front") - b)) > 5  # and it is a different side from the old front
