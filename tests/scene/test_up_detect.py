"""Up-axis detection on every real capture, on rotated copies and on the default scene."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.scene import AXES, load_default_scene, load_ply, load_scene_file, load_splat
from pvfx_mcp.scene.frame import rotate_cloud, rotation_for_up
from pvfx_mcp.scene.up_detect import detect_up

CAPTURES = [
    "plant.ply",
    "academic_tarot_cards.ply",
    "extra/playbot_lod2.ply",
    "originals/plant.splat",
    "originals/academic_tarot_cards.splat",
]


def _load(path):
    return load_splat(path) if path.suffix == ".splat" else load_ply(path)


def turned(cloud, true_up: str, new_up: str):
    """The cloud rotated so that its up axis (true_up) becomes new_up."""
    r = rotation_for_up(new_up).T @ rotation_for_up(true_up)
    return rotate_cloud(cloud, r, np.zeros(3))


@pytest.mark.parametrize("rel", CAPTURES)
def test_every_capture_is_up_minus_y(scenes_dir, rel):
    found = detect_up(_load(scenes_dir / rel))
    assert found.axis == "-y", found
    assert 0.5 < found.confidence <= 1.0
    assert "y" in found.cue


@pytest.mark.parametrize("rel", ["plant.ply", "academic_tarot_cards.ply", "extra/playbot_lod2.ply"])
def test_rotated_captures(scenes_dir, rel):
    cloud = load_ply(scenes_dir / rel)
    for new_up in AXES:
        found = detect_up(turned(cloud, "-y", new_up))
        assert found.axis == new_up, (rel, new_up, found)


def test_default_scene_and_its_rotations():
    cloud = load_default_scene().cloud
    assert detect_up(cloud).axis == "+z"
    for new_up in ("+x", "-y", "-z"):
        assert detect_up(turned(cloud, "+z", new_up)).axis == new_up


def test_detection_is_reported_and_a_stated_axis_wins(scenes_dir):
    detected = load_scene_file(scenes_dir / "plant.ply")
    assert detected.frame.method == "detected" and detected.frame.up_axis == "-y"
    stated = load_scene_file(scenes_dir / "plant.ply", up="+x")
    assert stated.frame.method == "user" and stated.frame.up_axis == "+x" and stated.frame.confidence == 1.0


def test_ambiguous_cloud_has_low_confidence():
    rng = np.random.default_rng(3)
    n = 20_000
    quats = rng.normal(size=(n, 4)).astype(np.float32)
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    from pvfx_mcp.scene import GaussianCloud

    blob = GaussianCloud(
        means=rng.normal(size=(n, 3)).astype(np.float32),
        quats=quats,
        scales=np.full((n, 3), 0.01, np.float32) * rng.uniform(0.05, 1, (n, 3)).astype(np.float32),
        opacities=np.full(n, 0.5, np.float32),
        sh=np.zeros((n, 1, 3), np.float32),
    )
    assert detect_up(blob).confidence < 0.3
