"""Cameras: view helpers aim at the target, follow the canonical-frame conventions, JSON round trips."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pvfx_mcp.renderer import NAMED_VIEWS, Camera, frame_bbox_camera, look_at, named_view_camera, orbit_camera


def _project(cam: Camera, p) -> tuple[np.ndarray, float]:
    pc = cam.viewmat[:3, :3] @ np.asarray(p, dtype=np.float64) + cam.viewmat[:3, 3]
    return np.array([cam.fx * pc[0] / pc[2] + cam.cx, cam.fy * pc[1] / pc[2] + cam.cy]), pc[2]


def test_look_at_puts_target_at_centre_and_up_at_top():
    cam = look_at((3.0, 1.0, 2.0), (0.1, -0.2, 0.3), width=320, height=200)
    uv, z = _project(cam, (0.1, -0.2, 0.3))
    assert z > 0
    np.testing.assert_allclose(uv, (160, 100), atol=1e-9)
    np.testing.assert_allclose(cam.position, (3.0, 1.0, 2.0), atol=1e-12)
    # A point above the target (+z) appears higher in the image (smaller v).
    uv_up, _ = _project(cam, (0.1, -0.2, 0.8))
    assert uv_up[1] < uv[1]


@pytest.mark.parametrize("az,el", [(0, 0), (90, 20), (180, -10), (270, 45), (33, 80)])
def test_orbit_conventions(az, el):
    target = np.array([0.5, -1.0, 0.2])
    cam = orbit_camera(target, az, el, 4.0, width=64, height=48)
    uv, z = _project(cam, target)
    np.testing.assert_allclose(uv, (32, 24), atol=1e-9)
    np.testing.assert_allclose(z, 4.0, atol=1e-9)
    off = cam.position - target
    a, e = np.radians(az), np.radians(el)
    np.testing.assert_allclose(off / 4.0, (np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)), atol=1e-9)


def test_front_and_left_sides():
    # Front looks from +x: the object's left (+y) is on the image's right.
    cam = orbit_camera((0, 0, 0), 0, 0, 5.0, width=100, height=100)
    assert cam.position[0] > 4.9
    assert _project(cam, (0, 0.5, 0))[0][0] > 50
    cam_left = orbit_camera((0, 0, 0), 90, 0, 5.0)
    assert cam_left.position[1] > 4.9


@pytest.mark.parametrize("name", list(NAMED_VIEWS))
def test_named_views_frame_the_box(name):
    lo, hi = np.array([-0.3, -0.5, -0.2]), np.array([0.3, 0.5, 0.6])
    cam = named_view_camera(name, lo, hi, 128, 96)
    uv, z = _project(cam, (lo + hi) / 2)
    np.testing.assert_allclose(uv, (64, 48), atol=1e-6)
    corners = [(x, y, zz) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for zz in (lo[2], hi[2])]
    pts = np.array([_project(cam, c)[0] for c in corners])
    assert np.all(pts >= -1e-6) and np.all(pts[:, 0] <= 128 + 1e-6) and np.all(pts[:, 1] <= 96 + 1e-6)
    # "Fills the frame": the outermost corner sits exactly at the default 1.1 margin.
    reach = max(np.abs(pts[:, 0] - 64).max() / 64, np.abs(pts[:, 1] - 48).max() / 48)
    assert reach == pytest.approx(1 / 1.1, abs=1e-6)


def test_top_view_looks_down():
    cam = named_view_camera("top", (-1, -1, -1), (1, 1, 1), 64, 64)
    forward = cam.viewmat[2, :3]
    assert forward[2] < -0.99
    assert np.all(np.isfinite(cam.viewmat))


def test_unknown_view_lists_names():
    with pytest.raises(ValueError, match="front-left"):
        named_view_camera("sideways", (0, 0, 0), (1, 1, 1), 64, 64)


def test_frame_bbox_camera_margin():
    lo, hi = np.zeros(3), np.ones(3)
    tight = frame_bbox_camera(lo, hi, 30, 10, 64, 64, margin=1.0)
    loose = frame_bbox_camera(lo, hi, 30, 10, 64, 64, margin=1.5)
    assert np.linalg.norm(loose.position - 0.5) > np.linalg.norm(tight.position - 0.5)


def test_json_round_trip_and_with_size():
    cam = orbit_camera((0.1, 0.2, 0.3), 40, 25, 3.0, width=200, height=100, fov_deg=50)
    back = Camera.from_json(json.loads(json.dumps(cam.to_json())))
    assert (back.width, back.height) == (200, 100)
    np.testing.assert_allclose(back.viewmat, cam.viewmat)
    np.testing.assert_allclose([back.fx, back.fy, back.cx, back.cy], [cam.fx, cam.fy, cam.cx, cam.cy])
    half = cam.with_size(100, 50)
    np.testing.assert_allclose([half.fx, half.cx, half.cy], [cam.fx / 2, 50, 25])
    np.testing.assert_allclose(half.position, cam.position)


@pytest.mark.parametrize(
    "patch,match",
    [
        ({"fx": "wide"}, "fx"),
        ({"fy": -3.0}, "focal"),
        ({"width": 12.5}, "width"),
        ({"height": 0}, "height"),
        ({"viewmat": [[1, 0, 0], [0, 1, 0]]}, "viewmat"),
        ({"viewmat": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "rigid"),
        ({"viewmat": "eye"}, "viewmat"),
    ],
)
def test_bad_json_raises_value_error(patch, match):
    data = look_at((2, 0, 0), (0, 0, 0), width=32, height=32).to_json()
    data.update(patch)
    with pytest.raises(ValueError, match=match):
        Camera.from_json(data)


def test_missing_key_and_non_dict():
    data = look_at((2, 0, 0), (0, 0, 0)).to_json()
    del data["cx"]
    with pytest.raises(ValueError, match="missing"):
        Camera.from_json(data)
    with pytest.raises(ValueError):
        Camera.from_json([1, 2, 3])
