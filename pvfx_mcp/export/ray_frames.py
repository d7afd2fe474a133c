"""A clip's frames rendered as Ray tasks (the optional ``pvfx[ray]`` extra).

``RayFrames(address)`` connects on first use: ``"local"`` starts a Ray instance
on this machine (CPUs pinned, no dashboard, logs in a temp folder), anything
else is a cluster address given to ``ray.init``. Nothing imports ray until then.

For one clip: the scene goes into the object store once (``ray.put``; each
worker fetches and prepares it once, ``export.ray_worker``), the clip (field
source, selection, times, cameras: a few kB) and a chunk of frame indices go
with each task, and tasks return PNG-encoded frames (lossless) or RGB arrays.
``frames()`` yields them in order as they arrive, with a bounded number of
tasks in flight; a task whose worker died is retried by Ray (``max_retries``);
closing the iterator (a cancelled or failed export) cancels what is left
(``ray.cancel``). Field code runs on the workers in pvfx's restricted executor.
Where the cluster has GPUs, each task asks for one (``num_gpus``) and renders
on CUDA.
"""

from __future__ import annotations

import logging
import os
import tempfile
import threading
import weakref
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from pvfx_mcp.errors import PvfxError

log = logging.getLogger(__name__)

LOCAL = "local"
ENV_ADDRESS = "PVFX_RAY_ADDRESS"
ENV_LOCAL_CPUS = "PVFX_RAY_CPUS"  # CPUs of a "local" instance (default: all this process may use)
CHUNK_FRAMES = 4  # frames per task: amortises a task's round trip and a field call over a few frames
IN_FLIGHT_PER_WORKER = 2  # tasks queued per worker slot: keeps workers busy, bounds frames held in memory
MAX_RETRIES = 3  # a task whose worker process died runs again (Ray's system-failure retries)


class RayUnavailable(PvfxError):
    """Ray is configured but cannot be used (not installed, cluster unreachable)."""


class RayTaskFailed(PvfxError):
    """A frame task failed for good (bad field code on the worker, or a worker that kept dying)."""


@dataclass
class ChunkStats:
    """What a finished task reported: for progress messages and the benchmark."""
    indices: tuple[int, ...]
    device: str
    pid: int
    seconds: float  # inside the task


def _check_reachable(address: str, timeout_s: float = 3.0) -> None:
    """A quick TCP connect to "host:port" / "ray://host:port" first: ray.init waits minutes on a wrong one."""
    import socket

    rest = address.split("://", 1)[-1]
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit():
        return  # "auto" and the like: ray.init finds the cluster itself
    host = host.strip("[]") or "127.0.0.1"
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise RayUnavailable(f"no Ray head answers at {address!r} ({exc.strerror or exc}); start one (ray start "
                             "--head) or fix --ray / PVFX_RAY_ADDRESS; unset it to export in-process") from None


def _local_cpus() -> int:
    env = os.environ.get(ENV_LOCAL_CPUS, "").strip()
    if env.isdigit() and int(env) > 0:
        return int(env)
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


class RayFrames:
    """Renders clips' frames on a Ray cluster (or a local instance). Thread-safe; one per Studio."""

    def __init__(self, address: str, num_cpus: int | None = None, chunk_frames: int = CHUNK_FRAMES,
                 max_retries: int = MAX_RETRIES, runtime_env: dict | None = None):
        """``runtime_env``: Ray's, for the workers (e.g. a ``worker_process_setup_hook`` that registers a
        track kind, ``pip`` for a cluster without pvfx installed)."""
        self.address = str(address).strip()
        if not self.address:
            raise RayUnavailable("the Ray address is empty: give 'local' or a cluster address such as "
                                 "'ray://head:10001' or 'head:6379'")
        self.num_cpus = num_cpus
        self.chunk_frames = max(1, int(chunk_frames))
        self.max_retries = int(max_retries)
        self.runtime_env = dict(runtime_env or {})
        self._lock = threading.Lock()
        self._ray = None
        self._task = None
        self._started_local = False
        self._temp_dir: str | None = None
        self._scene_refs: dict[int, tuple] = {}  # id(scene) -> (weakref to it, ObjectRef)

    # ---- connection ------------------------------------------------------------------------------------------
    def connect(self):
        """Import ray and join (or start) the instance; returns the ray module. Raises RayUnavailable."""
        with self._lock:
            if self._ray is not None:
                return self._ray
            try:
                import ray
            except ImportError:
                raise RayUnavailable("Ray is configured (--ray / PVFX_RAY_ADDRESS) but not installed: "
                                     "pip install 'pvfx[ray]'") from None
            if self.address != LOCAL:
                _check_reachable(self.address)
            try:
                # One Ray connection per process: one already made (by this process) is used as it is.
                if not ray.is_initialized():
                    if self.address == LOCAL:
                        self._temp_dir = tempfile.mkdtemp(prefix="pvfx-ray-")
                        ray.init(num_cpus=self.num_cpus or _local_cpus(), include_dashboard=False,
                                 _temp_dir=self._temp_dir, log_to_driver=False, configure_logging=False,
                                 namespace="pvfx", runtime_env=self.runtime_env or None)
                        self._started_local = True
                    else:
                        ray.init(address=self.address, log_to_driver=False, configure_logging=False,
                                 namespace="pvfx", runtime_env=self.runtime_env or None)
            except RayUnavailable:
                raise
            except Exception as exc:  # noqa: BLE001 - any connection failure is one clear error
                raise RayUnavailable(f"cannot use Ray at {self.address!r}: {type(exc).__name__}: {exc}; "
                                     "check the address (ray status on the head) or unset PVFX_RAY_ADDRESS "
                                     "to export in-process") from None
            self._task = ray.remote(_chunk_task)
            self._ray = ray
            return ray

    def resources(self) -> dict:
        """{"cpus": total CPUs, "gpus": total GPUs, "nodes": alive nodes} of the cluster."""
        ray = self.connect()
        total = ray.cluster_resources()
        nodes = sum(1 for n in ray.nodes() if n.get("Alive"))
        return {"cpus": int(total.get("CPU", 0)), "gpus": int(total.get("GPU", 0)), "nodes": nodes}

    def shutdown(self) -> None:
        with self._lock:
            if self._ray is not None and self._ray.is_initialized():
                self._ray.shutdown()
            self._ray, self._task, self._scene_refs = None, None, {}

    # ---- the scene in the object store -------------------------------------------------------------------
    def _scene_ref(self, scene):
        """One ``ray.put`` per scene object (kept while the scene lives): only what rendering needs, not the
        server's caches on it."""
        from pvfx_mcp.scene import GaussianCloud, Scene

        ray = self.connect()
        with self._lock:
            hit = self._scene_refs.get(id(scene))
            if hit is not None and hit[0]() is scene:
                return hit[1]
        c = scene.cloud
        payload = Scene(cloud=GaussianCloud(c.means, c.quats, c.scales, c.opacities, c.sh), frame=scene.frame,
                        source=scene.source, format=scene.format, name=scene.name)
        ref = ray.put(payload)
        with self._lock:
            self._scene_refs = {k: v for k, v in self._scene_refs.items() if v[0]() is not None}
            self._scene_refs[id(scene)] = (weakref.ref(scene), ref)
        return ref

    # ---- frames ------------------------------------------------------------------------------------------
    def frames(self, scene, clip, executor=None, encoding: str = "png",
               on_chunk: Callable[[ChunkStats], None] | None = None) -> Iterator[np.ndarray]:
        """The clip's frames, (H, W, 3) uint8 in order. ``executor``: the server's, whose limits (per-sample
        timeout, memory cap) the workers' executors take. Closing the iterator cancels the remaining tasks."""
        ray = self.connect()
        if encoding not in ("png", "rgb"):
            raise ValueError(f"encoding must be 'png' or 'rgb', got {encoding!r}")
        from pvfx_mcp.executor import contract as C

        timeout_s = float(getattr(executor, "timeout_s", C.DEFAULT_TIMEOUT_S))
        memory = int(getattr(executor, "memory_limit_bytes", C.DEFAULT_MEMORY_LIMIT_BYTES))
        res = self.resources()
        gpus = 1 if res["gpus"] > 0 else 0
        slots = max(1, res["gpus"] if gpus else res["cpus"])
        options = {"num_cpus": 1, "num_gpus": gpus, "max_retries": self.max_retries, "retry_exceptions": False}
        scene_box = [self._scene_ref(scene)]  # in a list: the worker fetches it (once) itself, by id
        chunks = [tuple(range(i, min(i + self.chunk_frames, clip.n_frames)))
                  for i in range(0, clip.n_frames, self.chunk_frames)]
        pending: dict = {}  # ObjectRef -> chunk number
        results: dict[int, dict] = {}
        next_submit = next_yield = 0
        try:
            while next_yield < len(chunks):
                while next_submit < len(chunks) and len(pending) < slots * IN_FLIGHT_PER_WORKER:
                    ref = self._task.options(**options).remote(scene_box, clip, chunks[next_submit], encoding,
                                                               timeout_s, memory)
                    pending[ref] = next_submit
                    next_submit += 1
                while next_yield not in results:
                    done, _ = ray.wait(list(pending), num_returns=1)
                    k = pending.pop(done[0])
                    results[k] = self._get(ray, done[0], chunks[k])
                    if on_chunk is not None:
                        r = results[k]
                        on_chunk(ChunkStats(chunks[k], r["device"], r["pid"], r["seconds"]))
                out = results.pop(next_yield)
                next_yield += 1
                for f in out["frames"]:
                    yield decode_frame(f)
        finally:
            for ref in pending:  # cancelled, failed or abandoned: stop what is still queued or running
                try:
                    ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001 - it may have finished meanwhile
                    pass

    def _get(self, ray, ref, chunk) -> dict:
        span = f"frames {chunk[0]}..{chunk[-1]}"
        try:
            out = ray.get(ref)
        except ray.exceptions.WorkerCrashedError as exc:
            raise RayTaskFailed(f"{span}: the Ray worker died {self.max_retries + 1} times "
                                f"(out of memory?): {exc}") from None
        except ray.exceptions.RayError as exc:
            raise RayTaskFailed(f"{span} failed on Ray: {type(exc).__name__}: {str(exc).splitlines()[0]}") from None
        if "error" in out:
            raise RayTaskFailed(f"{span}: {out['error']}")
        return out


def decode_frame(f) -> np.ndarray:
    from pvfx_mcp.export.ray_worker import decode_png

    return decode_png(f) if isinstance(f, (bytes, bytearray)) else np.asarray(f)


def _chunk_task(scene_box, clip, indices, encoding, timeout_s, memory_limit_bytes):
    """The Ray task (wrapped with ray.remote in ``RayFrames.connect``): runs in a Ray worker process."""
    import ray

    from pvfx_mcp.export.ray_worker import cached_scene, render_chunk

    ref = scene_box[0]
    scene = cached_scene(ref.hex(), lambda: ray.get(ref))
    return render_chunk(scene, clip, indices, encoding=encoding, threads=1, timeout_s=timeout_s,
                        memory_limit_bytes=memory_limit_bytes)


def from_environment(address: str | None = None) -> RayFrames | None:
    """``RayFrames`` for ``address`` (else $PVFX_RAY_ADDRESS), or None: exports stay in-process."""
    address = address if address is not None else os.environ.get(ENV_ADDRESS, "")
    address = address.strip()
    return RayFrames(address) if address else None
