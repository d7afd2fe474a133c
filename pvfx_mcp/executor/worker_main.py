"""Entry module of the field worker process (never imports the server).

Started by ``pool.py`` as ``python -m pvfx_mcp.executor.worker_main FD AS_BYTES OPTIONS_JSON``.
Order matters: thread-count variables before numpy, imports and a warm-up
before the limits, then (as root) a drop to an unprivileged user, rlimits, the
numpy allocation caps and Landlock, then a probe of what actually holds (sent
to the parent in the ``ready`` message), then the job loop.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
             "VECLIB_MAXIMUM_THREADS", "BLIS_NUM_THREADS"):
    os.environ[_var] = "1"

import json  # noqa: E402
import mmap  # noqa: E402
import resource  # noqa: E402
import socket  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from pvfx_mcp.executor import alloc_guard, ipc, landlock  # noqa: E402
from pvfx_mcp.executor import contract as C  # noqa: E402
from pvfx_mcp.executor.namespace import unsafe_ctx_names  # noqa: E402
from pvfx_mcp.executor.outcomes import FieldRefused, Outcome  # noqa: E402
from pvfx_mcp.executor.program import compile_field  # noqa: E402
from pvfx_mcp.executor.runtime import FieldRunError, memory_message, evaluate_frame  # noqa: E402

_WARMUP = b"""
def centers(t, xyz, ctx):
    d = xyz - ctx.center
    r = np.linalg.norm(d, axis=1)
    w = np.stack([np.sin(r), np.arctan2(r, r + 1.0), np.round(r)], axis=1)
    k = smoothstep(0.0, 1.0, t) + ease_in_out(t) + clamp01(t)
    z = ctx.rng.normal(0.0, 1.0, size=(ctx.n, 3)) + seeded_rng(3).uniform(0.0, 1.0, size=3)
    return xyz + 0.0 * (w + z + k) + np.concatenate([d[:1], d[1:]], axis=0) * 0.0
"""
_NOBODY = 65534
_DTYPES = {"float32": np.float32, "int32": np.int32}


def _warm_up():
    prog = compile_field(_WARMUP)
    xyz = np.random.default_rng(0).random((8, 3), dtype=np.float32)
    xyz.setflags(write=False)
    inputs = {"xyz": xyz, "rgb": xyz, "alpha": xyz[:, 0], "ctx_xyz": xyz}
    evaluate_frame(prog, inputs, 0.5, 4.0, 7, ["centers"])
    for bad in (lambda: np.zeros(3).reshape(2, 2), lambda: 10 ** 400 * 1.0):
        try:
            bad()
        except (ValueError, OverflowError) as e:  # pull in the error formatting paths
            str(e)


def _limit(kind, value) -> bool:
    try:
        resource.setrlimit(kind, (value, value))
        return resource.getrlimit(kind) == (value, value)
    except (ValueError, OSError):
        return False


def _drop_root() -> None:
    """As root, RLIMIT_NPROC is not enforced: become an unprivileged user first (where allowed)."""
    if os.geteuid() != 0:
        return
    try:
        os.setgroups([])
        os.setgid(_NOBODY)
        os.setuid(_NOBODY)
    except OSError:
        pass


def _address_limit_holds(as_bytes: int) -> bool:
    """Reserve (never touch) more than the limit: an enforced RLIMIT_AS refuses it (macOS does not)."""
    try:
        m = mmap.mmap(-1, as_bytes + (256 << 20), prot=mmap.PROT_READ)
    except (OSError, OverflowError, ValueError):
        return True
    m.close()
    return False


def _cannot_fork() -> bool:
    try:
        pid = os.fork()
    except OSError:
        return True
    if pid == 0:
        os._exit(0)
    os.waitpid(pid, 0)
    return False


def _cannot_open_files() -> bool:
    try:
        fd = os.open("/", os.O_RDONLY)
    except OSError:
        return True
    os.close(fd)
    return False


def _lock_down(as_bytes: int, skip: set) -> tuple[int, dict]:
    """Apply every protection (except those in ``skip``: a test's simulation of a machine that lacks
    them), then probe each; returns (Landlock ABI, {protection: holds})."""
    _limit(resource.RLIMIT_CORE, 0)
    _drop_root()
    fsize = "rlimit_fsize" not in skip and _limit(resource.RLIMIT_FSIZE, 0)
    if "rlimit_nproc" not in skip:
        _limit(resource.RLIMIT_NPROC, 0)  # no fork/exec helpers
    _limit(resource.RLIMIT_CPU, 3600)  # a backstop; the wall-clock kill is the real bound
    if as_bytes > 0 and "rlimit_as" not in skip:
        _limit(resource.RLIMIT_AS, as_bytes)
    live_cap = min(C.MAX_LIVE_BYTES, max(as_bytes * 2 // 3, 1 << 28)) if as_bytes > 0 else C.MAX_LIVE_BYTES
    alloc = "alloc_cap" not in skip and alloc_guard.install(min(C.MAX_ARRAY_BYTES, live_cap), live_cap)
    abi = landlock.restrict_self() if "landlock" not in skip else 0
    holds = {"landlock": abi > 0 and _cannot_open_files(),
             "rlimit_as": as_bytes > 0 and _address_limit_holds(as_bytes),
             "rlimit_fsize": bool(fsize),
             "rlimit_nproc": _cannot_fork(),
             "alloc_cap": bool(alloc)}
    return abi, holds


def _register_ctx_fields(specs) -> None:
    """The parent's ctx registry (its extra fields): the worker validates the same language."""
    extra = []
    for spec in specs or []:
        f = C.CtxField(name=str(spec["name"]), kind=str(spec["kind"]), doc=str(spec.get("doc", "")), extra=True,
                       dtype=str(spec.get("dtype", "")), shape=tuple(spec.get("shape", ())),
                       missing=str(spec.get("missing", "write the field without it")))
        if f.kind in C.CTX_EXTRA_KINDS and not unsafe_ctx_names([f.name]):
            extra.append(f)
    C.CTX_REGISTRY = tuple(f for f in C.CTX_REGISTRY if not f.extra) + tuple(extra)


class _Worker:
    def __init__(self, sock):
        self.sock = sock
        self.segments = {}  # id -> (mmap, writable)

    def map_segments(self, specs, fds):
        for spec, fd in zip(specs, fds):
            old = self.segments.pop(spec["id"], None)
            if old is not None:
                old.close()
            prot = mmap.PROT_READ | (mmap.PROT_WRITE if spec["writable"] else 0)
            self.segments[spec["id"]] = mmap.mmap(fd, spec["nbytes"], flags=mmap.MAP_SHARED, prot=prot)
            os.close(fd)

    def drop(self, ids):
        for sid in ids:
            m = self.segments.pop(sid, None)
            if m is not None:
                m.close()

    def view(self, ref, writable=False):
        seg = self.segments[ref["seg"]]
        dtype = _DTYPES[ref.get("dtype", "float32")]
        arr = np.frombuffer(seg, dtype=dtype, count=ref["count"], offset=ref["offset"]).reshape(ref["shape"])
        if not writable:
            arr.setflags(write=False)
        return arr

    def ctx_extra(self, given: dict) -> dict:
        fields = C.ctx_extra_fields()
        out = {}
        for name, v in (given or {}).items():
            f = fields.get(name)
            if f is None:
                continue
            if f.kind == "array":
                out[name] = self.view(v)
            elif f.kind == "int":
                out[name] = int(v)
            else:
                out[name] = float(v)
        return out

    def run(self, msg):
        cpu0 = time.process_time()  # each sample's CPU time goes back with it (the first's includes compiling)
        spent = 0.0
        try:
            program = compile_field(msg["source"])
        except FieldRefused as e:
            return {"type": "failed", **e.to_dict()}
        inputs = {k: self.view(ref) for k, ref in msg["inputs"].items()}
        bounds = {k: np.asarray(v, dtype=np.float32) for k, v in msg["bounds"].items()}
        for v in bounds.values():
            v.setflags(write=False)
        extra = self.ctx_extra(msg.get("ctx_extra"))
        functions = [f for f in msg["functions"] if f in program.functions or f in program.particle_functions]
        for i, t in enumerate(msg["times"]):
            outs = {name: self.view(ref, writable=True) for name, ref in msg["outputs"][i].items()}
            try:
                evaluate_frame(program, inputs, float(t), msg["duration"], msg["seed"], functions, bounds, outs,
                               ctx_extra=extra)
            except FieldRunError as e:
                return {"type": "failed", "outcome": Outcome(e.outcome).value, "message": e.message,
                        "line": e.line, "function": e.function, "t": e.t, "index": i}
            except MemoryError as e:
                return {"type": "failed", "outcome": "MEMORY", "message": f"MemoryError: {memory_message(e)}",
                        "line": None, "function": None, "t": float(t), "index": i}
            cpu1 = time.process_time()
            spent, cpu0 = cpu1 - cpu0, cpu1
            if i + 1 < len(msg["times"]):
                ipc.send(self.sock, {"type": "progress", "index": i, "cpu_s": spent})
        return {"type": "done", "cpu_s": spent}

    def loop(self):
        while True:
            try:
                msg, fds = ipc.recv(self.sock)
            except (ipc.ChannelClosed, OSError):
                return
            kind = msg.get("type")
            if kind == "segments":
                self.map_segments(msg["specs"], fds)
                reply = {"type": "ok"}
            elif kind == "drop":
                self.drop(msg["ids"])
                reply = {"type": "ok"}
            elif kind == "run":
                try:
                    reply = self.run(msg)
                except MemoryError as e:
                    reply = {"type": "failed", "outcome": "MEMORY", "message": f"MemoryError: {memory_message(e)}",
                             "line": None, "function": None, "t": None}
                except Exception as e:  # a bug of ours, not user code: report it without a traceback
                    reply = {"type": "failed", "outcome": "ERROR", "line": None, "function": None, "t": None,
                             "message": f"internal executor error ({type(e).__name__})"}
            elif kind == "exit":
                return
            else:
                reply = {"type": "error", "message": "unknown message"}
            try:
                ipc.send(self.sock, reply)
            except OSError:
                return


def main(argv) -> int:
    fd = int(argv[1])
    as_bytes = int(argv[2])
    options = json.loads(argv[3]) if len(argv) > 3 else {}
    warnings.simplefilter("ignore")
    np.seterr(all="ignore")
    sock = socket.socket(fileno=fd)
    _register_ctx_fields(options.get("ctx_fields"))
    _warm_up()
    abi, holds = _lock_down(as_bytes, set(options.get("skip", ())))
    ipc.send(sock, {"type": "ready", "pid": os.getpid(), "landlock_abi": abi, "protections": holds})
    _Worker(sock).loop()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
