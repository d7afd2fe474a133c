"""The animation record: plan validation messages, versions, revert, scores, ranking, JSON round trip."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from pvfx_mcp.animation.model import Animation, Plan, format_validation_error, parse_plan, version_diff
from pvfx_mcp.errors import InvalidArgument, NotFoundError

SPIN = "def centers(t, xyz, ctx):\n    return xyz\n"
FADE = "def opacities(t, alpha, ctx):\n    return alpha * 0.5\n"


def plan_dict(**kw):
    d = {
        "description": "raise the vase then fade it",
        "duration": 3.0,
        "phases": [
            {"start": 0, "end": 2, "title": "rise", "centers": "move up 2 m"},
            {"start": 2, "end": 3, "title": "fade", "opacities": "1 -> 0"},
        ],
        "constraints": [{"kind": "floor"}, {"kind": "hidden_at_end"}],
    }
    d.update(kw)
    return d


def test_valid_plan_round_trips_json():
    p = parse_plan(plan_dict())
    again = Plan.model_validate_json(p.model_dump_json())
    assert again == p
    assert [c.kind for c in again.constraints] == ["floor", "hidden_at_end"]
    assert again.phase_at(2.0) == 1 and again.phase_at(0.5) == 0
    assert "lowest original z" in again.constraints[0].describe()


@pytest.mark.parametrize(
    "phases, duration, expected",
    [
        ([{"start": 0, "end": 1, "title": "a"}, {"start": 1.5, "end": 1.2, "title": "b"}], 3, "phase 2 (1.5-1.2 s) ends before it starts"),
        ([{"start": 0, "end": 2, "title": "a"}, {"start": 1.5, "end": 3, "title": "b"}], 3, "phase 2 (1.5-3 s) overlaps phase 1 (0-2 s); start it at 2 s"),
        ([{"start": 1, "end": 2, "title": "a"}, {"start": 0, "end": 0.5, "title": "b"}], 3, "list phases in time order"),
        ([{"start": 0, "end": 5, "title": "a"}], 3, "phase 1 (0-5 s) ends after the duration (3 s)"),
        ([{"start": 0, "end": 1, "title": "a"}], 90, "over the 60 s limit"),
        ([{"start": 0, "end": 1, "title": "a"}], 0, "duration must be > 0"),
    ],
)
def test_plan_timing_messages_say_what_to_fix(phases, duration, expected):
    with pytest.raises(InvalidArgument) as e:
        parse_plan(plan_dict(phases=phases, duration=duration))
    assert expected in str(e.value)


def test_bad_constraint_kind_and_field_are_named():
    with pytest.raises(InvalidArgument) as e:
        parse_plan(plan_dict(constraints=[{"kind": "gravity"}, {"kind": "floor", "tolerance": -1}]))
    msg = str(e.value)
    assert "constraints[0]: unknown constraint kind; use one of floor" in msg
    assert "constraints[1].tolerance" in msg


def test_format_validation_error_locations():
    with pytest.raises(ValidationError) as e:
        Plan.model_validate(plan_dict(phases=[{"start": 0, "end": "soon", "title": "a"}]))
    assert format_validation_error(e.value).startswith("phases[0].end:")


def new_animation() -> Animation:
    a = Animation(id="a1", scene_id="s1", selection_id="sel1", selection_count=100, description="spin", duration=3.0, seed=7)
    a.add_plan(parse_plan(plan_dict()))
    return a


def test_versions_parents_revert_and_functions():
    a = new_animation()
    v1 = a.add_version("h1", SPIN, "initial")
    v2 = a.add_version("h1", SPIN + "\n" + FADE, "feedback", feedback="fade too")
    assert (v1.number, v1.parent, v2.number, v2.parent) == (1, None, 2, 1)
    assert v1.functions == ["centers"] and v2.functions == ["centers", "opacities"]
    assert v2.plan_revision == 1
    v3 = a.revert("h1", 1)
    assert (v3.number, v3.parent, v3.origin, v3.code) == (3, 1, "revert", SPIN)
    assert a.hypotheses["h1"].current == 3
    with pytest.raises(NotFoundError, match="versions: 1, 2, 3"):
        a.revert("h1", 9)
    with pytest.raises(NotFoundError, match="hypotheses: h1"):
        a.hypothesis("h2")
    d = version_diff(v1.code, v2.code, "v1", "v2")
    assert d.startswith("--- v1\n+++ v2\n") and "+def opacities" in d
    assert version_diff(SPIN, SPIN) == ""


def test_scores_ranking_best_and_json_round_trip():
    a = new_animation()
    for name in ("h1", "h2", "h3"):
        a.add_version(name, SPIN, "initial")
    assert a.best() is None
    a.record_score("h1", 40, "meh")
    a.record_score("h2", 80, "good")
    a.record_score("h1", 90, "now better", by="user")
    assert [h.name for h in a.ranking()] == ["h1", "h2", "h3"]
    # A new version of h1 is unscored: h1 drops behind the scored h2.
    a.add_version("h1", FADE, "auto_refine")
    assert [h.name for h in a.ranking()] == ["h2", "h1", "h3"]
    assert a.best().name == "h2"
    with pytest.raises(InvalidArgument, match="0 to 100"):
        a.record_score("h2", 101)
    again = Animation.model_validate_json(a.model_dump_json())
    assert again == a and again.current_plan == a.current_plan


def test_bad_hypothesis_name_is_rejected():
    a = new_animation()
    with pytest.raises(InvalidArgument, match="1-32 characters"):
        a.add_version("bad name!", SPIN, "initial")
