"""One animation with all three track kinds drives every consumer, so none assumes one mask or a fixed
Gaussian count: a selection track (the ball rises), an emitter stand-in (a count of new Gaussians that
grows with t, above its source selection, the mug) and a generated stand-in (a fixed patch of new
Gaussians plus a colour change of the table Gaussians under the ball: a driven set of its own). The
stand-ins implement ``animation.timeline.TrackSource`` the way the particles and clean-edit kinds do.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from plyfile import PlyData

from pvfx_mcp.animation import timeline as timeline_mod
from pvfx_mcp.animation.timeline import TrackEnv, TrackFrame, local_times
from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.player import encoding as enc
from pvfx_mcp.player.session import open_animation
from pvfx_mcp.player.stream import decode_chunks
from pvfx_mcp.scene import GaussianCloud, read_scene
from tests.server.common import PHASES, RISE_AND_FADE

EMIT_MAX = 24
PATCH = 30


def _splats(means: np.ndarray, rgb, opacity: float, scale: float = 0.012, sh_k: int = 1) -> GaussianCloud:
    k = len(means)
    sh = np.zeros((k, sh_k, 3), np.float32)
    sh[:, 0] = (np.asarray(rgb, np.float32) - 0.5) / 0.28209479177387814
    return GaussianCloud(means=np.asarray(means, np.float32), quats=np.tile(np.float32([1, 0, 0, 0]), (k, 1)),
                         scales=np.full((k, 3), scale, np.float32), opacities=np.full(k, opacity, np.float32), sh=sh)


def emitted_count(local_t: float, length: float) -> int:
    return 1 + int(np.floor((EMIT_MAX - 1) * local_t / length + 1e-9))


class EmitterStandIn:
    """New Gaussians rising from its source selection's top, 1 at its start to EMIT_MAX at its end."""

    kind = "emitter"

    def __init__(self, env: TrackEnv):
        self.track_id, self.window = env.track.id, env.window
        self.driven = np.zeros(0, np.int64)
        src = env.cloud.means[env.source]
        self.top = np.array([*src[:, :2].mean(axis=0), src[:, 2].max()])

    def frames(self, times):
        out = []
        length = self.window[1] - self.window[0]
        for lt in local_times(times, self.window):
            k = emitted_count(lt, length)
            i = np.arange(k)
            means = self.top + np.stack([0.01 * np.cos(i), 0.01 * np.sin(i), 0.01 * i + 0.05 * lt], 1)
            out.append(TrackFrame(added=_splats(means, [1.0, 0.6, 0.1], 0.9)))
        return out


class GeneratedStandIn:
    """A fixed patch of PATCH new Gaussians (fading in) and the table Gaussians under the ball lightened."""

    kind = "generated"

    def __init__(self, env: TrackEnv):
        self.track_id, self.window, self.cloud = env.track.id, env.window, env.cloud
        table = env.source  # its selection: the support it works on
        xy = env.cloud.means[table, :2]
        near = np.linalg.norm(xy - np.asarray(env.track.params["under"]), axis=1) < 0.06
        self.driven = table[near]
        a = np.linspace(0, 2 * np.pi, PATCH, endpoint=False)
        self.patch = np.stack([0.1 * np.cos(a), -0.45 + 0.02 * np.sin(a), np.full(PATCH, 0.76)], 1)

    def frames(self, times):
        rest = self.cloud.subset(self.driven)
        out = []
        for lt in local_times(times, self.window):
            w = lt / (self.window[1] - self.window[0])
            moved = rest.copy()
            moved.sh[:, 0] += w * 0.8  # lighter as the object leaves
            out.append(TrackFrame(moved=moved, changed=frozenset({"sh"}),
                                  added=_splats(self.patch, [0.2, 0.9, 0.3], 0.2 + 0.7 * w)))
        return out


@pytest.fixture
def three_kinds(studio, monkeypatch):
    monkeypatch.setitem(timeline_mod._BUILDERS, "emitter", EmitterStandIn)
    monkeypatch.setitem(timeline_mod._BUILDERS, "generated", GeneratedStandIn)
    scene = studio.load_scene("tabletop", overview=False)[0]["scene_id"]
    sel = {name: studio.select(scene, label=name, name=name, preview=False)[0]["selection_id"]
           for name in ("ball", "mug", "table")}
    anim = studio.propose_phases(scene, "ball rises, sparks, a patch", phases=PHASES, selection_id="ball",
                                 track="ball", background="off")["animation_id"]  # exactly these three tracks
    studio.propose_phases(None, "", animation_id=anim, track="sparks", track_kind="emitter", selection_id="mug",
                          start=1.0)
    studio.put_track(anim, "fill", kind="generated", selection_id="table", params={"under": [0.2, 0.03]})
    studio.set_field(anim, RISE_AND_FADE, track="ball")
    return studio, scene, sel, anim


def expected_counts(n: int, times) -> list[int]:
    return [n + emitted_count(max(0.0, t - 1.0), 3.0) + PATCH for t in times]


def test_every_consumer_takes_all_three_kinds(three_kinds, tmp_path):
    studio, scene_id, sel, anim_id = three_kinds
    anim = studio.animation(anim_id)
    assert [(t.id, t.kind) for t in anim.tracks] == [("ball", "selection"), ("sparks", "emitter"),
                                                     ("fill", "generated")]
    assert anim.windows() == {"ball": (0.0, 4.0), "sparks": (1.0, 4.0), "fill": (0.0, 4.0)}
    scene = studio.scene(scene_id)
    n = scene.cloud.n
    ball = studio.resolve_selection(scene_id, "ball")
    ver = anim.hypothesis("A").current_version()
    tl = studio.timeline(anim, ver)
    fill = tl.sources[2]
    assert len(fill.driven) > 20 and not ball[fill.driven].any()

    # Contact sheet: cells drawn from layers, the count per frame reported.
    times = [0.0, 1.0, 2.5, 4.0]
    info, (image,) = studio.render_snapshots(anim_id, times=times, views=["front"], size=160)
    counts = expected_counts(n, times)
    assert info["gaussians_per_frame"] == {"min": counts[0], "max": counts[-1]}
    sheet_path = tmp_path / "three_kinds.jpg"
    sheet_path.write_bytes(image.data)
    # The sheet's cells are the full renders of the composed frames (the static pass is only a speed-up).
    from pvfx_mcp.view import snapshots as view_snapshots
    from pvfx_mcp.view.canvas import cloud_image, sh_transform

    frames = view_snapshots.timeline_frames(scene, [("A", tl)], times, ["front"], 160, lod=False)
    cam = frames.cameras["front"]
    whole = tl.frames(times)
    assert [f.n for f in whole] == counts
    for j, f in enumerate(whole):
        want = cloud_image(f, cam, sh_dir_transform=sh_transform(scene))
        got = frames.cells[("A", "front", j)]
        diff = np.abs(got.astype(int) - want.astype(int))
        assert diff.mean() < 0.5 and np.percentile(diff, 99.9) <= 8, (j, diff.mean(), diff.max())

    # Every writer: PLY / .spz / .splat frames with the count of their frame, MP4, bundle.
    jobs = {}
    for fmt in ("ply_frames", "spz_frames", "splat_frames", "mp4"):
        jobs[fmt] = studio.export(anim_id, format=fmt, fps=1, width=128, height=128)["job_id"]
    jobs["bundle"] = studio.export(anim_id, format="bundle")["job_id"]
    results = {}
    for fmt, job in jobs.items():
        for _ in range(1200):
            st = studio.job_status(job)
            if st["state"] in ("done", "failed"):
                break
            time.sleep(0.1)
        assert st["state"] == "done", (fmt, st)
        results[fmt] = st["result"]
    clip = [0.0, 1.0, 2.0, 3.0, 4.0]
    for fmt in ("ply_frames", "spz_frames", "splat_frames"):
        files = sorted(Path(results[fmt]["files"][0]).iterdir())
        assert len(files) == 5
        got = [read_scene(p).cloud.n for p in files]
        assert got == expected_counts(n, clip), fmt
    ply_last = PlyData.read(str(sorted(Path(results["ply_frames"]["files"][0]).iterdir())[-1]))["vertex"]
    assert len(ply_last["x"]) == expected_counts(n, [4.0])[0]
    assert Path(results["mp4"]["files"][0]).stat().st_size > 2_000

    imported = studio.import_bundle(results["bundle"]["files"][0])
    assert [(t["track"], t["kind"]) for t in imported["tracks"]] == [("ball", "selection"), ("sparks", "emitter"),
                                                                     ("fill", "generated")]
    assert imported["tracks"][1]["count"] == int(studio.resolve_selection(scene_id, "mug").sum())
    anim2 = studio.animation(imported["animation_id"])
    assert anim2.track("fill").params == {"under": [0.2, 0.03]}
    assert imported["tracks"][2]["count"] == int(studio.resolve_selection(scene_id, "table").sum())
    tl2 = studio.timeline(anim2, anim2.hypothesis("A").current_version())
    again = tl2.frames([2.5])[0]
    np.testing.assert_array_equal(again.means, whole[2].means)

    # The player's stream: the static part excludes every driven Gaussian, frames carry the rest.
    ps = open_animation(studio, anim_id, fps=2)
    decoded = decode_chunks(ps.stream.all_chunks(timeout=120))
    driven = len(tl.driven)
    assert ps.manifest["static_count"] == n - driven == decoded["static"].n
    assert [q.n for q in decoded["frames"]] == [c - n + driven for c in expected_counts(n, ps.manifest["times"])]
    grid = ps.stream.frame_grid
    last = enc.dequantise(decoded["frames"][-1], grid)
    want = whole[-1]
    dyn = np.concatenate([want.means[tl.driven], want.means[n:]])
    assert np.abs(last["means"] - dyn).max() <= 1.6 * grid.step


def test_overlap_between_kinds_is_refused(three_kinds):
    """A generated track's driven set may not take Gaussians a selection track drives."""
    studio, scene_id, sel, anim_id = three_kinds
    studio.put_track(anim_id, "fill", kind="generated", selection_id="ball")
    anim = studio.animation(anim_id)
    with pytest.raises(InvalidArgument, match=r"tracks 'ball' and 'fill' both drive \d+ Gaussians"):
        studio.timeline(anim, anim.hypothesis("A").current_version())
