"""FieldExecutor: evaluates field programs in worker processes (parent side).

Inputs go through memfd segments that the worker maps read-only (through an
O_RDONLY descriptor); results come back through an output segment and are
copied once into parent-private arrays (recycled from a ResultPool once the
caller has dropped them). Inputs are not copied again when the caller passes
the same read-only memory as last time (read-only all the way down: see
``_frozen``); arrays made writeable again and changed in between are the
caller's bug. Thread-safe: each call takes a worker from a small pool; a
killed or dead worker is replaced by a warm spare.

Deadline: ``timeout_s`` applies **per time sample** (the worker reports each
finished sample; the clock restarts then), so one call may take up to
``timeout_s * len(times)``. The first sample's budget also covers compiling
the source and module-level constants in the worker.
"""

from __future__ import annotations

import atexit
import mmap
import os
import queue
import signal
import threading
import time
from typing import Iterable, Sequence

import numpy as np

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.executor import contract as C
from pvfx_mcp.executor.outcomes import FieldFailure, FieldRefused, Outcome
from pvfx_mcp.executor.pool import SpareWorker, Worker, WorkerGone
from pvfx_mcp.executor.namespace import context_bounds
from pvfx_mcp.executor.program import FieldProgram
from pvfx_mcp.executor.result_pool import ResultPool

_OUTPUT_CHUNK_BYTES = 256 << 20
_RECYCLE_AFTER_JOBS = 1000
_WIDTH = {"centers": 3, "colors": 3, "opacities": 1}


class _Segment:
    """A memfd the parent maps read-write; workers map it (read-only for inputs)."""

    _next_gen = 0
    _gen_lock = threading.Lock()

    def __init__(self, name: str, nbytes: int):
        self.name = name
        self.nbytes = max(int(nbytes), mmap.PAGESIZE)
        self.fd = os.memfd_create(f"pvfx-{name}", os.MFD_CLOEXEC)
        os.ftruncate(self.fd, self.nbytes)
        self.map = mmap.mmap(self.fd, self.nbytes, flags=mmap.MAP_SHARED,
                             prot=mmap.PROT_READ | mmap.PROT_WRITE)
        with _Segment._gen_lock:
            _Segment._next_gen += 1
            self.gen = _Segment._next_gen

    def view(self, offset: int, shape) -> np.ndarray:
        count = int(np.prod(shape))
        return np.frombuffer(self.map, dtype=np.float32, count=count, offset=offset).reshape(shape)

    def read_only_fd(self) -> int:
        """A new O_RDONLY descriptor of the memfd, for the worker's input mapping: mapped from it,
        the pages cannot be made writable later (mprotect) even by code that escaped the sandbox, so
        inputs reused across calls cannot be tampered with between jobs. The caller closes it."""
        return os.open(f"/proc/self/fd/{self.fd}", os.O_RDONLY | os.O_CLOEXEC)

    def close(self) -> None:
        try:
            self.map.close()
        except BufferError:  # a view is still alive; the GC will unmap it
            pass
        os.close(self.fd)


def _frozen(a: np.ndarray) -> bool:
    """Read-only all the way down: no writeable array shares this memory (a read-only view of a
    writeable array is not frozen). Memory owned by something else than numpy counts only if bytes."""
    while isinstance(a, np.ndarray):
        if a.flags.writeable:
            return False
        a = a.base
    return a is None or isinstance(a, bytes)


def _as_f32(name: str, a, n_cols: int | None) -> np.ndarray:
    arr = np.asarray(a)
    if arr.dtype.kind not in "biuf":
        raise InvalidArgument(f"{name} must be a numeric array")
    if n_cols is None:
        arr = arr.reshape(-1)
    elif arr.ndim != 2 or arr.shape[1] != n_cols:
        raise InvalidArgument(f"{name} must have shape (N, {n_cols}); got {arr.shape}")
    return arr


class FieldExecutor:
    """Runs validated field programs in sandboxed worker processes.

    ``timeout_s`` is per time sample (see the module docstring);
    ``memory_limit_bytes`` is each worker's RLIMIT_AS; ``workers`` is the pool
    size (concurrent evaluate calls beyond it wait).
    """

    def __init__(self, timeout_s: float = C.DEFAULT_TIMEOUT_S,
                 memory_limit_bytes: int = C.DEFAULT_MEMORY_LIMIT_BYTES, workers: int = 1):
        self.timeout_s = float(timeout_s)
        self.memory_limit_bytes = int(memory_limit_bytes)
        self._spare = SpareWorker(self.memory_limit_bytes)
        self._idle: "queue.Queue[Worker | None]" = queue.Queue()
        self._size = max(1, int(workers))
        for _ in range(self._size):
            self._idle.put(None)  # started lazily
        self._seg_lock = threading.Lock()
        self._results = ResultPool(_OUTPUT_CHUNK_BYTES)
        self._closed = False
        self.last_killed_pid: int | None = None
        self.last_kill_time: float | None = None
        self._spare.refill()

    # ---- lifecycle -------------------------------------------------------
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        while True:
            try:
                w = self._idle.get_nowait()
            except queue.Empty:
                break
            if w is not None:
                w.close()
        self._spare.close()
        self._results.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    @property
    def landlock_abi(self) -> int:
        """The Landlock ABI workers applied (0: none, rlimits only). Starts a worker if needed."""
        w = self._acquire()
        try:
            return w.landlock_abi
        finally:
            self._release(w)

    def _acquire(self) -> Worker:
        if self._closed:
            raise InvalidArgument("the executor is closed")
        w = self._idle.get()
        if w is None or not w.alive() or w.jobs >= _RECYCLE_AFTER_JOBS:
            if w is not None:
                w.close()
            try:
                w = self._spare.take()
            except BaseException:
                self._idle.put(None)
                raise
        return w

    def _release(self, w: Worker | None) -> None:
        if self._closed and w is not None:
            w.close()
            w = None
        self._idle.put(w)

    # ---- evaluation ------------------------------------------------------
    def evaluate(self, program: FieldProgram, xyz, rgb, alpha, times: Sequence[float] | float,
                 duration: float, seed: int, functions: Iterable[str] | None = None,
                 ctx_xyz=None) -> list[dict]:
        """One dict per t with keys among centers (N,3), colors (N,3), opacities (N,), float32."""
        if not isinstance(program, FieldProgram):
            raise InvalidArgument("evaluate() needs a FieldProgram from compile_field()")
        times = [float(times)] if np.ndim(times) == 0 else [float(t) for t in times]
        if any(not np.isfinite(t) for t in times):
            raise InvalidArgument("times must be finite")
        if not (float(duration) > 0):
            raise InvalidArgument("duration must be > 0")
        wanted = program.functions if functions is None else frozenset(functions)
        unknown = wanted - set(_WIDTH)
        if unknown:
            raise InvalidArgument(f"unknown field function(s): {sorted(unknown)}")
        run = [f for f in ("centers", "colors", "opacities") if f in wanted and f in program.functions]
        if not times or not run:
            return [{} for _ in times]
        xyz = _as_f32("xyz", xyz, 3)
        n = xyz.shape[0]
        rgb = _as_f32("rgb", rgb, 3)
        alpha = _as_f32("alpha", alpha, None)
        ctx = xyz if ctx_xyz is None else _as_f32("ctx_xyz", ctx_xyz, 3)
        if rgb.shape[0] != n or alpha.shape[0] != n or ctx.shape[0] != n:
            raise InvalidArgument("xyz, rgb, alpha and ctx_xyz must have the same number of points")
        w = self._acquire()
        try:
            return self._evaluate_on(w, program, xyz, rgb, alpha, ctx, ctx_xyz is None, times, float(duration),
                                     int(seed), run)
        except _Replace as r:
            w = None
            raise r.failure from None
        finally:
            self._release(w)

    def _evaluate_on(self, w, program, xyz, rgb, alpha, ctx, ctx_is_xyz, times, duration, seed, run):
        n = xyz.shape[0]
        frame_floats = n * sum(_WIDTH[f] for f in run)
        per_chunk = max(1, _OUTPUT_CHUNK_BYTES // max(1, frame_floats * 4))
        # only the inputs the requested functions read, plus the rest centres ctx is built from
        in_layout = []
        if "centers" in run or ctx_is_xyz:
            in_layout.append(("xyz", xyz, 3))
        if "colors" in run:
            in_layout.append(("rgb", rgb, 3))
        if "opacities" in run:
            in_layout.append(("alpha", alpha, None))
        if not ctx_is_xyz:
            in_layout.append(("ctx_xyz", ctx, 3))
        in_floats = sum(a.size for _, a, _ in in_layout)
        with self._seg_lock:  # one set of segments per worker
            segs = w.__dict__.setdefault("pvfx_segments", {})
            seg_in = self._ensure(w, segs, "in", in_floats * 4)
            out_floats = frame_floats * min(per_chunk, len(times))
            seg_out = self._ensure(w, segs, "out", out_floats * 4)
        # the same read-only memory as last time on this worker: nothing to copy. The key is the memory
        # (address, layout), not the array object (alpha.reshape(-1) is a new view each call); the last
        # arrays stay referenced, so that memory cannot be freed and reused by other data meanwhile.
        key = tuple((k, a.__array_interface__["data"][0], a.shape, a.strides, a.dtype.str)
                    for k, a, _ in in_layout)
        last = w.__dict__.get("pvfx_last_inputs")
        reuse = (last is not None and last[0] == key and last[2] == seg_in.gen
                 and all(_frozen(a) for _, a, _ in in_layout))
        refs, off = {}, 0
        for k, a, cols in in_layout:
            shape = (n, cols) if cols else (n,)
            if not reuse:
                np.copyto(seg_in.view(off, shape), a.reshape(shape), casting="unsafe")
            refs[k] = {"seg": "in", "offset": off, "count": a.size, "shape": list(shape)}
            off += a.size * 4
        if ctx_is_xyz:
            refs["ctx_xyz"] = refs["xyz"]
        if reuse:
            bounds = last[1]
        else:
            rest = seg_in.view(refs["ctx_xyz"]["offset"], (n, 3))
            bounds = {k: [float(x) for x in v] for k, v in context_bounds(rest).items()}
            w.__dict__["pvfx_last_inputs"] = (key, bounds, seg_in.gen, [a for _, a, _ in in_layout])
        frames: list[dict] = []
        for start in range(0, len(times), per_chunk):
            chunk = times[start:start + per_chunk]
            outputs, off = [], 0
            for _t in chunk:
                o = {}
                for f in run:
                    shape = (n, 3) if _WIDTH[f] == 3 else (n,)
                    o[f] = {"seg": "out", "offset": off, "count": n * _WIDTH[f], "shape": list(shape)}
                    off += n * _WIDTH[f] * 4
                outputs.append(o)
            msg = {"type": "run", "source": program.source, "inputs": refs, "outputs": outputs,
                   "times": chunk, "bounds": bounds, "duration": duration, "seed": seed, "functions": run}
            self._run_chunk(w, msg, chunk)
            for o in outputs:  # copied once, into parent-private memory the caller owns from now on
                frame = {}
                for f, r in o.items():
                    shape = tuple(r["shape"])
                    frame[f] = dst = self._results.take(shape)
                    np.copyto(dst, seg_out.view(r["offset"], shape))
                frames.append(frame)
        w.jobs += 1
        return frames

    def _ensure(self, w: Worker, segs: dict, sid: str, nbytes: int) -> "_Segment":
        seg = segs.get(sid)
        if seg is None or seg.nbytes < nbytes:
            if seg is not None:
                seg.close()
            seg = _Segment(sid, max(nbytes, 2 * (seg.nbytes if seg else 0)) if seg else nbytes)
            segs[sid] = seg
        if w.segments_known.get(sid) != seg.gen:
            writable = sid == "out"
            fd = seg.fd if writable else seg.read_only_fd()
            try:
                spec = {"id": sid, "nbytes": seg.nbytes, "writable": writable}
                self._send(w, {"type": "segments", "specs": [spec]}, fds=[fd])
            finally:
                if fd != seg.fd:
                    os.close(fd)
            self._expect_ok(w)
            w.segments_known[sid] = seg.gen
        return seg

    def _expect_ok(self, w: Worker) -> None:
        try:
            msg, _ = w.recv(time.monotonic() + 10.0)
        except (TimeoutError, WorkerGone):
            self._kill(w)
            raise _Replace(FieldFailure(Outcome.ERROR, "the worker did not answer; try again")) from None
        if msg.get("type") != "ok":
            self._kill(w)
            raise _Replace(FieldFailure(Outcome.ERROR, "the worker answered out of turn; try again"))

    def _kill(self, w: Worker) -> None:
        w.kill()
        self.last_killed_pid = w.pid
        self.last_kill_time = time.monotonic()
        for seg in getattr(w, "pvfx_segments", {}).values():
            seg.close()

    def _send(self, w: Worker, msg: dict, fds=()) -> None:
        try:
            w.send(msg, fds)
        except WorkerGone:  # died between two calls: a fresh worker takes over next time
            self._kill(w)
            raise _Replace(FieldFailure(Outcome.ERROR, "the worker process stopped; try again")) from None

    def _run_chunk(self, w: Worker, msg: dict, chunk: list) -> None:
        self._send(w, msg)
        index = 0
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                reply, fds = w.recv(deadline)
            except TimeoutError:
                self._kill(w)
                raise _Replace(FieldFailure(
                    Outcome.TIMEOUT, f"the field ran longer than {self.timeout_s:g} s for one time sample and was "
                    "stopped; vectorise loops with numpy and avoid huge intermediate arrays",
                    t=chunk[index])) from None
            except WorkerGone:
                sig = w.exit_signal()
                self._kill(w)
                if sig == signal.SIGKILL:
                    raise _Replace(FieldFailure(Outcome.MEMORY, "the worker was killed (out of memory?); use "
                                                "fewer or smaller arrays", t=chunk[index])) from None
                raise _Replace(FieldFailure(Outcome.ERROR, "the worker process crashed"
                                            + (f" (signal {sig})" if sig else "")
                                            + "; simplify the numpy calls", t=chunk[index])) from None
            for fd in fds:
                os.close(fd)
            kind = reply.get("type")
            if kind == "progress":
                index = int(reply.get("index", index)) + 1
                deadline = time.monotonic() + self.timeout_s
                continue
            if kind == "done":
                return
            if kind == "failed":
                outcome = reply.get("outcome")
                message = str(reply.get("message", ""))[:2000]
                if outcome == "REFUSE":
                    raise FieldRefused(message, line=_int(reply.get("line")), col=_int(reply.get("col")),
                                       rule=str(reply.get("rule", "")))
                if outcome not in ("ERROR", "MEMORY", "REJECT"):
                    outcome = "ERROR"
                t = reply.get("t")
                raise FieldFailure(Outcome(outcome), message, line=_int(reply.get("line")),
                                   function=_str(reply.get("function")),
                                   t=float(t) if isinstance(t, (int, float)) else None)
            self._kill(w)
            raise _Replace(FieldFailure(Outcome.ERROR, "the worker answered out of turn; try again"))


class _Replace(Exception):
    """Internal: the worker was killed; carry the failure out and drop the worker."""

    def __init__(self, failure: FieldFailure):
        super().__init__(str(failure))
        self.failure = failure


def _int(v):
    return int(v) if isinstance(v, int) and not isinstance(v, bool) else None


def _str(v):
    return v[:100] if isinstance(v, str) else None


_DEFAULT: FieldExecutor | None = None
_DEFAULT_LOCK = threading.Lock()


def get_default_executor() -> FieldExecutor:
    """A process-wide executor (2 s per time sample, 3 GiB), closed at exit."""
    global _DEFAULT
    with _DEFAULT_LOCK:
        if _DEFAULT is None or _DEFAULT._closed:
            _DEFAULT = FieldExecutor()
        return _DEFAULT


@atexit.register
def _close_default() -> None:
    if _DEFAULT is not None:
        _DEFAULT.close()
