"""Scenes for the layout tests: the built-in tabletop (its generator's geometry is the ground truth),
as a layout and as a PLY without its labels (what a capture gives)."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.layout import NamedSelection, build_entities, build_layout
from pvfx_mcp.scene import load_default_scene, save_ply
from pvfx_mcp.scene.default_scene import BALL_AT, BULLDOZER_AT, MUG_AT, VASE_AT, tabletop_geometry

# Where the generator put each object (x, y), for naming candidates as a model would: by position.
OBJECT_XY = {"vase": VASE_AT, "bulldozer": BULLDOZER_AT, "ball": BALL_AT, "mug": MUG_AT}


@pytest.fixture(scope="session")
def geometry():
    return tabletop_geometry()


@pytest.fixture(scope="session")
def tabletop():
    return load_default_scene()


@pytest.fixture(scope="session")
def tabletop_layout(tabletop):
    return build_layout(tabletop.cloud)


def nearest_candidate(candidates, xy, above: float | None = None):
    """The candidate whose centre is nearest to xy (optionally only those centred above a height)."""
    pool = [c for c in candidates if above is None or c["center"][2] > above]
    return min(pool, key=lambda c: np.hypot(c["center"][0] - xy[0], c["center"][1] - xy[1]))


@pytest.fixture(scope="session")
def named_entities(tabletop_layout):
    """The tabletop's parts named by position and height, as a model would after find_objects."""
    layout = tabletop_layout
    cands = [c.as_dict() | {"mask": c.mask} for c in layout.candidates.candidates]
    sups = sorted(layout.candidates.supports, key=lambda s: s.height)
    named = [NamedSelection("floor", "sel_floor", sups[0].mask), NamedSelection("table", "sel_table", sups[1].mask)]
    vase = nearest_candidate(cands, VASE_AT)
    plant = nearest_candidate([c for c in cands if c["id"] != vase["id"]], VASE_AT, above=0.95)
    named.append(NamedSelection("vase", "sel_vase", vase["mask"] | plant["mask"]))
    named.append(NamedSelection("bulldozer", "sel_bulldozer", nearest_candidate(cands, BULLDOZER_AT)["mask"],
                                (1.0, 0.0, 0.0)))
    for name in ("ball", "mug"):
        named.append(NamedSelection(name, f"sel_{name}", nearest_candidate(cands, OBJECT_XY[name])["mask"]))
    return build_entities(layout, named)


@pytest.fixture(scope="session")
def stripped_tabletop_ply(tmp_path_factory):
    """The built-in scene written as a plain 3DGS PLY: no label property, nothing but Gaussians."""
    cloud = load_default_scene().cloud
    cloud.extra.pop("label", None)
    path = tmp_path_factory.mktemp("captures") / "tabletop_nolabels.ply"
    save_ply(cloud, path)
    return path
