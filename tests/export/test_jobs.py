import threading

import imageio.v3 as iio
import numpy as np
import pytest

from pvfx_mcp.errors import InvalidArgument, NotFoundError
from pvfx_mcp.export import JobRunner, export_video, orbit


@pytest.fixture
def runner():
    r = JobRunner(max_workers=1)
    yield r
    r.shutdown()


def test_real_orbit_export_as_a_job(runner, small_plant, tmp_path):
    from pvfx_mcp.renderer import render, to_uint8

    from pvfx_mcp.scene.frame import CanonicalFrame

    frame = CanonicalFrame.for_up("-y")
    cloud = frame.to_canonical(small_plant)
    cams = orbit((0, 0, 0), 1.8, 15.0, n_frames=6, width=64, height=64)

    def render_frame(i):
        c = cams[i]
        out = render(cloud.means, cloud.quats, cloud.scales, cloud.opacities, cloud.sh, c,
                     sh_dir_transform=frame.sh_dir_transform)
        return to_uint8(out.rgb)

    def job(ctx, path):
        return {"paths": [str(export_video(render_frame, len(cams), path, fps=6,
                                           progress=ctx.progress, should_cancel=ctx.cancelled))]}

    job_id = runner.submit("video", job, tmp_path / "orbit.mp4")
    assert runner.status(job_id)["state"] in ("queued", "running", "done")
    st = runner.wait(job_id, timeout=120)
    assert st["state"] == "done", st
    assert st["progress"] == 1.0 and st["done"] == 6 and st["total"] == 6 and st["error"] is None
    video = iio.imread(st["result"]["paths"][0])
    assert video.shape == (6, 64, 64, 3)
    # the plant is there (not a black clip) and the views differ as the camera turns
    assert video.mean() > 5 and np.abs(video[0].astype(int) - video[3]).mean() > 2
    assert [j["job_id"] for j in runner.list()] == [job_id]


def test_cancel_running_and_queued(runner, tmp_path):
    started = threading.Event()

    def slow(ctx):
        started.set()
        for i in range(1000):
            ctx.progress(i, 1000, "working")
            ctx.check()
            threading.Event().wait(0.01)
        return "finished"

    a = runner.submit("slow", slow)
    b = runner.submit("slow", slow)  # one worker: b waits in the queue
    assert started.wait(10)
    assert runner.status(b)["state"] == "queued"
    runner.cancel(b)
    runner.cancel(a)
    sa, sb = runner.wait(a, 10), runner.wait(b, 10)
    assert sa["state"] == "cancelled" and 0 < sa["progress"] < 1
    assert sb["state"] == "cancelled" and sb["done"] == 0


def test_errors_are_one_clean_line(runner):
    def bad_input(ctx):
        raise InvalidArgument("fps must be in (0, 60], got 500")

    def bug(ctx):
        return {}["missing"]

    s1 = runner.wait(runner.submit("video", bad_input), 10)
    s2 = runner.wait(runner.submit("video", bug), 10)
    assert s1["state"] == "failed" and s1["error"] == "fps must be in (0, 60], got 500"
    assert s2["state"] == "failed" and s2["error"] == "KeyError: 'missing'"
    assert "Traceback" not in s2["error"]
    with pytest.raises(NotFoundError):
        runner.status("job_nope")


def test_submit_is_thread_safe(runner):
    ids = []
    lock = threading.Lock()

    def submit_many():
        for _ in range(25):
            j = runner.submit("n", lambda ctx, k: k * 2, 21)
            with lock:
                ids.append(j)

    threads = [threading.Thread(target=submit_many) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(set(ids)) == 100
    assert all(runner.wait(j, 30)["result"] == 42 for j in ids)


def test_records_survive_a_restart(tmp_path, monkeypatch):
    """Every state change is saved; a runner made from the saved records knows every job, and one that was
    running when its process stopped says so, with the files it had finished."""
    from pvfx_mcp.export import jobs

    monkeypatch.setattr(jobs, "PERSIST_EVERY_S", 0.0)  # save every progress report (default: once a second)
    saved: dict[str, dict] = {}
    first = JobRunner(persist=lambda job_id, rec: saved.__setitem__(job_id, rec) if rec else saved.pop(job_id))
    started, hold = threading.Event(), threading.Event()

    def long_job(ctx):
        for i in range(3):
            (tmp_path / f"frame_{i}.ply").write_bytes(b"ply")
        ctx.progress(3, 10, "frame 3")
        started.set()
        hold.wait(30)
        return {"files": []}

    done = first.submit("quick", lambda ctx: {"files": ["a.mp4"]}, meta={"owner": "alice"})
    assert first.wait(done, 10)["state"] == "done"
    running = first.submit("long", long_job, meta={"owner": "bob"})
    assert started.wait(10)
    assert saved[done]["state"] == "done" and saved[running]["state"] == "running"  # what a SIGKILL leaves

    second = JobRunner(persist=lambda job_id, rec: saved.__setitem__(job_id, rec))
    frozen = {k: dict(v) for k, v in saved.items()}
    assert second.restore(list(frozen.values()),
                          list_written=lambda rec: sorted(str(p) for p in tmp_path.glob("frame_*"))) == [running]
    assert second.status(done)["result"] == {"files": ["a.mp4"]} and second.meta(done) == {"owner": "alice"}
    st = second.status(running)
    assert st["state"] == "interrupted" and st["done"] == 3 and st["total"] == 10
    assert st["result"] == {"files": [str(tmp_path / f"frame_{i}.ply") for i in range(3)], "complete": False}
    assert "3 finished file(s)" in st["message"]
    assert saved[running]["state"] == "interrupted"  # and that is saved too
    hold.set()
    first.shutdown()
    second.shutdown()
