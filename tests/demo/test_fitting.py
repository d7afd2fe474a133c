"""`pvfx-mcp demo --scene PATH` picks prompts that fit the candidates it finds on a user's capture."""

from __future__ import annotations

import pytest

from pvfx_mcp.demo.fitting import MIN_GAUSSIANS, candidates_from, fitting_prompts
from pvfx_mcp.studio import Studio
from pvfx_mcp.workspace import AllowedRoots, Workspace


@pytest.fixture
def studio(tmp_path, scenes_dir):
    s = Studio(Workspace(tmp_path / "ws"), policy=AllowedRoots.of([scenes_dir]))
    yield s
    s.close()


def _prompts(studio, path):
    scene = studio.load_scene(str(path), overview=False)[0]["scene_id"]
    found, _ = studio.find_objects(scene)
    layout = studio.describe_scene(scene, layout=True)["layout"]
    return found, fitting_prompts(candidates_from(found, layout))


@pytest.mark.shared_data
def test_prompts_fit_the_candidates_of_a_capture(studio, scenes_dir):
    found, prompts = _prompts(studio, scenes_dir / "extra" / "playbot_lod2.ply")
    sizes = {c["id"]: c for c in found["candidates"]}
    assert 3 <= len(prompts) <= 5
    for p in prompts:  # every prompt is on a detected candidate big enough to animate, and names it
        cid = int(p.label.removeprefix("#"))
        assert sizes[cid]["count"] >= MIN_GAUSSIANS and f"candidate {cid}" in p.prompt
        assert "bulldozer" not in p.prompt and "vase" not in p.prompt
    assert len({p.label for p in prompts}) >= 2  # several objects found: not everything on candidate 1
    by_key = {p.key: p for p in prompts}
    robot = max(found["candidates"], key=lambda c: c["count"])  # the standing robot is tall: it sways
    assert by_key["sway"].label == f"#{robot['id']}"
    assert "pools on support" in by_key["lava"].prompt  # it stands on the ground: it can melt onto it


@pytest.mark.shared_data
def test_a_single_object_capture_gets_prompts_for_its_shape(studio, scenes_dir):
    found, prompts = _prompts(studio, scenes_dir / "plant.ply")
    assert [c["id"] for c in found["candidates"]] == [1]
    keys = [p.key for p in prompts]
    assert keys[0] == "sway" and "lava" not in keys  # tall; nothing under it to pool on
    assert "green" in prompts[0].prompt
