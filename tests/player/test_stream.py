"""The frame stream on real animations: what the page receives decodes to the server's frames, in chunks
under 1 MB, within the size budget, at a level of detail for large captures."""

from __future__ import annotations

import numpy as np
import pytest

from pvfx_mcp.animation import iter_frames
from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.player import encoding as enc
from pvfx_mcp.player.lod import choose_detail
from pvfx_mcp.player.session import open_animation
from pvfx_mcp.player.stream import CHUNK_BYTES, FrameStream, decode_chunks
from pvfx_mcp.scene import GaussianCloud, load_scene_file, save_ply
from tests.conftest import SHARED
from tests.server.common import PHASES, SPIN

# Spin, recolour and fade at once: every channel of every moving Gaussian changes in every frame.
SPIN_RECOLOUR_FADE = SPIN + """
def colors(t, rgb, ctx):
    return lerp(rgb, [1.0, 0.3, 0.05], smoothstep(0.0, ctx.duration, t))

def opacities(t, alpha, ctx):
    return alpha * (1.0 - 0.5 * smoothstep(2.0, 4.0, t))
"""


def _animation(studio, label="vase", code=SPIN, duration=4.0, background=None):
    info, _ = studio.load_scene("tabletop", overview=False)
    sel, _ = studio.select(info["scene_id"], label=label, preview=False)
    anim = studio.propose_phases(info["scene_id"], "spin", duration=duration, phases=PHASES,
                                 selection_id=sel["selection_id"], background=background)["animation_id"]
    studio.set_field(anim, code)
    return anim


def test_decoded_frames_are_the_servers_frames(studio):
    anim_id = _animation(studio)
    ps = open_animation(studio, anim_id, fps=6)
    chunks = ps.stream.all_chunks(timeout=120)
    assert all(len(c) <= CHUNK_BYTES for c in chunks) and len(chunks) >= 2
    decoded = decode_chunks(chunks)
    m = ps.manifest
    assert len(decoded["frames"]) == m["frames"] == 25 and decoded["static"].n == m["static_count"]

    anim = studio.animation(anim_id)
    _, _, program = studio._program_for(anim, "A", None)
    scene, mask = studio._evaluation_inputs(anim, "local")
    frames = list(iter_frames(scene.cloud, mask, program, studio.executor, m["times"], anim.duration, anim.seed))
    grid = ps.stream.frame_grid
    for i in (0, 7, 24):
        got = enc.dequantise(decoded["frames"][i], grid)
        want = frames[i].subset(np.flatnonzero(mask))
        # centres within a step and a half of the frame grid (rounding + the one-step deadband)
        assert np.abs(got["means"] - want.means).max() <= 1.6 * grid.step
        # same ellipsoids: compare covariances, not quaternions (q and -q, axis order)
        def cov(q, s):
            from scipy.spatial.transform import Rotation
            r = Rotation.from_quat(np.asarray(q, np.float64), scalar_first=True).as_matrix()
            m_ = r * np.asarray(s, np.float64)[:, None, :]
            return m_ @ np.swapaxes(m_, 1, 2)
        c_got, c_want = cov(got["quats"], got["scales"]), cov(want.quats, want.scales)
        scale2 = np.max(want.scales, axis=1)[:, None, None] ** 2
        assert np.median(np.abs(c_got - c_want) / scale2) < 0.03
        assert np.abs(got["opacities"] - want.opacities).max() <= 2.5 / 255
        assert np.abs(got["rgb"] - want.base_rgb()).max() <= 2.5 / 255
    # the static scene is the unselected part, on the fine grid
    static = enc.dequantise(decoded["static"], ps.stream.grid)
    rest = scene.cloud.subset(np.flatnonzero(~mask))
    assert np.abs(static["means"] - rest.means).max() <= 0.6 * ps.stream.grid.step
    # the frames really move: the vase spins about its axis
    assert np.abs(frames[12].means[mask] - frames[0].means[mask]).max() > 0.05


def test_only_what_changes_is_sent(studio):
    # A rise moves the centres only: after the first frame the other channels are never sent again.
    # (Background completion off: the vase leaving its footprint would add a generated track that recolours.)
    rise = "def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out[:, 2] += 0.1 * t\n    return out\n"
    anim_id = _animation(studio, code=rise, background="off")
    chunks = open_animation(studio, anim_id, fps=6).stream.all_chunks(timeout=120)
    import zlib
    from pvfx_mcp.player.stream import unpack_chunk

    channels = [enc.HEADER.unpack_from(zlib.decompress(r), 0)[6] for c in chunks for r in unpack_chunk(c)
                if enc.HEADER.unpack_from(zlib.decompress(r), 0)[1] == enc.KIND_FRAME]
    assert channels[0] == enc.ALL_CHANNELS
    assert set(channels[1:]) <= {enc.POS, 0}  # positions only (or nothing once the motion is predicted)


def _cloud(n, rng):
    q = rng.normal(size=(n, 4)).astype(np.float32)
    return GaussianCloud(means=rng.uniform(-1, 1, (n, 3)).astype(np.float32), quats=q / np.linalg.norm(q, axis=1)[:, None],
                         scales=rng.uniform(0.001, 0.05, (n, 3)).astype(np.float32),
                         opacities=rng.uniform(0.05, 1, n).astype(np.float32),
                         sh=rng.normal(size=(n, 1, 3)).astype(np.float32))


def test_any_count_per_frame_and_segments(monkeypatch):
    # Tracks with generated Gaussians: the count changes from frame to frame; big frames split into segments.
    monkeypatch.setattr(enc, "SEGMENT", 1000)
    rng = np.random.default_rng(3)
    static = _cloud(2500, rng)
    frames = [_cloud(n, rng) for n in (10, 10, 2300, 2300, 2300, 0, 7)]
    grid = enc.Grid.around(np.full(3, -1.5), np.full(3, 1.5))
    stream = FrameStream(static, iter(frames), len(frames), grid, start=False, chunk_bytes=60_000)
    stream.run_here()
    chunks = stream.all_chunks(timeout=5)
    assert len(chunks) > 2 and max(map(len, chunks)) <= 60_000
    decoded = decode_chunks(chunks)
    assert [q.n for q in decoded["frames"]] == [10, 10, 2300, 2300, 2300, 0, 7]
    for q, cloud in zip(decoded["frames"], frames):
        want = enc.quantise(cloud.means, cloud.quats, cloud.scales, cloud.base_rgb(), cloud.opacities, grid)
        assert np.abs(q.pos.astype(np.int64) - want.pos).max(initial=0) <= enc.FRAME_DEADBAND[enc.POS]
        assert np.array_equal(q.rgb.astype(int) // 2, want.rgb.astype(int) // 2) or \
            np.abs(q.rgb.astype(int) - want.rgb).max(initial=0) <= 1
    assert decoded["static"].n == 2500


def test_a_failure_while_making_frames_reaches_the_reader():
    from pvfx_mcp.executor import FieldFailure, Outcome
    from pvfx_mcp.player.stream import StreamFailed

    rng = np.random.default_rng(1)

    def frames():
        yield _cloud(50, rng)
        raise FieldFailure(Outcome.ERROR, "ZeroDivisionError at t=0.5", line=3, function="centers", t=0.5)

    grid = enc.Grid.around(np.full(3, -1.5), np.full(3, 1.5))
    stream = FrameStream(_cloud(100, rng), frames(), 4, grid)
    first, last = stream.chunk(0, timeout=10)  # what was made before the failure is still served
    assert first and not last
    with pytest.raises(StreamFailed, match="making the frames failed: .*ZeroDivisionError at t=0.5"):
        stream.chunk(1, timeout=10)


def test_bad_requests_are_clear_errors(studio):
    info, _ = studio.load_scene("tabletop", overview=False)
    sel, _ = studio.select(info["scene_id"], label="ball", preview=False)
    anim = studio.propose_phases(info["scene_id"], "x", phases=PHASES, selection_id=sel["selection_id"])
    with pytest.raises(InvalidArgument, match="no field code"):
        open_animation(studio, anim["animation_id"])
    studio.set_field(anim["animation_id"], SPIN)
    with pytest.raises(InvalidArgument, match="fps"):
        open_animation(studio, anim["animation_id"], fps=90)
    from pvfx_mcp.errors import NotFoundError

    with pytest.raises(NotFoundError):
        open_animation(studio, "anim_missing")
    with pytest.raises(NotFoundError, match="no version 7"):
        open_animation(studio, anim["animation_id"], hypothesis="A", version=7)


@pytest.mark.shared_data
def test_size_budget_100k_scene_20k_selection_48_frames(studio, scenes_dir, tmp_path):
    """The issue's bar: a 100k-Gaussian scene with a 20k selection over 48 frames costs <= 8 MB in all,
    on a real capture (100k of plant.ply's Gaussians), with every channel changing in every frame."""
    plant = load_scene_file(scenes_dir / "plant.ply")
    keep = np.sort(np.random.default_rng(0).choice(plant.cloud.n, 100_000, replace=False))
    path = plant.cloud.subset(keep)
    save_ply(path, tmp_path / "plant100k.ply")
    info, _ = studio.load_scene(str(tmp_path / "plant100k.ply"), up="+z", overview=False)
    z = studio.scene(info["scene_id"]).cloud.means[:, 2]
    mask = np.zeros(len(z), bool)
    mask[np.argsort(z)[-20_000:]] = True  # the top of the plant
    sel = studio.add_selection(info["scene_id"], mask, "top 20k")
    duration = 47 / 12  # 48 frames at 12 fps
    anim = studio.propose_phases(info["scene_id"], "spin, glow, fade", duration=duration, phases=[
        {"start": 0, "end": duration, "title": "spin", "centers": "spin"}], selection_id=sel.id)["animation_id"]
    studio.set_field(anim, SPIN_RECOLOUR_FADE)
    ps = open_animation(studio, anim, fps=12)
    chunks = ps.stream.all_chunks(timeout=300)
    m = ps.manifest
    total = sum(map(len, chunks))
    print(f"\n100k scene / 20k selection / {m['frames']} frames: {total / 1e6:.2f} MB in {len(chunks)} chunks")
    assert m["frames"] == 48 and m["static_count"] == 80_000 and m["dynamic_count"] == 20_000
    assert total <= 8_000_000
    assert max(map(len, chunks)) <= CHUNK_BYTES
    assert len(decode_chunks(chunks)["frames"]) == 48


@pytest.mark.shared_data
def test_room_scale_capture_streams_at_a_level_of_detail(scenes_dir):
    scene = load_scene_file(scenes_dir / "extra" / "playbot_lod0.ply")
    mask = np.zeros(scene.cloud.n, bool)
    mask[: 60_000] = True
    d = choose_detail(scene.cloud, mask, 300_000)
    assert not d.full and len(d.static_index) + len(d.dynamic_index) == 300_000
    assert len(d.dynamic_index) == 36_000  # the moving part keeps its share
    # the most visible Gaussians are the ones kept
    from pvfx_mcp.player.lod import importance

    imp = importance(scene.cloud)
    static = np.flatnonzero(~mask)
    dropped = np.setdiff1d(static, d.static_index)
    assert imp[d.static_index].min() >= imp[dropped].max()
