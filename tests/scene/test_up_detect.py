"""Up detection on the real captures as trained, on all 24 axis-aligned rotations of them and of floorless
objects cut from them, on the built-in scene, and with training cameras beside the file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pvfx_mcp.scene import AXES, GaussianCloud, load_default_scene, load_ply, load_scene_file, save_ply
from pvfx_mcp.scene.frame import axis_vector, rotation_for_up
from pvfx_mcp.scene.orientation import detect_up
from tests.scene.up_cases import (
    TRUE_UP, floorless_objects, proper_rotations, shared_captures, turned, turned_axis,
)

ROTATION_TARGET = 0.95  # right on at least 95% of the 24 rotations; every miss flagged as low confidence


def case_ids(cases):
    return [c.name for c in cases]


@pytest.fixture(scope="module")
def cases(scenes_dir):
    return {c.name: c for c in shared_captures(scenes_dir) + floorless_objects(scenes_dir)}


@pytest.mark.parametrize("name", ["plant.ply", "academic_tarot_cards.ply", "playbot_lod2.ply", "plant.splat",
                                  "academic_tarot_cards.splat"])
def test_captures_as_trained_stand_up_confidently(cases, name):
    case = cases[name]
    found = detect_up(case.load(), source_path=case.path)
    assert found.axis == TRUE_UP and not found.low_confidence, found
    assert found.candidates[0].axis == TRUE_UP and abs(sum(c.probability for c in found.candidates) - 1) < 0.01


@pytest.mark.parametrize("name", ["plant.ply", "academic_tarot_cards.ply", "playbot_lod2.ply",
                                  "tarot box (no mat)", "plant foliage (no pot)", "playbot robot (no ground)"])
def test_geometry_alone_on_all_24_rotations(cases, name):
    """Rotated copies cancel the trainer's convention: only the Gaussians' shape and shading are read."""
    cloud = cases[name].load()
    right, misses = 0, []
    for r in proper_rotations():
        found = detect_up(turned(cloud, r), convention=None)
        if found.axis == turned_axis(r, TRUE_UP):
            right += 1
        else:
            misses.append(found)
    assert right >= ROTATION_TARGET * 24, (name, right, misses[:2])
    assert all(m.low_confidence for m in misses), [(m.axis, m.confidence) for m in misses]


def test_when_unsure_the_upside_down_alternative_is_shown(cases):
    """Without a support or the file's convention the sign is a close call: the sheet must offer both ends."""
    for case in floorless_objects_of(cases):
        found = detect_up(case.load(), convention=None)
        if found.low_confidence:
            assert {"-y", "+y"} <= {c.axis for c in found.likely()}, (case.name, found.candidates)


def floorless_objects_of(cases):
    return [c for c in cases.values() if c.kind == "floorless"]


def test_floorless_objects_as_trained_are_confident(cases):
    for case in floorless_objects_of(cases):
        found = detect_up(case.load(), convention=TRUE_UP)
        assert found.axis == TRUE_UP and not found.low_confidence, (case.name, found)


def test_default_scene_and_its_rotations():
    cloud = load_default_scene().cloud
    for r in proper_rotations()[::4]:
        found = detect_up(turned(cloud, r), convention=None)
        assert found.axis == turned_axis(r, "+z") and found.confidence > 0.9, found
        assert "floor, table or mat" in found.cue


def test_detection_is_reported_and_a_stated_axis_wins(scenes_dir):
    detected = load_scene_file(scenes_dir / "plant.ply")
    assert detected.frame.method == "detected" and detected.frame.up_axis == "-y"
    assert detected.frame.detection is not None and detected.frame.detection.axis == "-y"
    stated = load_scene_file(scenes_dir / "plant.ply", up="+x")
    assert stated.frame.method == "user" and stated.frame.up_axis == "+x" and stated.frame.confidence == 1.0
    assert stated.frame.detection is None


def test_ambiguous_cloud_has_low_confidence():
    rng = np.random.default_rng(3)
    n = 20_000
    quats = rng.normal(size=(n, 4)).astype(np.float32)
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    blob = GaussianCloud(
        means=rng.normal(size=(n, 3)).astype(np.float32),
        quats=quats,
        scales=np.full((n, 3), 0.01, np.float32) * rng.uniform(0.05, 1, (n, 3)).astype(np.float32),
        opacities=np.full(n, 0.5, np.float32),
        sh=np.zeros((n, 1, 3), np.float32),
    )
    found = detect_up(blob, convention=None)
    assert found.confidence < 0.3 and found.low_confidence and len(found.likely()) == 4


# ------------------------------------------------------------------ cameras beside the file
def orbit_cameras(up: str, centre: np.ndarray, radius: float, count: int = 24) -> list[tuple[np.ndarray, np.ndarray]]:
    """(position, camera-to-world rotation in OpenCV axes) of cameras circling ``centre`` 25 degrees above it."""
    u = axis_vector(up)
    a = np.roll(u, 1) if abs(u[0]) < 0.5 else np.array([0.0, 1.0, 0.0])
    a = a - (a @ u) * u
    a /= np.linalg.norm(a)
    b = np.cross(u, a)
    out = []
    for t in np.linspace(0, 2 * np.pi, count, endpoint=False):
        pos = centre + radius * (np.cos(np.radians(25)) * (np.cos(t) * a + np.sin(t) * b) + np.sin(np.radians(25)) * u)
        fwd = (centre - pos) / np.linalg.norm(centre - pos)
        right = np.cross(fwd, u)
        right /= np.linalg.norm(right)
        down = np.cross(fwd, right)
        out.append((pos, np.stack([right, down, fwd], axis=1)))
    return out


@pytest.fixture(scope="module")
def lying_box(cases, tmp_path_factory):
    """The card box, off its mat, saved with its up along file +x (the trainer's -y convention is wrong here)."""
    cloud = cases["tarot box (no mat)"].load()
    r = rotation_for_up("+x").T @ rotation_for_up("-y")  # file -y -> +x
    folder = tmp_path_factory.mktemp("lying_box")
    save_ply(turned(cloud, r), folder / "box.ply")
    return folder / "box.ply"


def test_inria_cameras_json_beside_the_file_decides(lying_box):
    cloud = load_ply(lying_box)
    without = detect_up(cloud, source_path=lying_box)
    assert without.low_confidence, without  # the -y convention is wrong here and the box alone is a close call
    centre = np.median(cloud.means, axis=0)
    cams = [{"id": i, "img_name": f"{i:04d}", "width": 800, "height": 600, "fx": 700.0, "fy": 700.0,
             "position": pos.tolist(), "rotation": rot.tolist()}
            for i, (pos, rot) in enumerate(orbit_cameras("+x", centre, 3.0))]
    (lying_box.parent / "cameras.json").write_text(json.dumps(cams))
    try:
        found = detect_up(cloud, source_path=lying_box)
    finally:
        (lying_box.parent / "cameras.json").unlink()
    assert found.axis == "+x" and found.confidence > 0.95, found
    assert "cameras.json beside the file (24 cameras" in found.cue


def test_nerfstudio_transforms_json_is_read_in_opengl_axes(lying_box):
    cloud = load_ply(lying_box)
    centre = np.median(cloud.means, axis=0)
    frames = []
    for i, (pos, rot) in enumerate(orbit_cameras("+x", centre, 3.0)):
        c2w = np.eye(4)
        c2w[:3, :3] = rot * np.array([1.0, -1.0, -1.0])  # OpenCV -> OpenGL camera axes (y up, z back)
        c2w[:3, 3] = pos
        frames.append({"file_path": f"images/{i:04d}.png", "transform_matrix": c2w.tolist()})
    (lying_box.parent / "transforms.json").write_text(json.dumps({"camera_model": "OPENCV", "frames": frames}))
    try:
        found = detect_up(cloud, source_path=lying_box)
    finally:
        (lying_box.parent / "transforms.json").unlink()
    assert found.axis == "+x" and found.confidence > 0.95 and "transforms.json" in found.cue, found


def test_a_sidecar_from_another_frame_or_a_broken_one_is_ignored_with_the_reason(lying_box):
    cloud = load_ply(lying_box)
    far = np.median(cloud.means, axis=0) + 50.0  # cameras circling somewhere else: not this scene's frame
    cams = [{"position": pos.tolist(), "rotation": rot.tolist()} for pos, rot in orbit_cameras("+z", far, 3.0)]
    (lying_box.parent / "cameras.json").write_text(json.dumps(cams))
    try:
        found = detect_up(cloud, source_path=lying_box)
        assert "cameras" not in [c.name for c in found.cues]
        assert any("cameras.json beside the file was ignored" in n and "do not look at this scene" in n
                   for n in found.notes), found.notes
        (lying_box.parent / "cameras.json").write_text('[{"position": [0, 0], "rotation": "x"}')
        found = detect_up(cloud, source_path=lying_box)
        assert any("not valid JSON" in n for n in found.notes), found.notes
    finally:
        (lying_box.parent / "cameras.json").unlink()


def test_pvfx_canonical_export_reloads_with_plus_z_up(scenes_dir, tmp_path):
    scene = load_scene_file(scenes_dir / "plant.ply")
    out = scene.save_ply(tmp_path / "canonical.ply", frame="canonical")
    again = load_scene_file(out)
    assert again.frame.up_axis == "+z" and again.frame.confidence > 0.95
    assert "pvfx wrote it with +z up" in again.frame.cue


def test_every_axis_is_ranked(cases):
    found = detect_up(cases["plant.ply"].load())
    assert sorted(c.axis for c in found.candidates) == sorted(AXES)
    assert found.probability(found.axis) == found.confidence
    assert [c.probability for c in found.candidates] == sorted((c.probability for c in found.candidates), reverse=True)
