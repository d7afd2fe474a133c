"""Issue 16: the same clip exported in-process and on a local Ray instance, and what that projects to.

    python benchmarks/bench_ray.py [--scene plant|500k] [--frames 24] [--size 256] [--workers 2]
                                   [--target-frames 2] [--skip-target]

1. The clip (a bend of the upper half with a colour change: per-Gaussian Jacobians, the export's full
   quality path, fixed camera) rendered in-process (``export.clip.render_frames``, the server's executor)
   and on a local Ray instance with ``--workers`` CPUs (``export.ray_frames.RayFrames``): Ray's start,
   the first clip (workers start, import torch, start their field executors, fetch the scene once), then
   the clip again warm; the frames are checked to be the same bits.
2. From the warm Ray run: the per-frame cost inside a task (1 CPU), and the scheduling overhead per task
   (worker time not spent inside tasks: submission, object transfer, PNG encode/decode, idle at the tail):
   ``(workers * wall - sum(task seconds)) / tasks``.
3. The 1080p / 300-frame / 3M case: ``--target-frames`` frames of the 3M scene (6 tiles of playbot_lod0,
   made by ../shared/tools/tile_ply.py under /tmp) rendered in-process at 1920x1080 give its per-frame
   cost; scaled by the in-task / in-process ratio of step 1, plus the measured overhead per task and the
   warm-up, it projects the export on 1, 4 and 16 workers of this machine's speed:
   ``T(W) = warm-up + ceil(tasks / W) * (chunk * c_task + overhead)``.
The machine is shared (2 cores, five engineers): the load average is printed beside the numbers, and the
ratios measured in the same run are the figures to trust.
"""

from __future__ import annotations

import pvfx_mcp  # noqa: F401  (first: its thread-pool settings must precede numpy and torch, as in the server)

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
SCENES = SHARED / "data" / "scenes"
TILED = Path(tempfile.gettempdir()) / "pvfx_bench_playbot_3m.ply"
TARGET = {"width": 1920, "height": 1080, "frames": 300, "gaussians": "3M"}
WORKERS = (1, 4, 16)

BEND = """
def centers(t, xyz, ctx):
    h = (xyz[:, 2] - ctx.bbox_min[2]) / ctx.extent[2]
    out = xyz.copy()
    out[:, 0] += 0.15 * np.sin(2.0 * np.pi * t / ctx.duration) * ctx.extent[2] * h * h
    return out

def colors(t, rgb, ctx):
    return lerp(rgb, [1.0, 0.5, 0.1], 0.5 * smoothstep(0.0, ctx.duration, t))
"""


def load_average() -> str:
    return "load %.1f %.1f %.1f" % os.getloadavg()


def scene_path(name: str) -> tuple[Path, str]:
    if name == "plant":
        return SCENES / "plant.ply", "-y"
    if name == "500k":
        return SCENES / "extra" / "playbot_lod0.ply", "-y"
    if name == "3m":
        if not TILED.exists():
            subprocess.run([sys.executable, str(SHARED / "tools" / "tile_ply.py"),
                            str(SCENES / "extra" / "playbot_lod0.ply"), str(TILED), "3", "2"],
                           check=True, capture_output=True)
        return TILED, "-y"
    raise SystemExit(f"unknown scene {name!r}")


def clip_for(scene, n_frames: int, width: int, height: int, duration: float = 4.0):
    from pvfx_mcp.export.clip import make_clip, one_track
    from pvfx_mcp.view import view_camera

    z = scene.cloud.means[:, 2]
    upper = z > np.median(z)
    lo, hi = scene.cloud.bbox()
    cams = [view_camera("front", lo, hi, width, height)] * n_frames
    times = [duration * i / max(1, n_frames - 1) for i in range(n_frames)]
    return make_clip([one_track(BEND, upper, duration)], times, duration, 7, cams)


def in_process(scene, clip, executor) -> tuple[float, list]:
    from pvfx_mcp.export.clip import render_frames

    t0 = time.perf_counter()
    frames = list(render_frames(scene, clip, range(clip.n_frames), executor))
    return time.perf_counter() - t0, frames


def on_ray(rf, scene, clip, executor) -> tuple[float, list, list]:
    chunks = []
    t0 = time.perf_counter()
    frames = list(rf.frames(scene, clip, executor, on_chunk=chunks.append))
    return time.perf_counter() - t0, frames, chunks


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="plant", choices=["plant", "500k"])
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--workers", type=int, default=2, help="CPUs of the local Ray instance")
    ap.add_argument("--chunk", type=int, default=4, help="frames per Ray task")
    ap.add_argument("--target-frames", type=int, default=2, help="frames of the 3M scene rendered at 1080p")
    ap.add_argument("--skip-target", action="store_true", help="no 3M render: project from the clip alone")
    args = ap.parse_args()

    from pvfx_mcp.executor import FieldExecutor
    from pvfx_mcp.export.ray_frames import RayFrames
    from pvfx_mcp.scene import load_scene_file

    path, up = scene_path(args.scene)
    scene = load_scene_file(path, up=up)
    clip = clip_for(scene, args.frames, args.size, args.size)
    executor = FieldExecutor()
    print(f"# bench_ray: {args.scene} ({scene.cloud.n:,} Gaussians), {args.frames} frames at {args.size}px, "
          f"{args.workers} Ray CPU(s), {args.chunk} frames per task; {load_average()}")

    t_in, ref = in_process(scene, clip, executor)  # also warms the server's executor and scene view
    t_in, ref = in_process(scene, clip, executor)
    print(f"in-process:        {t_in:7.2f} s  ({t_in / clip.n_frames:.3f} s/frame)")

    t0 = time.perf_counter()
    rf = RayFrames("local", num_cpus=args.workers, chunk_frames=args.chunk)
    rf.connect()
    t_start = time.perf_counter() - t0
    t_first, _, _ = on_ray(rf, scene, clip, executor)
    t_ray, got, chunks = on_ray(rf, scene, clip, executor)
    same = all(np.array_equal(a, b) for a, b in zip(ref, got)) and len(ref) == len(got)
    print(f"ray start:         {t_start:7.2f} s")
    print(f"ray first clip:    {t_first:7.2f} s  (workers start, import torch, start executors, fetch the scene)")
    print(f"ray warm clip:     {t_ray:7.2f} s  ({t_ray / clip.n_frames:.3f} s/frame of wall time); "
          f"ray / in-process = {t_ray / t_in:.2f}")
    print(f"bit-identical:     {same}")
    task_s = sum(c.seconds for c in chunks)
    c_task = task_s / clip.n_frames
    overhead = max(0.0, (args.workers * t_ray - task_s) / len(chunks))
    warmup = max(0.0, t_first - t_ray)
    print(f"per frame in task: {c_task:7.3f} s  (1 CPU; in-process {t_in / clip.n_frames:.3f} s with "
          f"{torch.get_num_threads()} torch threads)")
    print(f"overhead per task: {overhead:7.3f} s  ({len(chunks)} tasks of {args.chunk} frames; "
          f"{100 * overhead / (args.chunk * c_task + overhead):.0f}% of a task)")
    rf.shutdown()

    ratio = c_task / (t_in / clip.n_frames)
    if args.skip_target:
        scale = (3_000_000 / scene.cloud.n) * (TARGET["width"] * TARGET["height"] / args.size ** 2)
        c_target_in = t_in / clip.n_frames * scale
        how = f"scaled linearly from the clip (x{scale:.0f}: Gaussians and pixels; pessimistic)"
    else:
        big_path, big_up = scene_path("3m")
        t0 = time.perf_counter()
        big = load_scene_file(big_path, up=big_up)
        t_load = time.perf_counter() - t0
        big_clip = clip_for(big, args.target_frames + 1, TARGET["width"], TARGET["height"])
        from pvfx_mcp.export.clip import render_frames

        it = render_frames(big, big_clip, range(big_clip.n_frames), executor)
        t0 = time.perf_counter()
        next(it)  # the static pass and the first frame: the static pass is paid once per worker
        t_first_big = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in it:
            pass
        c_target_in = (time.perf_counter() - t0) / args.target_frames
        static_big = max(0.0, t_first_big - c_target_in)
        warmup += static_big * ratio
        how = (f"measured: {args.target_frames} frames of the {big.cloud.n:,}-Gaussian scene at 1080p in-process "
               f"(loaded in {t_load:.1f} s; its static pass {static_big:.1f} s, once per worker, in the warm-up)")
    c_target_task = c_target_in * ratio
    tasks = math.ceil(TARGET["frames"] / args.chunk)
    print(f"\n# projection: {TARGET['frames']} frames at {TARGET['width']}x{TARGET['height']}, {TARGET['gaussians']} "
          f"Gaussians; per frame in-process {c_target_in:.2f} s ({how}); in a 1-CPU task x{ratio:.2f} = "
          f"{c_target_task:.2f} s; overhead {overhead:.3f} s per task of {args.chunk} frames; warm-up {warmup:.1f} s")
    print(f"in-process (this machine): {TARGET['frames'] * c_target_in / 60:7.1f} min")
    for w in WORKERS:
        t = warmup + math.ceil(tasks / w) * (args.chunk * c_target_task + overhead)
        print(f"ray, {w:2d} worker(s):        {t / 60:7.1f} min")
    print(f"({load_average()}; a worker = one CPU of this machine's speed; not counted: moving the 3M scene "
          "(~0.7 GB) into each node's object store once)")
    executor.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
