"""set_field through the Studio: one field-time budget per call (partial results that say which times),
queue time reported apart, and the protections note where one is missing. Runs on the built-in scene."""

import time

import pytest

from pvfx_mcp.executor import FieldExecutor
from pvfx_mcp.executor import pool as P
from pvfx_mcp.studio import Studio, animation_ops
from pvfx_mcp.workspace import AllowedRoots, Workspace

PLAN = [{"start": 0.0, "end": 2.0, "title": "rise", "centers": "rise"},
        {"start": 2.0, "end": 4.0, "title": "fall", "centers": "fall back"}]
FAST = "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 2] += 0.05 * t\n    return out\n"
# far slower per sample than the budget below allows for a whole set_field (a dry run and ~30 samples)
SLOW = ("def centers(t, xyz, ctx):\n    k = 0.0\n    for i in range(1500):\n"
        "        k = k + np.sin(xyz[:, 0] + i).mean()\n    out = xyz.copy()\n    out[:, 2] += 0.05 * t + 0.0 * k\n"
        "    return out\n")


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(P, "SIMULATE_MISSING", frozenset({"landlock"}))
        ex = FieldExecutor(timeout_s=10.0, workers=2)
        ex.protections()  # its workers start while the simulation is on
    ws = Workspace(tmp_path_factory.mktemp("ws"))
    st = Studio(ws, policy=AllowedRoots.of([ws.root]), executor=ex)
    info, _ = st.load_scene("tabletop", overview=False)
    sel, _ = st.select(info["scene_id"], label="vase", preview=False)
    anim = st.propose_phases(info["scene_id"], "rise and fall", phases=PLAN, selection_id=sel["selection_id"])
    yield st, anim["animation_id"]
    st.close()


def _per_sample_s(st) -> float:
    import numpy as np

    from pvfx_mcp.executor import compile_field

    xyz = np.random.default_rng(0).normal(size=(9000, 3)).astype(np.float32)
    prog = compile_field(SLOW)
    st.executor.evaluate(prog, xyz, xyz, xyz[:, 0], [0.0], 4.0, 7)
    t0 = time.monotonic()
    st.executor.evaluate(prog, xyz, xyz, xyz[:, 0], [0.5, 1.0], 4.0, 7)
    return (time.monotonic() - t0) / 2


def test_set_field_reports_field_time_and_missing_protections(studio):
    st, anim_id = studio
    out = st.set_field(anim_id, FAST, hypothesis="A")
    ft = out["field_time"]
    assert ft["budget_s"] == animation_ops.FIELD_CALL_BUDGET_S == 20.0
    assert ft["partial"] is False and not ft["exhausted"] and ft["samples"] > 10
    assert 0 < ft["used_s"] < 20.0 and ft["queue_wait_s"] >= 0.0
    assert "Landlock" in out["protections"] and "PARTIAL" not in out["summary"]


def test_a_slow_field_stops_at_the_call_budget_with_a_partial_result(studio, monkeypatch):
    st, anim_id = studio
    per_sample = _per_sample_s(st)
    budget = max(1.0, 12 * per_sample)  # a set_field needs ~60 samples (dry run, diagnostics, flicker)
    monkeypatch.setattr(animation_ops, "FIELD_CALL_BUDGET_S", budget)
    t0 = time.monotonic()
    out = st.set_field(anim_id, SLOW, hypothesis="B")
    wall = time.monotonic() - t0
    ft = out["field_time"]
    assert ft["partial"] is True and ft["exhausted"] is True, ft
    assert ft["used_s"] <= budget + 0.5, ft
    assert wall < budget + 10.0  # the budget, plus summaries on a busy machine
    assert out["checks"]["complete"] is False
    assert "PARTIAL" in out["summary"]
    if ft["dry_run"]["skipped"]:  # the dry run itself ran out (a very slow machine): no diagnostics
        assert ft["dry_run"]["evaluated"] != [] or ft["used_s"] > 0
    else:
        d = ft["diagnostics"]
        assert d["flicker_checked"] is False and set(d["evaluated"]).isdisjoint(d["skipped"])
        if d["skipped"]:
            assert {0.0, 4.0} <= set(d["evaluated"])  # key times first: the clip's ends
    assert out["version"] >= 1  # the partial result is stored like any other
    assert st.describe_animation(anim_id)["hypotheses"]["B"]["versions"] >= 1
