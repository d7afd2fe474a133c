"""FieldExecutor: evaluates field programs in a pool of sandboxed worker processes (parent side).

Pool: ``workers`` processes (default: sized to the machine, ``pool.default_pool_size``),
started lazily, plus one warm spare that replaces a killed or dead worker at once. Each
call names an owner (a session; ``evaluate(owner=...)`` or the enclosing ``scope``; else
the calling thread): ``scheduler.FairScheduler`` gives free workers to the owner that
used the least field time recently, and no owner holds more than half the pool, so a
session with a slow field never delays another session's calls behind it.

Slices: a call's times run in slices sized to about ``SLICE_TARGET_S`` of work (from the
program's measured cost per sample; one sample when unknown). Between slices a call
gives its worker back if a less-served owner is waiting, then queues again.

Priority: a field whose samples take long (``pool.YIELD_AFTER_S`` of CPU) runs below the
server, so it slows neither the server's renders nor other sessions' quick fields; a quick
field gets a worker at the server's priority.

Deadlines: ``timeout_s`` applies **per time sample** (the worker reports each finished
sample; the clock restarts then); the first sample's budget also covers compiling the
source and module-level constants in the worker. On top, a call's ``budget``
(``budget.FieldBudget``, usually from ``scope(owner, budget_s)``) bounds the field time of
a whole tool call: when it runs out, the call stops (SIGKILLing the worker mid-sample
if it must) and raises ``FieldBudgetExceeded`` with the frames it did evaluate. Time spent
waiting for a worker does not count; it is reported. Field time is the worker's CPU time
(``_SampleClock``): a sample starved of the CPU by other work is not held against the field,
and the wall clock stops it at ``_SampleClock.WALL_BACKSTOP`` times its limit.

Inputs go through memfd segments that the worker maps read-only (through an
O_RDONLY descriptor); results come back through an output segment and are
copied once into parent-private arrays (recycled from a ResultPool once the
caller has dropped them). Inputs are not copied again when the caller passes
the same read-only memory as last time on that worker (read-only all the way
down: see ``_frozen``); arrays made writeable again and changed in between are
the caller's bug. ``ctx_extra`` values (the registry's extra ctx fields) travel
the same way: scalars in the message, arrays in the input segment, read-only.
"""

from __future__ import annotations

import atexit
import logging
import math
import mmap
import os
import signal
import threading
import time
from collections import OrderedDict
from typing import Iterable, Mapping, Sequence

import numpy as np

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.executor import contract as C
from pvfx_mcp.executor.budget import FieldBudget, FieldBudgetExceeded, call_scope, current_scope
from pvfx_mcp.executor.messages import clean_message
from pvfx_mcp.executor.namespace import context_bounds
from pvfx_mcp.executor.outcomes import FieldFailure, FieldRefused, Outcome
from pvfx_mcp.executor.pool import SpareWorker, Worker, WorkerGone, default_pool_size, yield_after_s
from pvfx_mcp.executor.program import FieldProgram
from pvfx_mcp.executor.result_pool import ResultPool
from pvfx_mcp.executor.scheduler import FairScheduler

log = logging.getLogger("pvfx_mcp.executor")

_OUTPUT_BYTES_TOTAL = 256 << 20  # output segments over the whole pool (memory at 3M points)
_RESULT_POOL_BYTES = 256 << 20
_RECYCLE_AFTER_JOBS = 1000
SLICE_TARGET_S = 0.25
_WIDTH = {"centers": 3, "colors": 3, "opacities": 1,
          "particle_centers": 3, "particle_colors": 3, "particle_opacities": 1, "particle_sizes": 1}
_ORDER = tuple(_WIDTH)
_NP_DTYPES = {"float32": np.float32, "int32": np.int32}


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

    def view(self, offset: int, shape, dtype=np.float32) -> np.ndarray:
        count = int(np.prod(shape))
        return np.frombuffer(self.map, dtype=dtype, count=count, offset=offset).reshape(shape)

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


_BOUND_NAMES = ("bbox_min", "bbox_max", "center", "extent")


def _checked_bounds(bounds: Mapping) -> dict:
    """evaluate()'s ``ctx_bounds`` as the workers take them: the four names, three finite floats each."""
    if not isinstance(bounds, Mapping) or set(bounds) != set(_BOUND_NAMES):
        raise InvalidArgument(f"ctx_bounds must map exactly {', '.join(_BOUND_NAMES)} to 3 numbers each")
    out = {}
    for k in _BOUND_NAMES:
        v = np.asarray(bounds[k], np.float64)
        if v.shape != (3,) or not np.isfinite(v).all():
            raise InvalidArgument(f"ctx_bounds: {k} must be 3 finite numbers")
        out[k] = [float(x) for x in v.astype(np.float32)]
    return out


def check_ctx_extra(ctx_extra: Mapping | None, n: int) -> tuple[dict, dict]:
    """Checks ``ctx_extra`` against the registry: (scalars {name: float|int}, arrays {name: ndarray})."""
    scalars, arrays = {}, {}
    fields = C.ctx_extra_fields()
    for name, value in (ctx_extra or {}).items():
        f = fields.get(name)
        if f is None:
            raise InvalidArgument(f"ctx_extra: unknown ctx field {name!r}; registered extra fields: "
                                  f"{', '.join(fields) or 'none'} (contract.CTX_REGISTRY)")
        if f.kind == "float":
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(float(value)):
                raise InvalidArgument(f"ctx_extra: {name} must be a finite number")
            scalars[name] = float(value)
        elif f.kind == "int":
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise InvalidArgument(f"ctx_extra: {name} must be an integer")
            scalars[name] = int(value)
        else:
            arr = np.asarray(value)
            if arr.dtype.kind not in "biuf":
                raise InvalidArgument(f"ctx_extra: {name} must be a numeric array")
            want = tuple(n if d == "N" else d for d in f.shape)
            if len(want) != arr.ndim or any(w != "M" and w != s for w, s in zip(want, arr.shape)):
                shape_txt = "(" + ", ".join(str(d) for d in f.shape) + ("," if len(f.shape) == 1 else "") + ")"
                raise InvalidArgument(f"ctx_extra: {name} must have shape {shape_txt} (N = {n}); got {arr.shape}")
            if f.dtype == "float32" and arr.dtype.kind == "f" and not np.isfinite(arr).all():
                raise InvalidArgument(f"ctx_extra: {name} must be finite")
            arrays[name] = arr
    return scalars, arrays


class FieldExecutor:
    """Runs validated field programs in a pool of sandboxed worker processes.

    ``timeout_s`` is per time sample; ``memory_limit_bytes`` is each worker's RLIMIT_AS; ``workers``
    the pool size (None: sized to the machine). See the module docstring for owners, slices and budgets.
    """

    def __init__(self, timeout_s: float = C.DEFAULT_TIMEOUT_S,
                 memory_limit_bytes: int = C.DEFAULT_MEMORY_LIMIT_BYTES, workers: int | None = None):
        self.timeout_s = float(timeout_s)
        self.memory_limit_bytes = int(memory_limit_bytes)
        self.pool_size = default_pool_size() if workers is None else max(1, int(workers))
        self._scheduler = FairScheduler(self.pool_size)
        self._idle: list[Worker | None] = [None] * self.pool_size  # None: started lazily
        self._busy: dict[int, Worker] = {}
        self._idle_lock = threading.Lock()
        self._seg_lock = threading.Lock()
        self._results = ResultPool(_RESULT_POOL_BYTES)
        self._out_bytes = max(64 << 20, _OUTPUT_BYTES_TOTAL // self.pool_size)
        # (sha256, n, run) -> (wall, field) seconds per sample, smoothed
        self._estimates: "OrderedDict[tuple, tuple[float, float]]" = OrderedDict()
        self._est_lock = threading.Lock()
        self._protections: dict | None = None
        self._protections_ready = threading.Event()
        self._closed = False
        self.last_killed_pid: int | None = None
        self.last_kill_time: float | None = None
        self._spare = SpareWorker(self.memory_limit_bytes, on_ready=self._on_worker_ready)
        self._spare.refill()

    # ---- lifecycle -------------------------------------------------------
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        with self._idle_lock:
            idle, self._idle = self._idle, []
        for w in idle:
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

    # ---- protections -----------------------------------------------------
    def _on_worker_ready(self, w: Worker) -> None:
        if self._protections_ready.is_set():
            return
        self._protections = dict(w.protections)
        self._protections_ready.set()
        missing = [k for k, ok in self._protections.items() if not ok]
        if missing:
            log.warning("%s", C.protections_note(missing))
        else:
            log.info("field sandbox: Landlock ABI %d, rlimits and allocation caps all in place", w.landlock_abi)

    def protections(self) -> dict:
        """{protection: holds} as the workers probed it (contract.PROTECTIONS); starts a worker if needed."""
        if not self._protections_ready.wait(timeout=0.0):
            self.landlock_abi  # noqa: B018 - starts one and reports through _on_worker_ready
            self._protections_ready.wait(timeout=5.0)
        return dict(self._protections or {})

    def missing_protections(self) -> list[str]:
        return [k for k, ok in self.protections().items() if not ok]

    def protections_note(self) -> str:
        """'' where every protection holds, else the sentence results carry as their `protections` note."""
        return C.protections_note(self.missing_protections())

    @property
    def landlock_abi(self) -> int:
        """The Landlock ABI workers applied (0: none). Starts a worker if needed."""
        self._scheduler.acquire("pvfx:executor")
        w = None
        try:
            w = self._take_worker(None)
            return w.landlock_abi
        finally:
            self._give_back(w)
            self._scheduler.release("pvfx:executor", 0.0)

    # ---- scopes ----------------------------------------------------------
    def scope(self, owner: str, budget_s: float | None = C.DEFAULT_CALL_BUDGET_S, ctx_extra: Mapping | None = None):
        """A context manager: evaluate() calls inside (this thread/context) run as ``owner``, share one
        budget of ``budget_s`` seconds of field time (None: unlimited) and get the scalar extra ctx fields
        ``ctx_extra`` (e.g. the scene's ``unit_m``). Yields a ``budget.CallScope``."""
        return call_scope(owner, budget_s, dict(ctx_extra or {}))

    def scheduler_state(self) -> dict:
        return self._scheduler.snapshot()

    def busy_pids(self) -> list[int]:
        with self._idle_lock:
            return list(self._busy)

    # ---- workers ---------------------------------------------------------
    def _take_worker(self, key, lowered: bool | None = None) -> Worker:
        """An idle worker (one that holds these inputs when possible, else one already at the wanted
        priority), started if needed, at ``lowered`` priority (None: as it is). The caller holds a
        scheduler slot, so there is an entry; it gives it back with _give_back (None if this raised)."""
        if self._closed:
            raise InvalidArgument("the executor is closed")
        with self._idle_lock:
            live = [i for i, w in enumerate(self._idle) if w is not None]
            pick = next((i for i in live if key is not None
                         and self._idle[i].__dict__.get("pvfx_last_inputs", (None,))[0] == key), None)
            if pick is None and lowered is not None:
                pick = next((i for i in live if self._idle[i].lowered == lowered), None)
            if pick is None:
                pick = live[0] if live else (0 if self._idle else None)
            if pick is None:
                raise InvalidArgument("the executor is closed")
            w = self._idle.pop(pick)
        if w is not None and lowered is not None and w.lowered != lowered:
            if lowered:
                w.lower_priority()
            elif not w.restore_priority():  # an unprivileged process may not rise again: replace it
                threading.Thread(target=w.close, name="pvfx-retire-worker", daemon=True).start()
                w = None
        if w is None or not w.alive() or w.jobs >= _RECYCLE_AFTER_JOBS:
            if w is not None:
                w.close()
            try:  # (on failure the caller's _give_back(None) puts the slot's entry back)
                w = self._spare.take()
            except (WorkerGone, TimeoutError, OSError) as e:
                raise FieldFailure(Outcome.ERROR, "a field worker could not be started (the machine may be out of "
                                   "memory or processes); try again") from e
            if lowered:
                w.lower_priority()
        with self._idle_lock:
            self._busy[w.pid] = w
        return w

    def _give_back(self, w: Worker | None) -> None:
        with self._idle_lock:
            if w is not None:
                self._busy.pop(w.pid, None)
            if self._closed:
                if w is not None:
                    w.close()
                return
            self._idle.append(w)

    def _yields(self, job: "_Job") -> bool:
        """Whether the job's samples are known to take long enough to run below the server from the start
        (``pool.yield_after_s``); a sample of unknown cost starts at the server's priority."""
        after = yield_after_s()
        with self._est_lock:
            est = self._estimates.get(job.cost_key)
        return after is not None and est is not None and est[1] >= after

    # ---- evaluation ------------------------------------------------------
    def evaluate(self, program: FieldProgram, xyz, rgb, alpha, times: Sequence[float] | float,
                 duration: float, seed: int, functions: Iterable[str] | None = None,
                 ctx_xyz=None, ctx_extra: Mapping | None = None, owner: str | None = None,
                 budget: FieldBudget | None = None, ctx_bounds: Mapping | None = None) -> list[dict]:
        """One dict per t with keys among centers (N,3), colors (N,3), opacities (N,), float32, and for an
        emitter (``program.particles`` = K) particle_centers (K,3), particle_colors (K,3), particle_opacities
        (K,), particle_sizes (K,). ``functions`` picks some (None: all the program defines).

        ``ctx_extra``: values of the registry's extra ctx fields (contract.CTX_REGISTRY, e.g. unit_m).
        ``ctx_bounds``: the bounds ctx reports (bbox_min, bbox_max, center, extent), for inputs that are a
        sample of a larger rest pose (default: those of ``ctx_xyz``).
        ``owner``/``budget``: default to the enclosing ``scope``'s (else the calling thread, no budget).
        Raises FieldRefused / FieldFailure (FieldBudgetExceeded when the budget runs out)."""
        if not isinstance(program, FieldProgram):
            raise InvalidArgument("evaluate() needs a FieldProgram from compile_field()")
        times = [float(times)] if np.ndim(times) == 0 else [float(t) for t in times]
        if any(not np.isfinite(t) for t in times):
            raise InvalidArgument("times must be finite")
        if not (float(duration) > 0):
            raise InvalidArgument("duration must be > 0")
        # None: everything the program defines (an emitter's particle functions too: K rows, not N)
        wanted = program.functions | program.particle_functions if functions is None else frozenset(functions)
        unknown = wanted - set(_WIDTH)
        if unknown:
            raise InvalidArgument(f"unknown field function(s): {sorted(unknown)}")
        defined = program.functions | program.particle_functions
        run = [f for f in _ORDER if f in wanted and f in defined]
        if not times or not run:
            return [{} for _ in times]
        xyz = _as_f32("xyz", xyz, 3)
        n = xyz.shape[0]
        rgb = _as_f32("rgb", rgb, 3)
        alpha = _as_f32("alpha", alpha, None)
        ctx = xyz if ctx_xyz is None else _as_f32("ctx_xyz", ctx_xyz, 3)
        if rgb.shape[0] != n or alpha.shape[0] != n or ctx.shape[0] != n:
            raise InvalidArgument("xyz, rgb, alpha and ctx_xyz must have the same number of points")
        scope = current_scope()
        if scope is not None and scope.ctx_extra:
            ctx_extra = {**scope.ctx_extra, **(ctx_extra or {})}
        scalars, arrays = check_ctx_extra(ctx_extra, n)
        bounds = None if ctx_bounds is None else _checked_bounds(ctx_bounds)
        if owner is None:
            owner = scope.owner if scope is not None else f"thread:{threading.get_ident()}"
        if budget is None and scope is not None:
            budget = scope.budget
        budget = budget if budget is not None else FieldBudget(None)
        if budget.exhausted or budget.remaining() <= 0:
            budget.mark_exhausted()
            raise FieldBudgetExceeded(budget, [], times, [], t=times[0])
        job = _Job(program, xyz, rgb, alpha, ctx, ctx_xyz is None, times, float(duration), int(seed), run,
                   scalars, arrays, budget, bounds)
        frames: list[dict] = []
        while len(frames) < len(times):
            budget.waited(self._scheduler.acquire(owner))
            w, held_from = None, time.monotonic()
            try:
                w = self._take_worker(job.key, self._yields(job))
                refs, bounds = self._prepare_inputs(w, job)
                while len(frames) < len(times):
                    frames += self._run_slice(w, job, refs, bounds, len(frames))
                    if self._scheduler.should_yield(owner, time.monotonic() - held_from):
                        break  # a less-served session waits: give the worker back and queue again
                w.jobs += 1
            except _Replace as r:
                w = None
                failure = r.failure
                if isinstance(failure, FieldBudgetExceeded):
                    frames += failure.frames
                    failure = FieldBudgetExceeded(budget, times[:len(frames)], times[len(frames):], frames,
                                                  t=failure.t)
                raise failure from None
            except FieldBudgetExceeded as e:  # at a slice boundary: the worker stays
                frames += e.frames
                raise FieldBudgetExceeded(budget, times[:len(frames)], times[len(frames):], frames, t=e.t) from None
            finally:
                self._give_back(w)
                self._scheduler.release(owner, time.monotonic() - held_from)
        return frames

    def evaluate_particles(self, program: FieldProgram, xyz, rgb, times: Sequence[float] | float, duration: float,
                           seed: int, ctx_extra: Mapping | None = None, owner: str | None = None,
                           budget: FieldBudget | None = None) -> list[dict]:
        """An emitter's particle fields at ``times``: one dict per t with particle_centers (K, 3),
        particle_colors (K, 3), particle_opacities (K,) and, where defined, particle_sizes (K,), float32.
        ``xyz``/``rgb``: the source selection's rest centres and colours (ctx.xyz / ctx.rgb)."""
        if not isinstance(program, FieldProgram) or not program.is_emitter:
            raise InvalidArgument("evaluate_particles() needs an emitter program (one that declares PARTICLES = K)")
        xyz = np.asarray(xyz)
        alpha = np.ones(xyz.shape[0] if xyz.ndim == 2 else 0, np.float32)
        return self.evaluate(program, xyz, rgb, alpha, times, duration, seed,
                             functions=sorted(program.particle_functions), ctx_extra=ctx_extra, owner=owner,
                             budget=budget)

    def _prepare_inputs(self, w: Worker, job: "_Job"):
        """Copies the job's inputs into this worker's input segment (unless it holds them already)."""
        n = job.n
        in_floats = sum(a.size for _, a, _, _ in job.layout)
        with self._seg_lock:  # one set of segments per worker
            segs = w.__dict__.setdefault("pvfx_segments", {})
            seg_in = self._ensure(w, segs, "in", in_floats * 4)
        last = w.__dict__.get("pvfx_last_inputs")
        reuse = (last is not None and last[0] == job.key and last[2] == seg_in.gen
                 and all(_frozen(a) for _, a, _, _ in job.layout))
        refs, off = {}, 0
        for k, a, shape, dtype in job.layout:
            if not reuse:
                np.copyto(seg_in.view(off, shape, _NP_DTYPES[dtype]), a.reshape(shape), casting="unsafe")
            refs[k] = {"seg": "in", "offset": off, "count": a.size, "shape": list(shape), "dtype": dtype}
            off += a.size * 4
        if job.ctx_is_xyz:
            refs["ctx_xyz"] = refs["xyz"]
        if reuse:
            bounds = last[1]
        else:
            rest = seg_in.view(refs["ctx_xyz"]["offset"], (n, 3))
            bounds = {k: [float(x) for x in v] for k, v in context_bounds(rest).items()}
            w.__dict__["pvfx_last_inputs"] = (job.key, bounds, seg_in.gen, [a for _, a, _, _ in job.layout])
        return refs, bounds if job.bounds is None else job.bounds

    def _slice_size(self, job: "_Job", left: int, per_chunk: int) -> int:
        with self._est_lock:
            est = self._estimates.get(job.cost_key)
        size = 1 if est is None else max(1, int(SLICE_TARGET_S / max(est[0], 1e-6)))
        return max(1, min(size, per_chunk, left))

    def _run_slice(self, w: Worker, job: "_Job", refs: dict, bounds: dict, start: int) -> list[dict]:
        n = job.n
        frame_floats = sum(job.count(f) * _WIDTH[f] for f in job.run)
        per_chunk = max(1, self._out_bytes // max(1, frame_floats * 4))
        chunk = job.times[start:start + self._slice_size(job, len(job.times) - start, per_chunk)]
        if job.budget.remaining() <= 0:  # ran out at a slice boundary: stop here, the worker stays
            job.budget.mark_exhausted()
            raise FieldBudgetExceeded(job.budget, [], [], [], t=chunk[0])
        with self._seg_lock:
            segs = w.__dict__.setdefault("pvfx_segments", {})
            seg_out = self._ensure(w, segs, "out", frame_floats * 4 * len(chunk))
        outputs, off = [], 0
        for _t in chunk:
            o = {}
            for f in job.run:
                c = job.count(f)
                shape = (c, 3) if _WIDTH[f] == 3 else (c,)
                o[f] = {"seg": "out", "offset": off, "count": c * _WIDTH[f], "shape": list(shape)}
                off += c * _WIDTH[f] * 4
            outputs.append(o)
        extra = dict(job.scalars)
        extra.update({k: refs["x:" + k] for k in job.arrays})
        msg = {"type": "run", "source": job.program.source, "inputs": {k: v for k, v in refs.items()
                                                                     if not k.startswith("x:")},
               "outputs": outputs, "times": chunk, "bounds": bounds, "duration": job.duration, "seed": job.seed,
               "functions": job.run, "ctx_extra": extra}

        def copy_out(count: int) -> list[dict]:
            frames = []
            for o in outputs[:count]:  # copied once, into parent-private memory the caller owns from now on
                frame = {}
                for f, r in o.items():
                    shape = tuple(r["shape"])
                    frame[f] = dst = self._results.take(shape)
                    np.copyto(dst, seg_out.view(r["offset"], shape))
                frames.append(frame)
            return frames

        try:
            self._run_chunk(w, msg, chunk, job)
        except _BudgetHit as hit:
            done = copy_out(hit.done)
            if hit.kill:
                self._kill(w)
                raise _Replace(FieldBudgetExceeded(job.budget, [], [], done, t=chunk[hit.done])) from None
            raise FieldBudgetExceeded(job.budget, [], [], done, t=chunk[hit.done]) from None
        return copy_out(len(chunk))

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
            raise _Replace(FieldFailure(Outcome.ERROR, "the field worker did not answer; try again")) from None
        if msg.get("type") != "ok":
            self._kill(w)
            raise _Replace(FieldFailure(Outcome.ERROR, "the field worker answered out of turn; try again"))

    def _kill(self, w: Worker) -> None:
        w.kill()
        self.last_killed_pid = w.pid
        self.last_kill_time = time.monotonic()
        for seg in getattr(w, "pvfx_segments", {}).values():
            seg.close()
        with self._idle_lock:
            self._busy.pop(w.pid, None)

    def _send(self, w: Worker, msg: dict, fds=()) -> None:
        try:
            w.send(msg, fds)
        except WorkerGone:  # died between two calls: a fresh worker takes over next time
            self._kill(w)
            raise _Replace(FieldFailure(Outcome.ERROR, "the field worker process stopped; try again")) from None

    def _note_cost(self, job: "_Job", wall_s: float, field_s: float) -> None:
        key = job.cost_key
        with self._est_lock:
            old = self._estimates.get(key)
            self._estimates[key] = (wall_s, field_s) if old is None else (0.5 * old[0] + 0.5 * wall_s,
                                                                         0.5 * old[1] + 0.5 * field_s)
            self._estimates.move_to_end(key)
            while len(self._estimates) > 512:
                self._estimates.popitem(last=False)

    def _run_chunk(self, w: Worker, msg: dict, chunk: list, job: "_Job") -> None:
        budget = job.budget
        self._send(w, msg)
        index = 0
        clock = _SampleClock(w)
        while True:
            left = budget.remaining()
            by_budget = left < self.timeout_s
            limit = max(0.0, left) if by_budget else self.timeout_s
            try:
                reply, fds = clock.recv_within(limit)
            except TimeoutError:
                budget.charge(clock.used())
                if by_budget:
                    budget.mark_exhausted()
                    raise _BudgetHit(index, kill=True) from None
                # under its CPU limit: stopped by the wall-clock backstop (the worker made no progress)
                stalled = f" ({clock.wall():.0f} s on the wall clock)" if clock.used() < limit else ""
                self._kill(w)
                raise _Replace(FieldFailure(
                    Outcome.TIMEOUT, f"the field ran longer than {self.timeout_s:g} s for one time sample{stalled} "
                    "and was stopped; vectorise loops with numpy and avoid huge intermediate arrays",
                    t=chunk[index])) from None
            except WorkerGone:
                budget.charge(clock.used())
                sig = w.exit_signal()
                self._kill(w)
                if sig == signal.SIGKILL:
                    raise _Replace(FieldFailure(
                        Outcome.MEMORY, "the field worker was killed (signal 9: the system ran out of memory, or it "
                        "was stopped from outside) while evaluating; if this repeats use fewer or smaller arrays. "
                        "The next call starts a fresh worker", t=chunk[index])) from None
                raise _Replace(FieldFailure(Outcome.ERROR, "the field worker process crashed"
                                            + (f" (signal {sig})" if sig else "")
                                            + " while evaluating; simplify the numpy calls. The next call starts a "
                                            "fresh worker", t=chunk[index])) from None
            for fd in fds:
                os.close(fd)
            kind = reply.get("type")
            if kind in ("progress", "done"):
                used = clock.used(reported=reply.get("cpu_s"))
                budget.charge(used, samples=1)
                self._note_cost(job, clock.wall(), used)
                clock.restart()
                if kind == "done":
                    return
                index = int(reply.get("index", index)) + 1
                if budget.remaining() <= 0 and index < len(chunk):
                    budget.mark_exhausted()
                    raise _BudgetHit(index, kill=True)
                continue
            budget.charge(clock.used())
            if kind == "failed":
                outcome = reply.get("outcome")
                message = clean_message(reply.get("message", ""), limit=800)
                if outcome == "REFUSE":
                    raise FieldRefused(message, line=_int(reply.get("line")), col=_int(reply.get("col")),
                                       rule=str(reply.get("rule", ""))[:40])
                if outcome not in ("ERROR", "MEMORY", "REJECT"):
                    outcome = "ERROR"
                t = reply.get("t")
                raise FieldFailure(Outcome(outcome), message, line=_int(reply.get("line")),
                                   function=_str(reply.get("function")),
                                   t=float(t) if isinstance(t, (int, float)) else None)
            self._kill(w)
            raise _Replace(FieldFailure(Outcome.ERROR, "the field worker answered out of turn; try again"))


class _SampleClock:
    """Field time of the sample a worker is on: the CPU time the worker used since the sample began.

    CPU time, not wall time, so that a field is judged by its own cost and not by the machine's load:
    a worker starved by other sessions' renders keeps its full per-sample limit. A sample that has used
    ``pool.yield_after_s()`` of CPU yields the CPU (``Worker.lower_priority``; ``FieldExecutor._yields``
    then starts that program's later samples there).
    The wall clock still bounds a sample at ``WALL_BACKSTOP`` times the limit, for a worker that makes no
    progress without using the CPU (stopped, or paging); a worker that yielded and still progresses (at
    least ``MIN_SHARE`` of a core) is let run to ``YIELDED_BACKSTOP`` times. Where the system reports no
    CPU time, the wall clock is the measure.
    """

    WALL_BACKSTOP = C.WALL_BACKSTOP
    YIELDED_BACKSTOP = C.YIELDED_BACKSTOP
    MIN_SHARE = 1 / 64
    MIN_WAIT_S = 0.02

    def __init__(self, worker: Worker):
        self.worker = worker
        self.yield_after = yield_after_s()
        self.restart()

    def restart(self) -> None:
        self.t0 = time.monotonic()
        self.cpu0 = self.worker.cpu_seconds()

    def wall(self) -> float:
        return time.monotonic() - self.t0

    def used(self, reported=None) -> float:
        """Field time so far; ``reported`` is the worker's own figure for a finished sample (finer than the
        system's clock ticks; never taken below what the system measured, nor above the wall time)."""
        if self.cpu0 is None:
            return self.wall()
        cpu = self.worker.cpu_seconds()
        if cpu is None:
            return self.wall()
        measured = max(0.0, cpu - self.cpu0)
        if isinstance(reported, (int, float)) and math.isfinite(reported):
            return min(max(measured, float(reported)), max(measured, self.wall()))
        return measured

    def _backstop(self, limit: float) -> float:
        return max(self.WALL_BACKSTOP * limit, limit + 1.0)

    def _stalled(self, used: float, wall: float, limit: float) -> bool:
        if wall < self._backstop(limit):
            return False
        progressing = self.worker.lowered and used >= self.MIN_SHARE * wall
        return not progressing or wall >= self.YIELDED_BACKSTOP * limit

    def recv_within(self, limit: float):
        """The worker's next message; TimeoutError once the sample has used ``limit`` s of field time or
        stalled on the wall clock (``_stalled``)."""
        while True:
            used, wall = self.used(), self.wall()
            if used >= limit or self._stalled(used, wall, limit):
                raise TimeoutError
            lowering = self.yield_after is not None and self.cpu0 is not None and not self.worker.lowered
            if lowering and used >= self.yield_after:
                self.worker.lower_priority()
                lowering = False
            # a one-thread worker uses at most one CPU second per second: nothing can run out sooner
            wait = limit - used
            backstop = self._backstop(limit)
            wait = min(wait, backstop - wall if wall < backstop else 0.25)  # past it: check progress often
            if lowering:
                wait = min(wait, self.yield_after - used)
            try:
                return self.worker.recv(time.monotonic() + max(wait, self.MIN_WAIT_S))
            except TimeoutError:
                continue


class _Job:
    """One evaluate() call's inputs, laid out for the workers' input segments."""

    def __init__(self, program, xyz, rgb, alpha, ctx, ctx_is_xyz, times, duration, seed, run, scalars, arrays,
                 budget, bounds=None):
        self.program, self.times, self.duration, self.seed, self.run = program, times, duration, seed, run
        self.ctx_is_xyz, self.scalars, self.arrays, self.budget = ctx_is_xyz, scalars, arrays, budget
        self.bounds = bounds  # the ctx bounds given to evaluate(), else None (those of the ctx centres)
        self.n = n = xyz.shape[0]
        # only the inputs the requested functions read, plus the rest centres ctx is built from, plus ctx arrays
        layout = []
        if "centers" in run or ctx_is_xyz:
            layout.append(("xyz", xyz, (n, 3), "float32"))
        self.k = int(program.particles)
        if "colors" in run or any(f in C.PARTICLE_FUNCTIONS for f in run):  # particles read ctx.rgb
            layout.append(("rgb", rgb, (n, 3), "float32"))
        if "opacities" in run:
            layout.append(("alpha", alpha, (n,), "float32"))
        if not ctx_is_xyz:
            layout.append(("ctx_xyz", ctx, (n, 3), "float32"))
        fields = C.ctx_extra_fields()
        for name, arr in sorted(arrays.items()):
            layout.append(("x:" + name, arr, arr.shape, fields[name].dtype or "float32"))
        self.layout = layout
        # the same read-only memory as last time on a worker: nothing to copy. The key is the memory
        # (address, layout), not the array object (alpha.reshape(-1) is a new view each call); the worker
        # keeps the last arrays referenced, so that memory cannot be freed and reused by other data meanwhile.
        self.key = tuple((k, a.__array_interface__["data"][0], a.shape, a.strides, a.dtype.str)
                         for k, a, _, _ in layout)
        self.cost_key = (program.sha256, n, tuple(run))

    def count(self, function: str) -> int:
        """Rows of one function's result: K for the particle functions, N for the others."""
        return self.k if function in C.PARTICLE_FUNCTIONS else self.n


class _Replace(Exception):
    """Internal: the worker was killed; carry the failure out and drop the worker."""

    def __init__(self, failure: FieldFailure):
        super().__init__(str(failure))
        self.failure = failure


class _BudgetHit(Exception):
    """Internal: the budget ran out after ``done`` samples of the current chunk."""

    def __init__(self, done: int, kill: bool):
        super().__init__(done)
        self.done, self.kill = done, kill


def _int(v):
    return int(v) if isinstance(v, int) and not isinstance(v, bool) else None


def _str(v):
    return v[:100] if isinstance(v, str) else None


_DEFAULT: FieldExecutor | None = None
_DEFAULT_LOCK = threading.Lock()


def get_default_executor() -> FieldExecutor:
    """A process-wide executor (2 s per time sample, 3 GiB, pool sized to the machine), closed at exit."""
    global _DEFAULT
    with _DEFAULT_LOCK:
        if _DEFAULT is None or _DEFAULT._closed:
            _DEFAULT = FieldExecutor()
        return _DEFAULT


@atexit.register
def _close_default() -> None:
    if _DEFAULT is not None:
        _DEFAULT.close()
