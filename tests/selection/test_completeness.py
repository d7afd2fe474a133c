"""Selection completeness on the real captures: what an object about to move would leave behind.

The card box (tarot) and the plant, selected the way a model does (a box above the mat, a find_objects
candidate), refined the way it does (drop_outliers, complete): the unselected visible weight left in the
object's rest volume above its support is <= 2% of the object's, as the selection result reports it, and
drop_outliers no longer strips the large soft splats that carry the box's look.
"""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.selection import find_candidates
from pvfx_mcp.selection import refine as R
from pvfx_mcp.selection.completeness import completeness, removed_weight, visible_weight
from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace

pytestmark = pytest.mark.shared_data


@pytest.fixture(scope="module")
def studio(tmp_path_factory, scenes_dir):
    st = Studio(Workspace(tmp_path_factory.mktemp("ws")), policy=AllowedRoots.of([scenes_dir]))
    yield st
    st.close()


def test_visible_weight_is_opacity_times_projected_area():
    from pvfx_mcp.scene.model import GaussianCloud

    n = 2
    cloud = GaussianCloud(means=np.zeros((n, 3), np.float32), quats=np.tile([1, 0, 0, 0], (n, 1)).astype(np.float32),
                          scales=np.array([[1, 1, 1], [2, 1, 0.5]], np.float32),
                          opacities=np.array([0.5, 1.0], np.float32), sh=np.zeros((n, 1, 3), np.float32))
    w = visible_weight(cloud)
    assert w[0] == pytest.approx(0.5 * np.pi)  # a unit sphere: area pi from every side
    # axis-aligned ellipsoid: seen along x the ellipse is 1 x 0.5, along y 2 x 0.5, along z 2 x 1
    assert w[1] == pytest.approx(np.pi * (0.5 + 1.0 + 2.0) / 3)


def test_card_box_drop_outliers_keeps_its_soft_splats(studio, scenes_dir):
    scene = studio.load_scene(str(scenes_dir / "academic_tarot_cards.ply"), up="-y", overview=False)[0]["scene_id"]
    box = studio.select(scene, box_min=[-10, -10, -0.44], box_max=[10, 10, 10], name="box", preview=False)[0]
    assert box["left_behind"]["inside"]["visible_weight_share"] <= 0.02
    info, images = studio.refine_selection("box", "drop_outliers")
    assert info["removed"]["count"] > 0 and info["removed"]["visible_weight_share"] < 0.02
    assert info["left_behind"]["inside"]["visible_weight_share"] <= 0.02, info["left_behind"]
    # the plain statistical filter strips most of what shows of the box: reported, not silent
    cloud = studio.scene(scene).cloud
    mask = cloud.means[:, 2] > -0.44
    plain = R.drop_outliers(cloud, mask, keep_overlapping=False)
    assert removed_weight(cloud, mask, plain)["visible_weight_share"] > 0.3
    assert completeness(cloud, plain).inside_share > 0.1


def test_plant_candidate_completed(studio, scenes_dir):
    scene = studio.load_scene(str(scenes_dir / "plant.ply"), up="-y", overview=False)[0]["scene_id"]
    found = find_candidates(studio.scene(scene).cloud)
    plant = max(found.candidates, key=lambda c: int(c.mask.sum()))
    info, images = studio.select(scene, candidate=plant.id, name="plant")
    left = info["left_behind"]
    if left["inside"]["visible_weight_share"] > 0.02:  # a preview of what would stay behind comes with it
        assert len(images) == 2 and "preview_sheet_id" in left
    done, _ = studio.refine_selection("plant", "complete", name="plant")
    assert done["left_behind"]["inside"]["visible_weight_share"] <= 0.02
    assert done["count"] >= info["count"]
