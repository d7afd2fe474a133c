"""Export frames as Ray tasks on a local Ray instance: the same bits as in-process, retries, failures, cancel.

One Ray instance for the session (tests/conftest.py: local_ray) (2 CPUs; starting it and its workers costs seconds); small frames of the real
plant capture. Ray is in the test extra: where it is absent these tests skip, unless PVFX_REQUIRE_RAY=1 (CI).
"""

from __future__ import annotations

import dataclasses
import os
import signal
import threading
import time

import numpy as np
import pytest

from pvfx_mcp.executor import FieldExecutor
from pvfx_mcp.export.clip import make_clip, one_track, render_frames
from pvfx_mcp.view import orbit_framing, orbit_path, view_camera

from pvfx_mcp.export.ray_frames import RayTaskFailed
from tests.server.common import SPIN

# Per-Gaussian motion (a bend: no affine fit, full Jacobians and the tear test), seeded noise, colour and opacity.
BEND_SHAKE_GLOW = """\
def centers(t, xyz, ctx):
    rng = seeded_rng(ctx.seed * 1000 + int(t * 24))
    k = smoothstep(0.0, ctx.duration, t)
    out = xyz.copy()
    d = xyz[:, 0] - ctx.center[0]
    out[:, 2] = out[:, 2] + 2.0 * k * d * d + rng.normal(0.0, 0.002, size=ctx.n)
    return out

def colors(t, rgb, ctx):
    return lerp(rgb, [1.0, 0.4, 0.1], smoothstep(0.0, ctx.duration, t))

def opacities(t, alpha, ctx):
    return alpha * (1.0 - 0.5 * smoothstep(0.5 * ctx.duration, ctx.duration, t))
"""

FAILS_LATE = """\
def centers(t, xyz, ctx):
    bend = [0.0, 0.1][int(t * 2.5)]  # an IndexError from t = 0.8 on
    return xyz + bend
"""

# Enough work per frame that a task is still running when the test kills its worker.
SLOW = """\
def colors(t, rgb, ctx):
    s = rgb
    for i in range(60):
        s = np.sin(s + t)
    return np.clip(0.5 + 0.5 * s, 0.0, 1.0)
"""


@pytest.fixture(scope="module")
def plant(scenes_dir):
    from pvfx_mcp.scene import load_scene_file

    scene = load_scene_file(scenes_dir / "plant.ply", up="-y")
    return dataclasses.replace(scene, cloud=scene.cloud.subset(np.arange(0, scene.cloud.n, 3)))


@pytest.fixture(scope="module")
def upper(plant):
    z = plant.cloud.means[:, 2]
    return z > np.median(z)


@pytest.fixture(scope="module")
def executor():
    ex = FieldExecutor(workers=1)
    yield ex
    ex.close()


@pytest.fixture(scope="module")
def on_ray(local_ray):
    return local_ray


def _clip(plant, mask, source, n=6, size=72, camera="fixed"):
    lo, hi = plant.cloud.bbox()
    if camera == "fixed":
        cams = [view_camera("front", lo, hi, size, size)] * n
    else:
        centre, dist, el, az0 = orbit_framing(lo, hi, "front")
        cams = orbit_path(centre, dist, el, n, start_azimuth_deg=az0, width=size, height=size)
    return make_clip([one_track(source, mask, 1.0)], [i / (n - 1) for i in range(n)], 1.0, 7, cams)


@pytest.mark.shared_data
@pytest.mark.parametrize("camera,encoding", [("fixed", "png"), ("orbit", "rgb")])
def test_frames_on_ray_are_the_in_process_bits(on_ray, plant, upper, executor, camera, encoding):
    clip = _clip(plant, upper, BEND_SHAKE_GLOW, camera=camera)
    here = list(render_frames(plant, clip, range(clip.n_frames), executor))
    chunks = []
    there = list(on_ray.frames(plant, clip, executor, encoding=encoding, on_chunk=chunks.append))
    assert len(there) == len(here) == clip.n_frames
    for i, (a, b) in enumerate(zip(here, there)):
        assert a.dtype == b.dtype == np.uint8 and a.shape == b.shape == (72, 72, 3)
        assert np.array_equal(a, b), f"frame {i}: {int((a != b).any(axis=2).sum())} pixels differ"
    # it is an animation of the plant, not blank frames: the selection moves and turns orange
    assert here[0].std() > 20 and np.abs(here[-1].astype(int) - here[0]).mean() > 3
    assert sorted(i for c in chunks for i in c.indices) == list(range(clip.n_frames))
    assert all(c.device == "cpu" for c in chunks)




@pytest.fixture
def sparks_kind():
    """The test kind that adds Gaussians, installed here as on the Ray workers; removed afterwards."""
    from pvfx_mcp.animation import timeline
    from tests.export import track_kind_sparks

    before = timeline._BUILDERS.get(track_kind_sparks.KIND)
    track_kind_sparks.register()
    yield track_kind_sparks
    if before is None:
        timeline._BUILDERS.pop(track_kind_sparks.KIND, None)
    else:
        timeline._BUILDERS[track_kind_sparks.KIND] = before


@pytest.mark.shared_data
def test_several_tracks_and_varying_counts_on_ray_are_the_in_process_bits(on_ray, plant, upper, executor,
                                                                          sparks_kind, tmp_path):
    from dataclasses import replace

    from pvfx_mcp.animation.model import Track
    from pvfx_mcp.export.clip import TrackPart, timeline_of

    lower = ~upper & (plant.cloud.means[:, 0] > np.median(plant.cloud.means[:, 0]))
    bend = one_track(BEND_SHAKE_GLOW, upper, 1.0, track_id="top")
    bend = replace(bend, window=(0.0, 0.6))
    spin = replace(one_track(SPIN, lower, 1.0, track_id="pot"), window=(0.3, 1.0))
    sparks = TrackPart(Track(id="sparks", kind=sparks_kind.KIND), "", None, (0.2, 1.0))
    clip = _clip(plant, upper, BEND_SHAKE_GLOW, n=6, size=128, camera="orbit")
    clip = replace(clip, tracks=(bend, spin, sparks))
    tl = timeline_of(plant, clip.tracks, clip.seed, executor)
    counts = [f.n for f in tl.iter_frames(clip.times)]
    # the sparks start at 0.2 s (frames at 0 and 0.2 s hold their first state), then grow every frame
    assert counts == sorted(counts) and len(set(counts)) == clip.n_frames - 1
    assert counts[0] == plant.cloud.n + 40

    here = list(render_frames(plant, clip, range(clip.n_frames), executor))
    there = list(on_ray.frames(plant, clip, executor, encoding="png"))
    for i, (a, b) in enumerate(zip(here, there)):
        assert np.array_equal(a, b), f"frame {i}: {int((a != b).any(axis=2).sum())} pixels differ"
    # the sparks show (blue: nothing in the plant is), more of them as Gaussians are added
    blue = [int(((f[..., 2] > 170) & (f[..., 0] < 120) & (f[..., 2] > f[..., 1] + 40)).sum()) for f in here]
    assert blue[0] > 0 and blue[-1] > 2 * blue[0], blue
    from PIL import Image

    Image.fromarray(np.concatenate(there, axis=1)).save(tmp_path / "tracks_on_ray.png")


@pytest.mark.shared_data
def test_field_error_on_a_worker_is_one_clear_failure(on_ray, plant, upper, executor):
    clip = _clip(plant, upper, FAILS_LATE)
    with pytest.raises(RayTaskFailed) as err:
        list(on_ray.frames(plant, clip, executor))
    msg = str(err.value)
    assert "IndexError" in msg and "frames " in msg and "t=0.8" in msg.replace(" ", ""), msg


@pytest.mark.shared_data
def test_a_task_whose_worker_died_is_retried(on_ray, plant, upper, executor):
    psutil = pytest.importorskip("psutil")
    clip = _clip(plant, upper, SLOW, n=8)
    here = list(render_frames(plant, clip, range(clip.n_frames), executor))
    killed: list[int] = []
    first_chunk = threading.Event()

    def kill_a_busy_worker():
        first_chunk.wait(60)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not killed:
            for p in psutil.process_iter(["pid", "cmdline"]):
                if "ray::_chunk_task" in " ".join(p.info["cmdline"] or []):
                    os.kill(p.info["pid"], signal.SIGKILL)
                    killed.append(p.info["pid"])
                    break
            time.sleep(0.02)

    killer = threading.Thread(target=kill_a_busy_worker)
    killer.start()
    chunks = []
    try:
        there = list(on_ray.frames(plant, clip, executor, on_chunk=lambda c: (chunks.append(c), first_chunk.set())))
    finally:
        first_chunk.set()
        killer.join()
    assert killed, "no busy Ray worker was found to kill"
    assert all(np.array_equal(a, b) for a, b in zip(here, there)) and len(there) == clip.n_frames
    assert killed[0] not in [c.pid for c in chunks[-1:]]  # the last chunks ran on a live (new) worker


@pytest.mark.shared_data
def test_closing_the_frames_cancels_the_remaining_tasks(on_ray, plant, upper, executor):
    psutil = pytest.importorskip("psutil")
    clip = _clip(plant, upper, SLOW, n=16)
    chunks = []
    it = on_ray.frames(plant, clip, executor, on_chunk=chunks.append)
    next(it)
    it.close()  # what a cancelled export's writer does
    deadline = time.monotonic() + 20
    busy = ["?"]
    while time.monotonic() < deadline and busy:
        busy = [p.pid for p in psutil.process_iter(["cmdline"])
                if "ray::_chunk_task" in " ".join(p.info["cmdline"] or [])]
        time.sleep(0.1)
    assert not busy, f"tasks still running after cancel: {busy}"
    assert len(chunks) < 8  # far from every chunk ran


@pytest.mark.shared_data
def test_gpu_task_renders_the_cpu_image(plant, upper):
    import torch

    if not torch.cuda.is_available():
        pytest.skip("no CUDA device here: the GPU path (a task that finds CUDA renders on it) is checked on a GPU")
    from pvfx_mcp.export.ray_worker import render_chunk

    clip = _clip(plant, upper, BEND_SHAKE_GLOW, size=128)
    kw = dict(encoding="rgb", threads=1, timeout_s=2.0, memory_limit_bytes=3 << 30)
    cpu = render_chunk(plant, clip, range(clip.n_frames), device="cpu", **kw)
    gpu = render_chunk(plant, clip, range(clip.n_frames), device="cuda", **kw)
    assert gpu["device"] == "cuda" and cpu["device"] == "cpu"
    for a, b in zip(cpu["frames"], gpu["frames"]):
        diff = np.abs(a.astype(int) - b.astype(int))
        mse = float((diff.astype(float) ** 2).mean())
        psnr = 10 * np.log10(255.0 ** 2 / max(mse, 1e-12))
        assert psnr > 45 and diff.max() <= 8, (psnr, diff.max())


def test_nothing_imports_ray_unless_configured():
    import subprocess
    import sys

    code = ("import sys; import pvfx_mcp.server, pvfx_mcp.studio, pvfx_mcp.studio.exports, pvfx_mcp.export.ray_frames; "
            "from pvfx_mcp.commands import serve; from pvfx_mcp.export.ray_frames import from_environment; "
            "assert from_environment('') is None; print('ray' in sys.modules)")
    env = {k: v for k, v in os.environ.items() if k != "PVFX_RAY_ADDRESS"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_ray_configured_but_missing_or_unreachable_is_one_clear_error(monkeypatch):
    import sys

    from pvfx_mcp.export.ray_frames import RayFrames, RayUnavailable

    with pytest.raises(RayUnavailable, match="the Ray address is empty"):
        RayFrames("  ")
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "ray", None)  # as if the extra were not installed
        with pytest.raises(RayUnavailable, match=r"not installed: pip install 'pvfx\[ray\]'"):
            RayFrames("local").connect()
    pytest.importorskip("ray")
    t0 = time.monotonic()
    with pytest.raises(RayUnavailable, match="no Ray head answers at '127.0.0.1:1'"):
        RayFrames("127.0.0.1:1").connect()
    assert time.monotonic() - t0 < 30  # not ray.init's minutes of retrying
