"""Executor speed at N = 1M (prints medians; not a test).

    python benchmarks/bench_executor.py [--n 1000000] [--repeat 15] [--corpus ../shared/corpus]

1. validation + compile per benign source (cache bypassed)      target <= 5 ms median
2. per-call overhead: worker evaluate() minus the same function run
   in-process on the same read-only arrays                       target <= 5 ms median
   (2a: the identity field; 2b: writeable inputs, copied in on every call)
3. worker replacement after a kill (kill -> next call returned)  target <= 0.2 s
4. benign corpus through the worker: median per call (one t)
The machine is shared (2 cores): numbers are noisy, compare the ratios.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from pvfx_mcp.executor import FieldExecutor, FieldFailure, compile_field
from pvfx_mcp.executor.runtime import context_bounds, evaluate_frame, make_inputs
from pvfx_mcp.executor.validator import validate

ROOT = Path(__file__).resolve().parents[1]


def _median_ms(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--corpus", type=Path, default=ROOT.parent / "shared" / "corpus")
    args = ap.parse_args()
    files = sorted((args.corpus / "benign").glob("*.py"))
    sources = [f.read_bytes() for f in files]
    rng = np.random.default_rng(0)
    n = args.n
    xyz = (rng.normal(size=(n, 3)) * [0.3, 0.3, 0.5]).astype(np.float32)
    rgb = rng.random((n, 3), dtype=np.float32)
    alpha = rng.random(n, dtype=np.float32)

    # 1. validation + compile
    per_src = []
    for raw in sources:
        def vc():
            _, checked = validate(raw)
            compile(checked.tree, "<field>", "exec", dont_inherit=True)
        per_src.append(_median_ms(vc, 50))
    print(f"[1] validate+compile per source: median {statistics.median(per_src):.2f} ms, "
          f"max {max(per_src):.2f} ms over {len(sources)} benign files (target <= 5 ms)")

    inputs = make_inputs(xyz, rgb, alpha)
    bounds = context_bounds(xyz)  # in-process gets them precomputed too (fair)
    for a in (xyz, rgb, alpha):
        a.setflags(write=False)  # read-only scene arrays: the worker skips re-copying them
    with FieldExecutor(timeout_s=10.0) as ex:
        ex.evaluate(compile_field(sources[0]), xyz, rgb, alpha, [1.0], 4.0, 7)  # start the worker
        # 2 + 4: per-call overhead and the benign corpus at N
        overheads, worker_ms, inproc_ms = [], [], []
        for f, raw in zip(files, sources):
            prog = compile_field(raw)
            fns = sorted(prog.functions)
            ws, ins = [], []
            for _ in range(args.repeat):  # interleaved, so both see the same machine load
                ins.append(_median_ms(lambda: evaluate_frame(prog, inputs, 1.3, 4.0, 7, fns, bounds), 1))
                ws.append(_median_ms(lambda: ex.evaluate(prog, xyz, rgb, alpha, [1.3], 4.0, 7), 1))
            worker_ms.append(statistics.median(ws))
            inproc_ms.append(statistics.median(ins))
            overheads.append(statistics.median([w - i for w, i in zip(ws, ins)]))
        k = int(np.argmax(worker_ms))
        ident = compile_field("def centers(t, xyz, ctx):\n    return xyz\n")
        floor = statistics.median([_median_ms(lambda: ex.evaluate(ident, xyz, rgb, alpha, [1.0], 4.0, 7), 1)
                                   - _median_ms(lambda: evaluate_frame(ident, inputs, 1.0, 4.0, 7, ["centers"], bounds), 1)
                                   for _ in range(args.repeat)])
        print(f"[2a] IPC floor (return xyz, N={n:,}: copy in, check, copy out): {floor:.2f} ms")
        b01 = compile_field(sources[0])
        wxyz, wrgb, walpha = xyz.copy(), rgb.copy(), alpha.copy()  # writeable: copied in on every call
        fresh = statistics.median([_median_ms(lambda: ex.evaluate(b01, wxyz, wrgb, walpha, [1.3], 4.0, 7), 1)
                                   - _median_ms(lambda: evaluate_frame(b01, inputs, 1.3, 4.0, 7,
                                                                       sorted(b01.functions), bounds), 1)
                                   for _ in range(args.repeat)])
        print(f"[2b] overhead with writeable inputs ({files[0].name}: inputs copied, bounds recomputed "
              f"each call): {fresh:.2f} ms (pass read-only arrays to skip the copy)")
        print(f"[2] per-call overhead (worker - in-process, same function, one t): median "
              f"{statistics.median(overheads):.2f} ms, max {max(overheads):.2f} ms (target <= 5 ms)")
        print(f"[4] benign corpus per call at N={n:,}: worker median {statistics.median(worker_ms):.1f} ms, "
              f"in-process median {statistics.median(inproc_ms):.1f} ms, worst {worker_ms[k]:.1f} ms "
              f"({files[k].name})")
        prog = compile_field(sources[0])
        batch = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5]
        b = _median_ms(lambda: ex.evaluate(prog, xyz, rgb, alpha, batch, 4.0, 7), 5)
        one = _median_ms(lambda: ex.evaluate(prog, xyz, rgb, alpha, [1.0], 4.0, 7), 5)
        print(f"    batching: 8 times in one call {b:.1f} ms = {b / 8:.1f} ms per t vs {one:.1f} ms for one t")

    # 3. replacement after a kill
    spin = compile_field("def centers(t, xyz, ctx):\n    for i in range(4000):\n        for j in range(4000):\n"
                         "            k = np.sum(xyz)\n    return xyz.copy()\n")
    small = compile_field(sources[0])
    rep = []
    with FieldExecutor(timeout_s=0.3) as ex:
        ex.evaluate(small, xyz[:1000], rgb[:1000], alpha[:1000], [1.0], 4.0, 7)
        for _ in range(5):
            time.sleep(1.0)  # let the spare finish starting, as between two real requests
            try:
                ex.evaluate(spin, xyz[:1000], rgb[:1000], alpha[:1000], [1.0], 4.0, 7)
            except FieldFailure:
                pass
            ex.evaluate(small, xyz[:1000], rgb[:1000], alpha[:1000], [1.0], 4.0, 7)
            rep.append((time.monotonic() - ex.last_kill_time) * 1e3)
    print(f"[3] kill -> next call returned (warm spare): median {statistics.median(rep):.1f} ms, "
          f"max {max(rep):.1f} ms (target <= 200 ms)")


if __name__ == "__main__":
    main()
