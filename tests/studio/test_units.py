"""A stated real scale reaches field code as ctx.unit_m, the plan's ctx and the diagnostics."""

from __future__ import annotations

import pytest

from pvfx_mcp.errors import PvfxError
from tests.server.common import PHASES

RISE_10_CM = """\
def centers(t, xyz, ctx):
    out = xyz.copy()
    out[:, 2] += (0.10 / ctx.unit_m) * smoothstep(0.0, 2.0, t)
    return out
"""


def _animation(studio, **scale):
    scene = studio.load_scene("tabletop", overview=False, **scale)[0]["scene_id"]
    sel = studio.select(scene, label="ball", preview=False)[0]["selection_id"]
    return studio.propose_phases(scene, "rise 10 cm", phases=PHASES, selection_id=sel)


def test_field_code_writes_metres_through_ctx_unit_m(studio):
    plan = _animation(studio, unit_m=0.5)  # 1 scene unit = 50 cm: rising 10 cm is 0.2 units
    assert plan["ctx"]["unit_m"] == 0.5
    out = studio.set_field(plan["animation_id"], RISE_10_CM)
    d = studio.diagnose(plan["animation_id"])["diagnostics"]
    shift = d["overall"]["centers"]["centroid_shift_from_rest_end"]
    assert shift[2] == pytest.approx(0.2, abs=2e-3)
    assert "1 scene unit = 50 cm" in out["summary"]


def test_without_a_stated_scale_ctx_unit_m_is_a_clear_error(studio):
    plan = _animation(studio)
    assert "unit_m" not in plan["ctx"]
    with pytest.raises(PvfxError, match="ctx.unit_m is not available"):
        studio.set_field(plan["animation_id"], RISE_10_CM)
