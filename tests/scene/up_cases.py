"""The captures up detection is measured on (tests/scene/test_up_detect.py and benchmarks/bench_up.py).

Every shared capture has up = -y in its file. The floorless objects are
real captures cut off their support here (a floor or mat makes detection
easy; without one only the object's own shape and shading are left):

- ``tarot box``: the card box of academic_tarot_cards without the mat under it
  (the mat is at y > 0.45; the README's box selection is y < 0.44);
- ``plant foliage``: plant.ply cut above its pot (the white rim starts at y = 0.14);
- ``playbot robot``: the hovering robot of playbot_lod2 without the ground it
  floats over (the ground's top is at y ~ -0.15, the robot's jet ends at -0.2).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from pvfx_mcp.scene import GaussianCloud, load_ply, load_splat
from pvfx_mcp.scene.frame import rotate_cloud

TRUE_UP = "-y"


@dataclass(frozen=True)
class UpCase:
    name: str
    path: Path  # the file it comes from
    select: Callable[[GaussianCloud], np.ndarray] | None = None  # crop; None = the whole file
    kind: str = "capture"  # "capture" (a file as trained) | "floorless" (a crop of one)

    def load(self) -> GaussianCloud:
        cloud = load_splat(self.path) if self.path.suffix == ".splat" else load_ply(self.path)
        return cloud if self.select is None else cloud.subset(self.select(cloud))


def shared_captures(scenes: Path) -> list[UpCase]:
    return [
        UpCase("plant.ply", scenes / "plant.ply"),
        UpCase("academic_tarot_cards.ply", scenes / "academic_tarot_cards.ply"),
        UpCase("playbot_lod2.ply", scenes / "extra" / "playbot_lod2.ply"),
        UpCase("plant.splat", scenes / "originals" / "plant.splat"),
        UpCase("academic_tarot_cards.splat", scenes / "originals" / "academic_tarot_cards.splat"),
    ]


def floorless_objects(scenes: Path) -> list[UpCase]:
    return [
        UpCase("tarot box (no mat)", scenes / "academic_tarot_cards.ply", lambda c: c.means[:, 1] < 0.44, "floorless"),
        UpCase("plant foliage (no pot)", scenes / "plant.ply", lambda c: c.means[:, 1] < 0.13, "floorless"),
        UpCase("playbot robot (no ground)", scenes / "extra" / "playbot_lod2.ply", lambda c: c.means[:, 1] < -0.17,
               "floorless"),
    ]


def proper_rotations() -> list[np.ndarray]:
    """The 24 axis-aligned proper rotations (signed permutation matrices with determinant +1)."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            for row, (col, s) in enumerate(zip(perm, signs)):
                m[row, col] = s
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


def turned_axis(rotation: np.ndarray, axis: str) -> str:
    """Where a file axis ends up after ``rotation``."""
    v = np.zeros(3)
    v["xyz".index(axis[1])] = 1.0 if axis[0] == "+" else -1.0
    w = rotation @ v
    i = int(np.argmax(np.abs(w)))
    return ("+" if w[i] > 0 else "-") + "xyz"[i]


def turned(cloud: GaussianCloud, rotation: np.ndarray) -> GaussianCloud:
    return rotate_cloud(cloud, rotation, np.zeros(3))
