import json
import zipfile

import numpy as np
import pytest

from pvfx_mcp.animation.model import Animation, Phase, Plan
from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.export import load_bundle, write_bundle

CODE_1 = "def centers(xyz, t, duration, ctx):\n    return xyz\n"
CODE_2 = "def opacities(alpha, t, duration, ctx):\n    return alpha * (1 - t / duration)\n"


def make_animation() -> Animation:
    anim = Animation(id="anim_1a2b3c", scene_id="scn_000001", selection_id="sel_000001",
                     selection_count=4, description="the leaves fade out", duration=3.0)
    anim.add_plan(Plan(description="fade", duration=3.0,
                       phases=[Phase(start=0, end=3, title="fade", opacities="to zero")]))
    anim.add_version("A", CODE_1, "initial")
    anim.add_version("A", CODE_2, "feedback", feedback="make it fade")
    anim.add_version("B", CODE_2, "initial")
    anim.set_diagnostics("A", 2, {"max_speed": 0.0, "final_alpha_mean": 0.01})
    anim.record_score("A", 82, "fades well")
    return anim


def test_round_trip(tmp_path):
    anim = make_animation()
    sel = np.array([3, 17, 42, 99])
    scene = {"source": "/data/plant.ply", "up": "-y", "center": "bottom"}
    path = write_bundle(tmp_path / "b.zip", anim, scene, sel, {"name": "leaves", "recipe": "box"},
                        extras={"exports": ["orbit.mp4"]})
    back = load_bundle(path)
    assert isinstance(back.animation, Animation)
    assert back.animation == anim
    assert back.animation.hypothesis("A").version(1).code == CODE_1
    assert back.animation.hypothesis("A").version(2).diagnostics["final_alpha_mean"] == 0.01
    assert back.animation.best().name == "A"
    np.testing.assert_array_equal(back.selection, sel)
    assert back.scene == scene and back.selection_meta["name"] == "leaves"
    assert back.extras == {"exports": ["orbit.mp4"]}
    with zipfile.ZipFile(path) as zf:  # plain JSON inside, readable without pvfx
        doc = json.loads(zf.read("bundle.json"))
    assert doc["format"] == "pvfx-bundle" and doc["selection"]["count"] == 4


def test_bad_bundles_are_clear_errors(tmp_path):
    (tmp_path / "x.zip").write_bytes(b"not a zip")
    with pytest.raises(InvalidArgument, match="not a pvfx animation bundle"):
        load_bundle(tmp_path / "x.zip")
    anim = make_animation().model_dump(mode="json")
    anim["duration"] = -1
    write_bundle(tmp_path / "y.zip", anim, {"source": "builtin:tabletop"})
    with pytest.raises(InvalidArgument, match="invalid"):
        load_bundle(tmp_path / "y.zip")
