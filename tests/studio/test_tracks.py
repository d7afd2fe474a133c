"""The timeline of tracks: one-track default, migration of old records, overlap refusal, timing, and
frame composition with a varying Gaussian count (a generated stand-in track that appends Gaussians)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from pvfx_mcp.animation import iter_frames
from pvfx_mcp.animation.timeline import Timeline, TrackEnv, TrackFrame
from pvfx_mcp.errors import InvalidArgument, NotFoundError
from pvfx_mcp.executor import FieldFailure, compile_field
from pvfx_mcp.scene.model import GaussianCloud
from tests.server.common import PHASES, RISE_AND_FADE, SPIN

FIXTURES = Path(__file__).parent / "fixtures"

# The mug tips about the x axis through its base, starting at its own t = 0.
TIP = """\
def centers(t, xyz, ctx):
    a = 1.2 * smoothstep(0.0, ctx.duration, t)
    p = xyz - ctx.center
    p[:, 2] += 0.5 * ctx.extent[2]
    out = xyz.copy()
    out[:, 1] = ctx.center[1] + np.cos(a) * p[:, 1] - np.sin(a) * p[:, 2]
    out[:, 2] = ctx.center[2] - 0.5 * ctx.extent[2] + np.sin(a) * p[:, 1] + np.cos(a) * p[:, 2]
    return out
"""


class GrowingRing:
    """A generated stand-in: k(t) = 1 + round(40 t / duration) new Gaussians on a ring (count varies)."""

    kind = "generated"

    def __init__(self, track_id: str, like: GaussianCloud, window):
        self.track_id, self.like, self.window = track_id, like, window
        self.driven = np.zeros(0, np.int64)

    def frames(self, times):
        out = []
        for t in times:
            k = 1 + int(round(40 * np.clip(t - self.window[0], 0, None) / (self.window[1] - self.window[0])))
            a = np.linspace(0, 2 * np.pi, k, endpoint=False)
            means = np.stack([0.3 * np.cos(a), 0.3 * np.sin(a), np.full(k, 0.9)], 1).astype(np.float32)
            sh = np.zeros((k, 1, 3), np.float32)
            sh[:, 0, 0] = 1.5  # red, degree 0 (the composition pads to the scene's SH layout)
            added = GaussianCloud(means=means, quats=np.tile(np.float32([1, 0, 0, 0]), (k, 1)),
                                  scales=np.full((k, 3), 0.01, np.float32), opacities=np.full(k, 0.9, np.float32),
                                  sh=sh)
            out.append(TrackFrame(added=added))
        return out


def _build_ring(env: TrackEnv):
    return GrowingRing(env.track.id, env.cloud, env.window)


@pytest.fixture
def two_tracks(studio):
    """Tabletop: the ball rises (main track, 0-4 s), the mug tips after the ball's track ends (2 s)."""
    scene = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    ball = studio.select(scene, label="ball", preview=False)[0]["selection_id"]
    mug = studio.select(scene, label="mug", preview=False)[0]["selection_id"]
    anim = studio.propose_phases(scene, "ball then mug", phases=PHASES, selection_id=ball, track="ball",
                                 duration=4.0, background="off")["animation_id"]  # exactly these two tracks
    studio.propose_phases(None, "", animation_id=anim, track="ball", track_duration=2.0)
    studio.propose_phases(None, "", animation_id=anim, track="mug", selection_id=mug, after="ball")
    studio.set_field(anim, RISE_AND_FADE, track="ball")
    studio.set_field(anim, TIP, track="mug")
    return scene, ball, mug, anim


def _restore_workspace(tmp_path) -> Path:
    root = tmp_path / "old_ws"
    shutil.copytree(FIXTURES / "workspace_v0", root)
    return root


def test_old_workspace_loads_as_one_track(make_studio, tmp_path):
    """A workspace written before tracks (stored by that code, tests/animation/fixtures/workspace_v0)."""
    studio = make_studio(_restore_workspace(tmp_path))
    (anim,) = [a for a, _ in studio.registry.animation_list()]
    assert [t.id for t in anim.tracks] == ["main"] and anim.tracks[0].kind == "selection"
    assert anim.selection_id == anim.tracks[0].selection_id and anim.selection_count == 4848
    mask = studio.resolve_selection(anim.scene_id, anim.selection_id)
    assert mask.sum() == 4848
    d = studio.describe_animation(anim.id)
    assert d["tracks"] == [{"track": "main", "kind": "selection", "selection_id": anim.selection_id,
                            "count": 4848, "window": [0.0, 4.0]}]
    # Its version still renders through the timeline, equal to the pre-tracks frame path.
    ver = anim.hypothesis("A").current_version()
    scene = studio.scene(anim.scene_id)
    tl = studio.timeline(anim, ver)
    got = tl.frames([1.0])[0]
    want = next(iter_frames(scene.cloud, mask, compile_field(ver.code), studio.executor, [1.0], anim.duration,
                            anim.seed))
    assert got.n == scene.cloud.n
    np.testing.assert_array_equal(got.means, want.means)
    np.testing.assert_array_equal(got.opacities, want.opacities)


def test_old_bundle_imports(studio, tmp_path):
    """A bundle exported before tracks (by that code) imports as a one-track animation."""
    shutil.copy(FIXTURES / "bundle_v0.pvfx.zip", tmp_path / "old.pvfx.zip")
    out = studio.import_bundle(str(tmp_path / "old.pvfx.zip"))
    assert [t["track"] for t in out["tracks"]] == ["main"] and out["tracks"][0]["count"] == 4848
    anim = studio.animation(out["animation_id"])
    assert studio.resolve_selection(anim.scene_id, anim.selection_id).sum() == 4848


def test_overlap_is_refused_with_the_count(studio):
    scene = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    ball = studio.select(scene, label="ball", preview=False)[0]["selection_id"]
    mug = studio.select(scene, label="mug", preview=False)[0]["selection_id"]
    ball_and_mug = studio.select(scene, op="union", base=ball, label="mug", preview=False)[0]["selection_id"]
    anim = studio.propose_phases(scene, "ball", phases=PHASES, selection_id=ball)["animation_id"]
    before = studio.animation(anim).model_dump()
    with pytest.raises(InvalidArgument, match=r"shares 4848 of its \d+ Gaussians with track 'main'.*[Ss]ubtract"):
        studio.propose_phases(None, "", animation_id=anim, track="mug", selection_id=ball_and_mug)
    assert studio.animation(anim).model_dump() == before  # nothing changed
    studio.propose_phases(None, "", animation_id=anim, track="mug", selection_id=mug)
    assert [t.id for t in studio.animation(anim).tracks] == ["main", "mug"]


def test_timing_errors_are_clear(studio):
    scene = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    ball = studio.select(scene, label="ball", preview=False)[0]["selection_id"]
    mug = studio.select(scene, label="mug", preview=False)[0]["selection_id"]
    anim = studio.propose_phases(scene, "ball", phases=PHASES, selection_id=ball)["animation_id"]
    with pytest.raises(InvalidArgument, match="not a track"):
        studio.propose_phases(None, "", animation_id=anim, track="mug", selection_id=mug, after="cup")
    with pytest.raises(InvalidArgument, match="at or after the clip's end"):  # main runs to the end
        studio.propose_phases(None, "", animation_id=anim, track="mug", selection_id=mug, after="main")
    with pytest.raises(NotFoundError, match=r"no track .cup. \(tracks: main\)"):
        studio.set_field(anim, SPIN, track="cup")
    assert len(studio.animation(anim).tracks) == 1


def test_set_field_per_track_keeps_the_other_tracks_code(studio, two_tracks):
    _, _, _, anim_id = two_tracks
    anim = studio.animation(anim_id)
    hyp = anim.hypothesis("A")
    v1, v2 = hyp.versions
    assert v1.code == RISE_AND_FADE and v1.track_code == {}
    assert v2.code == RISE_AND_FADE and v2.track_code == {"mug": TIP} and v2.parent == 1
    assert anim.windows() == {"ball": (0.0, 2.0), "mug": (2.0, 4.0)}
    diff = studio.compare_versions(anim_id, "A", 1, 2)["diff"]
    assert "+++ v2 track mug" in diff and "track ball" not in diff  # only the mug's code changed
    d = studio.diagnose(anim_id)
    assert set(d["tracks"]) == {"ball", "mug"}
    assert "track 'mug' (2-4 s on the shared clock" in d["tracks"]["mug"]["summary"]
    # each track's own motion: the ball rises, the mug's centre does not rise by the ball's amount
    assert d["tracks"]["ball"]["diagnostics"]["track"] == "ball"
    studio.revert(anim_id, "A", 1)
    v3 = studio.animation(anim_id).hypothesis("A").current_version()
    assert v3.code == RISE_AND_FADE and v3.track_code == {}  # the mug is back at rest


def test_composition_of_tracks_with_a_varying_count(studio, two_tracks, monkeypatch):
    """Selection tracks replace their own Gaussians (each equal to its own frames on its own clock), the
    generated stand-in appends a count that grows with t; the rest of the scene is untouched."""
    from pvfx_mcp.animation import timeline

    monkeypatch.setitem(timeline._BUILDERS, "generated", _build_ring)  # for this test only (the real kind stays)
    _, ball, mug, anim_id = two_tracks
    studio.put_track(anim_id, "ring", kind="generated")
    anim = studio.animation(anim_id)
    ver = anim.hypothesis("A").current_version()
    scene = studio.scene(anim.scene_id)
    n = scene.cloud.n
    ball_m = studio.resolve_selection(anim.scene_id, ball)
    mug_m = studio.resolve_selection(anim.scene_id, mug)
    times = [0.0, 1.0, 3.0, 4.0]
    tl = studio.timeline(anim, ver)
    frames = tl.frames(times)
    assert [f.n - n for f in frames] == [1, 11, 31, 41]  # the ring's count, appended after the scene
    ball_frames = list(iter_frames(scene.cloud, ball_m, compile_field(RISE_AND_FADE), studio.executor,
                                   [0.0, 1.0, 2.0, 2.0], 2.0, anim.seed))
    mug_frames = list(iter_frames(scene.cloud, mug_m, compile_field(TIP), studio.executor,
                                  [0.0, 0.0, 1.0, 2.0], 2.0, anim.seed))
    still = ~(ball_m | mug_m)
    for f, fb, fm in zip(frames, ball_frames, mug_frames):
        np.testing.assert_array_equal(f.means[:n][ball_m], fb.means[ball_m])
        np.testing.assert_array_equal(f.opacities[:n][ball_m], fb.opacities[ball_m])
        np.testing.assert_array_equal(f.means[:n][mug_m], fm.means[mug_m])
        np.testing.assert_allclose(f.quats[:n][mug_m], fm.quats[mug_m], atol=1e-6)
        np.testing.assert_array_equal(f.means[:n][still], scene.cloud.means[still])
        assert f.sh.shape[1:] == scene.cloud.sh.shape[1:]
        assert np.allclose(f.means[n:, 2], 0.9)
    # the mug waits in its t = 0 pose (rest, to rounding) until the ball's track ends, then tips
    np.testing.assert_allclose(frames[1].means[:n][mug_m], scene.cloud.means[mug_m], atol=1e-6)
    assert np.abs(frames[3].means[:n][mug_m] - scene.cloud.means[mug_m]).max() > 0.01
    # the dynamic part: driven Gaussians (sorted scene order) then the added ones
    dyn = list(tl.iter_frames(times, dynamic_only=True))
    assert np.array_equal(tl.driven, np.flatnonzero(ball_m | mug_m))
    for f, d in zip(frames, dyn):
        assert d.n == tl.driven.size + (f.n - n)
        np.testing.assert_array_equal(d.means[:tl.driven.size], f.means[tl.driven])
        np.testing.assert_array_equal(d.means[tl.driven.size:], f.means[n:])
    assert np.array_equal(tl.static_mask, still)


def test_timeline_refuses_sources_driving_the_same_gaussians(studio, two_tracks):
    _, _, _, anim_id = two_tracks
    anim = studio.animation(anim_id)
    tl = studio.timeline(anim, anim.hypothesis("A").current_version())
    a, b = tl.sources
    b.driven = np.concatenate([b.driven, a.driven[:3]])
    with pytest.raises(InvalidArgument, match="both drive 3 Gaussians"):
        Timeline(tl.cloud, [a, b])


def test_the_dynamic_part_matches_the_whole_frame_in_either_track_order(studio, two_tracks):
    """The moving part of a frame (driven Gaussians in id order) holds what the whole frame holds there,
    whatever order the tracks come in and whether their ids interleave."""
    _, _, _, anim_id = two_tracks
    tl = studio.timeline(studio.animation(anim_id), studio.animation(anim_id).hypothesis("A").current_version())
    for sources in (tl.sources, tl.sources[::-1]):
        t = Timeline(tl.cloud, sources)
        assert (np.diff(t.driven) > 0).all() and len(t.driven) == sum(len(s.driven) for s in sources)
        frames = [fs[0] for fs in t.track_frames([3.0])]
        whole, part = t.compose(frames), t.dynamic(frames)
        assert np.array_equal(part.means, whole.means[t.driven])
        assert np.array_equal(part.opacities, whole.opacities[t.driven])
        assert not np.array_equal(part.means, tl.cloud.means[t.driven])  # both tracks have moved by t=3


def test_phases_given_with_a_new_track_replace_the_plan_and_say_what_went(studio):
    """A user test gave an emitter track its own phases: the card's phases and constraints left the plan without
    a word. The plan is the whole timeline's, so it is replaced, and the result names what it no longer has."""
    scene = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    ball = studio.select(scene, label="ball", preview=False)[0]["selection_id"]
    anim = studio.propose_phases(scene, "the ball rises", phases=PHASES, selection_id=ball,
                                 constraints=[{"kind": "visible_at_end"}])["animation_id"]
    out = studio.propose_phases(None, "sparks around the ball", animation_id=anim, track="glow",
                                track_kind="emitter", selection_id=ball,
                                phases=[{"start": 0.0, "end": 3.0, "title": "sparks"}])
    assert out["plan_revision"] == 2 and [p["title"] for p in out["plan"]["phases"]] == ["sparks"]
    assert "phases 'rise', 'fade'" in out["plan_change"] and "constraint visible_at_end" in out["plan_change"]
    assert "revision 1" in out["plan_change"]
    assert len(studio.animation(anim).plans) == 2  # the earlier revision is kept
    again = studio.propose_phases(None, "the ball rises, with sparks", animation_id=anim,
                                  phases=PHASES, constraints=[{"kind": "visible_at_end"}])
    assert "plan_change" in again and "'sparks'" in again["plan_change"]  # and so on: every drop is named
    same = studio.propose_phases(None, "the ball rises, with sparks", animation_id=anim,
                                 phases=PHASES, constraints=[{"kind": "visible_at_end"}])
    assert "plan_change" not in same


def test_a_kind_not_installed_is_refused_and_changes_nothing(studio, monkeypatch):
    from pvfx_mcp.animation import timeline as timeline_mod

    for kind in ("emitter", "generated"):
        monkeypatch.delitem(timeline_mod._BUILDERS, kind, raising=False)
    missing = [k for k in ("emitter", "generated") if not timeline_mod.kind_available(k)]
    if not missing:
        pytest.skip("every track kind is installed here")
    scene = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    ball = studio.select(scene, label="ball", preview=False)[0]["selection_id"]
    anim = studio.propose_phases(scene, "ball", phases=PHASES, selection_id=ball)["animation_id"]
    with pytest.raises(InvalidArgument, match=f"{missing[0]} tracks are not available"):
        studio.put_track(anim, "extra", kind=missing[0])
    assert len(studio.animation(anim).tracks) == 1


def test_reads_are_checked(studio, two_tracks):
    """A track reads existing tracks, without cycles; field code reading tracks it did not name is told how."""
    _, _, _, anim_id = two_tracks
    with pytest.raises(InvalidArgument, match="reads 'cup', which is not a track"):
        studio.put_track(anim_id, "mug", reads=["cup"])
    studio.put_track(anim_id, "mug", reads=["ball"])
    with pytest.raises(InvalidArgument, match="read each other in a cycle"):
        studio.put_track(anim_id, "ball", reads=["mug"])
    assert studio.animation(anim_id).track("ball").reads == []
    reader = "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 2] += 0.0 * track_at(ctx, 0, t)[2]\n" \
             "    return out\n"
    with pytest.raises(FieldFailure, match="name the tracks this one reads first"):
        studio.set_field(anim_id, reader, track="ball")  # the ball reads nothing
    out = studio.set_field(anim_id, reader, track="mug")
    assert out["track"] == "mug" and out["window"] == [2.0, 4.0]
