"""Entry module of the field worker process (never imports the server).

Started by ``pool.py`` as ``python -m pvfx_mcp.executor.worker_main FD AS_BYTES``.
Order matters: thread-count variables before numpy, imports and a warm-up
before the limits, then rlimits and Landlock, then the job loop.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
             "VECLIB_MAXIMUM_THREADS", "BLIS_NUM_THREADS"):
    os.environ[_var] = "1"

import mmap  # noqa: E402
import resource  # noqa: E402
import socket  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from pvfx_mcp.executor import ipc, landlock  # noqa: E402
from pvfx_mcp.executor.outcomes import FieldRefused, Outcome  # noqa: E402
from pvfx_mcp.executor.program import compile_field  # noqa: E402
from pvfx_mcp.executor.runtime import FieldRunError, evaluate_frame  # noqa: E402

_WARMUP = b"""
def centers(t, xyz, ctx):
    d = xyz - ctx.center
    r = np.linalg.norm(d, axis=1)
    w = np.stack([np.sin(r), np.arctan2(r, r + 1.0), np.round(r)], axis=1)
    k = smoothstep(0.0, 1.0, t) + ease_in_out(t) + clamp01(t)
    z = ctx.rng.normal(0.0, 1.0, size=(ctx.n, 3)) + seeded_rng(3).uniform(0.0, 1.0, size=3)
    return xyz + 0.0 * (w + z + k) + np.concatenate([d[:1], d[1:]], axis=0) * 0.0
"""


def _warm_up():
    prog = compile_field(_WARMUP)
    xyz = np.random.default_rng(0).random((8, 3), dtype=np.float32)
    xyz.setflags(write=False)
    inputs = {"xyz": xyz, "rgb": xyz, "alpha": xyz[:, 0], "ctx_xyz": xyz}
    evaluate_frame(prog, inputs, 0.5, 4.0, 7, ["centers"])
    try:
        np.zeros(3).reshape(2, 2)
    except ValueError as e:  # pull in the error formatting paths
        str(e)


def _limit(kind, value):
    try:
        resource.setrlimit(kind, (value, value))
    except (ValueError, OSError):
        pass


def _lock_down(as_bytes: int) -> int:
    _limit(resource.RLIMIT_CORE, 0)
    _limit(resource.RLIMIT_FSIZE, 0)
    _limit(resource.RLIMIT_NPROC, 0)  # no fork/exec helpers
    _limit(resource.RLIMIT_CPU, 3600)  # a backstop; the wall-clock kill is the real bound
    if as_bytes > 0:
        _limit(resource.RLIMIT_AS, as_bytes)
    return landlock.restrict_self()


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
        arr = np.frombuffer(seg, dtype=np.float32, count=ref["count"], offset=ref["offset"]).reshape(ref["shape"])
        if not writable:
            arr.setflags(write=False)
        return arr

    def run(self, msg):
        try:
            program = compile_field(msg["source"])
        except FieldRefused as e:
            return {"type": "failed", **e.to_dict()}
        inputs = {k: self.view(ref) for k, ref in msg["inputs"].items()}
        bounds = {k: np.asarray(v, dtype=np.float32) for k, v in msg["bounds"].items()}
        for v in bounds.values():
            v.setflags(write=False)
        functions = [f for f in msg["functions"] if f in program.functions]
        for i, t in enumerate(msg["times"]):
            outs = {name: self.view(ref, writable=True) for name, ref in msg["outputs"][i].items()}
            try:
                evaluate_frame(program, inputs, float(t), msg["duration"], msg["seed"], functions, bounds, outs)
            except FieldRunError as e:
                return {"type": "failed", "outcome": Outcome(e.outcome).value, "message": e.message,
                        "line": e.line, "function": e.function, "t": e.t, "index": i}
            except MemoryError:
                return {"type": "failed", "outcome": "MEMORY", "message": "MemoryError: out of memory",
                        "line": None, "function": None, "t": float(t), "index": i}
            if i + 1 < len(msg["times"]):
                ipc.send(self.sock, {"type": "progress", "index": i})
        return {"type": "done"}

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
                except MemoryError:
                    reply = {"type": "failed", "outcome": "MEMORY", "message": "MemoryError: out of memory",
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
    warnings.simplefilter("ignore")
    np.seterr(all="ignore")
    sock = socket.socket(fileno=fd)
    _warm_up()
    abi = _lock_down(as_bytes)
    ipc.send(sock, {"type": "ready", "pid": os.getpid(), "landlock_abi": abi})
    _Worker(sock).loop()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
