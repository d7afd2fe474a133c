"""Candidate objects against ground truth: the built-in labelled tabletop and two real captures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pvfx_mcp.cli import main as cli_main
from pvfx_mcp.scene import GaussianCloud
from pvfx_mcp.selection.candidates import find_candidates
from pvfx_mcp.selection.colors import color_name
from pvfx_mcp.selection.masks import iou


@pytest.fixture(scope="module")
def tabletop_cands(tabletop):
    return find_candidates(tabletop.cloud)


def test_every_tabletop_object_is_one_candidate(tabletop, tabletop_cands):
    names = tabletop.label_names
    objects = {k: v for k, v in names.items() if v not in ("floor", "table")}
    assert len(tabletop_cands.candidates) == len(objects)
    matched = set()
    for label, name in objects.items():
        truth = tabletop.labels == label
        scores = [iou(c.mask, truth) for c in tabletop_cands.candidates]
        best = int(np.argmax(scores))
        assert scores[best] >= 0.9, f"{name}: best candidate IoU {scores[best]:.3f}"
        matched.add(best)
    assert len(matched) == len(objects)  # one candidate per object, none shared


def test_table_and_floor_are_supports_not_candidates(tabletop, tabletop_cands):
    for name in ("floor", "table"):
        truth = tabletop.labels == [k for k, v in tabletop.label_names.items() if v == name][0]
        assert max(iou(c.mask, truth) for c in tabletop_cands.candidates) < 0.05
        # The support list holds it, slab thickness, sides and legs included.
        assert max(iou(s.mask, truth) for s in tabletop_cands.supports) >= 0.95
    heights = sorted(s.height for s in tabletop_cands.supports)
    assert heights[0] == pytest.approx(0.0, abs=0.01)
    assert heights[1] == pytest.approx(0.75, abs=0.01)


def test_candidate_fields_are_consistent(tabletop, tabletop_cands):
    c = tabletop.cloud
    counts = [k.count for k in tabletop_cands.candidates]
    assert counts == sorted(counts, reverse=True)
    assert [k.id for k in tabletop_cands.candidates] == list(range(1, len(counts) + 1))
    for k in tabletop_cands.candidates:
        pts = c.means[k.mask]
        assert k.count == int(k.mask.sum())
        assert np.allclose(k.center, pts.mean(0), atol=1e-5)
        assert np.allclose(k.bbox_min, pts.min(0), atol=1e-5)
        assert np.array_equal(tabletop_cands.labels == k.id, k.mask)
    # Candidates, supports and floaters partition the scene.
    total = sum(counts) + sum(s.count for s in tabletop_cands.supports) + int(tabletop_cands.floaters.sum())
    assert total == c.n
    ball = max(tabletop_cands.candidates, key=lambda k: iou(k.mask, tabletop.labels == 5))
    assert "red" in ball.color


@pytest.mark.shared_data
def test_tarot_box_is_one_candidate_without_the_mat(tarot):
    scene, file_cloud = tarot
    cands = find_candidates(scene.cloud)
    box = file_cloud.means[:, 1] < 0.44
    mat = file_cloud.means[:, 1] > 0.45
    scores = [iou(k.mask, box) for k in cands.candidates]
    best = cands.candidates[int(np.argmax(scores))]
    assert max(scores) >= 0.9
    # Under the box the mat is hidden; what the capture put there (y > 0.45 but inside the
    # box's footprint) is the box's base. The visible mat around it must stay out.
    pts = scene.cloud.means
    lo, hi = np.percentile(pts[box, :2], 1, axis=0) - 0.01, np.percentile(pts[box, :2], 99, axis=0) + 0.01
    under_box = np.all((pts[:, :2] >= lo) & (pts[:, :2] <= hi), axis=1)
    visible_mat = mat & ~under_box
    assert visible_mat.sum() > 25000
    assert (best.mask & visible_mat).sum() < 0.01 * visible_mat.sum()
    assert (best.mask & mat).sum() < 0.08 * mat.sum()
    # The mat was found as a support surface, not as an object.
    assert any((s.mask & mat).sum() > 0.8 * mat.sum() for s in cands.supports)
    assert all((k.mask & mat).sum() < 0.5 * k.count or k.count < 0.01 * scene.cloud.n for k in cands.candidates)


@pytest.mark.shared_data
def test_plant_and_pot_are_one_candidate(plant):
    cands = find_candidates(plant.cloud)
    everything = plant.cloud.opacities >= 0  # the capture is the potted plant and nothing else
    assert len(cands.supports) == 0  # the pot's flat bottom is not a support: the plant is wider
    assert iou(cands.candidates[0].mask, everything) >= 0.95


def test_degenerate_inputs():
    def cloud(means):
        n = len(means)
        return GaussianCloud(np.asarray(means, np.float32).reshape(n, 3), np.tile([1, 0, 0, 0], (n, 1)).astype(np.float32),
                             np.full((n, 3), 0.01, np.float32), np.full(n, 0.9, np.float32), np.zeros((n, 1, 3), np.float32))

    empty = find_candidates(cloud(np.zeros((0, 3))))
    assert empty.candidates == [] and empty.supports == []
    same = find_candidates(cloud(np.zeros((50, 3))))
    assert len(same.candidates) == 1 and same.candidates[0].count == 50
    pts = np.random.default_rng(0).normal(size=(500, 3))
    pts[:5] = np.nan
    res = find_candidates(cloud(pts))
    assert res.floaters[:5].all()
    assert all(not k.mask[:5].any() for k in res.candidates)


def test_color_names():
    assert color_name((0.8, 0.1, 0.1)) == "red"
    assert color_name((0.1, 0.6, 0.1)) == "green"
    assert color_name((0.1, 0.2, 0.8)) == "blue"
    assert color_name((0.95, 0.95, 0.95)) == "white"
    assert color_name((0.02, 0.02, 0.02)) == "black"
    assert color_name((0.5, 0.5, 0.52)) == "grey"


def test_cli_json(capsys):
    assert cli_main(["candidates", "tabletop", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["candidates"]) == 5 and len(data["supports"]) == 2
    assert data["candidates"][0]["id"] == 1


def test_cli_bad_output_name(capsys, tmp_path):
    assert cli_main(["candidates", "tabletop", "--out", str(tmp_path / "marks.gif")]) == 2
    assert "png" in capsys.readouterr().err
