"""Executor speed, concurrency and memory (prints medians and ratios; not a test).

    python benchmarks/bench_executor.py [--n 1000000] [--repeat 9] [--corpus ../shared/corpus]
                                        [--only 1,2,3,4,5,6,7] [--big 3000000]

1. validation + compile per benign source (cache bypassed)      target <= 5 ms median
2. per-call overhead: worker evaluate() minus the same function run
   in-process on the same read-only arrays                       target <= 5 ms median
   (2a: the identity field; 2b: writeable inputs, copied in on every call)
3. worker replacement after a kill (kill -> next call returned)  target <= 0.2 s
4. benign corpus through the worker: median per call (one t)
5. the allocation caps' cost: workers with and without the numpy allocator hook, on a
   vectorised field and on a loop of small numpy calls (the worst case for the hook)
6. concurrency (issue 10), every session its own owner:
   6a. the field evaluations of a 16-cell sheet (2 hypotheses x 4 times, each with the 3
       Jacobian evaluations, on 113k points): two sessions at once / one alone  target <= 1.3
   6b. a session's calls (set_field-sized: a dry run and 30 samples) while another
       session's field takes ~1 s a sample, / the same calls alone          target <= 1.2
   6c. eight sessions' set_field-sized calls at once: finish spread, one worker (the old
       executor) vs the pool
7. memory at 3M points (--big): two sessions evaluating every Gaussian of a 3M scene at
   once; peak PSS and RSS of this process (the server side of the executor) and the workers
The machine is shared (2 cores): numbers are noisy, compare the ratios.
"""

from __future__ import annotations

import argparse
import os
import statistics
import threading
import time
from pathlib import Path

import numpy as np

from pvfx_mcp.executor import FieldExecutor, FieldFailure, compile_field
from pvfx_mcp.executor import pool as worker_pool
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
    ap.add_argument("--only", default="1,2,3,4,5,6,7", help="comma-separated sections to run")
    ap.add_argument("--big", type=int, default=3_000_000, help="points for the memory section (7)")
    args = ap.parse_args()
    only = {int(x) for x in args.only.split(",") if x.strip()}
    files = sorted((args.corpus / "benign").glob("*.py"))
    if only & {1, 2, 3, 4}:
        speed(args, files, only)
    if 5 in only:
        allocation_caps(args)
    if 6 in only:
        concurrency(args, files)
    if 7 in only:
        memory(args, files)


def speed(args, files, only) -> None:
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


# ---- 5. the allocation caps ------------------------------------------------------------

SMALL_OPS = compile_field("def centers(t, xyz, ctx):\n    k = 0.0\n    for i in range(2000):\n"
                          "        k = k + np.sin(xyz[:4, 0] + i).sum()\n    return xyz + 0.0 * k\n")


def allocation_caps(args) -> None:
    n = min(args.n, 1_000_000)
    xyz, rgb, alpha = _points(n)
    vec = compile_field((args.corpus / "benign" / "b09_glow_orange_then_explode.py").read_bytes())
    res = {}
    for label, skip in (("with caps", frozenset()), ("without", frozenset({"alloc_cap"}))):
        worker_pool.SIMULATE_MISSING = skip
        with FieldExecutor(timeout_s=30.0, workers=1) as ex:
            assert ("alloc_cap" in ex.missing_protections()) == bool(skip)
            ex.evaluate(vec, xyz, rgb, alpha, [1.0], 4.0, 7)
            res[label] = (_median_ms(lambda: ex.evaluate(vec, xyz, rgb, alpha, [1.3], 4.0, 7), args.repeat),
                          _median_ms(lambda: ex.evaluate(SMALL_OPS, xyz, rgb, alpha, [1.3], 4.0, 7), args.repeat))
    worker_pool.SIMULATE_MISSING = frozenset()
    (v1, s1), (v0, s0) = res["with caps"], res["without"]
    print(f"[5] allocation caps: vectorised field (b09, N={n:,}) {v1:.1f} ms vs {v0:.1f} ms without "
          f"({v1 / v0:.2f}x); 2000-iteration loop of small numpy calls {s1:.1f} ms vs {s0:.1f} ms "
          f"({s1 / s0:.2f}x, {(s1 - s0) / 4.0:.2f} us per small allocation)")


# ---- 6. concurrency ---------------------------------------------------------------------

def _points(n, seed=0):
    rng = np.random.default_rng(seed)
    xyz = (rng.normal(size=(n, 3)) * [0.3, 0.3, 0.5]).astype(np.float32)
    rgb = rng.random((n, 3), dtype=np.float32)
    alpha = rng.random(n, dtype=np.float32)
    for a in (xyz, rgb, alpha):
        a.setflags(write=False)
    return xyz, rgb, alpha


def _sheet_fields(ex, owner, programs, xyz, rgb, alpha, times):
    """The executor calls iter_frames makes for one sheet: per hypothesis, the fields at the sheet's times
    and the three displaced evaluations of its Jacobian."""
    h = np.float32(1e-3)
    with ex.scope(owner, budget_s=None):
        for prog in programs:
            ex.evaluate(prog, xyz, rgb, alpha, times, 4.0, 7)
            for k in range(3):
                shifted = xyz.copy()
                shifted[:, k] += h
                ex.evaluate(prog, shifted, rgb, alpha, times, 4.0, 7, functions=["centers"], ctx_xyz=xyz)


def _set_field_sized(ex, owner, prog, full, sub):
    """What one set_field asks of the executor: a dry run on the selection, then ~30 samples of a subsample."""
    with ex.scope(owner, budget_s=None):
        ex.evaluate(prog, *full, [0.0, 1.0, 2.0, 3.0, 4.0], 4.0, 7)
        ts = np.linspace(0.0, 4.0, 30).tolist()
        for i in range(0, 30, 16):
            ex.evaluate(prog, *sub, ts[i:i + 16], 4.0, 7)


def _together(jobs):
    """Run the callables at once; returns each one's finish time after the common start."""
    done = [None] * len(jobs)
    start = threading.Barrier(len(jobs) + 1)

    def run(i, job):
        start.wait()
        job()
        done[i] = time.monotonic()

    ths = [threading.Thread(target=run, args=(i, j)) for i, j in enumerate(jobs)]
    for th in ths:
        th.start()
    start.wait()
    t0 = time.monotonic()
    for th in ths:
        th.join()
    return [d - t0 for d in done]


SLOW_FIELD = ("def centers(t, xyz, ctx):\n    k = 0.0\n    for i in range({loops}):\n        for j in range(8):\n"
              "            k = k + np.sin(xyz[:, 0] + i + j).mean()\n    return xyz + 0.0 * k\n")


def concurrency(args, files) -> None:
    n_sheet = 113_000
    full = _points(n_sheet, 1)
    sub = _points(20_000, 2)
    spin = compile_field((args.corpus / "benign" / "b07_spin_360.py").read_bytes())
    lava = compile_field((args.corpus / "benign" / "b02_lava_melt.py").read_bytes())
    times = [0.0, 1.3, 2.6, 4.0]
    with FieldExecutor(timeout_s=30.0) as ex:
        print(f"[6] pool: {ex.pool_size} workers on {len(os.sched_getaffinity(0))} CPUs "
              f"(at most {ex.scheduler_state()['per_owner']} per session)")
        _sheet_fields(ex, "warm-a", [spin, lava], *full, times)
        _together([lambda: _sheet_fields(ex, "warm-b", [spin, lava], *full, times)] * 2)
        one, two = [], []
        for r in range(max(3, args.repeat // 2)):  # interleaved, so both see the same machine load
            one.append(_together([lambda: _sheet_fields(ex, f"s1-{r}", [spin, lava], *full, times)])[0])
            two.append(max(_together([lambda: _sheet_fields(ex, f"s2a-{r}", [spin, lava], *full, times),
                                      lambda: _sheet_fields(ex, f"s2b-{r}", [spin, lava], *full, times)])))
        m1, m2 = statistics.median(one), statistics.median(two)
        print(f"[6a] 16-cell sheet's field evaluations at {n_sheet:,} points: one session {m1:.2f} s, two at once "
              f"{m2:.2f} s: ratio {m2 / m1:.2f} (target <= 1.3)")

        # a field of about 1 s per sample on this machine
        loops = 50
        xyz20 = sub
        probe = compile_field(SLOW_FIELD.format(loops=loops))
        t0 = time.monotonic()
        ex.evaluate(probe, *xyz20, [0.0], 4.0, 7, owner="calibrate")
        per = time.monotonic() - t0
        loops = max(5, min(4096, int(loops / max(per, 1e-3))))
        slow = compile_field(SLOW_FIELD.format(loops=loops))
        t0 = time.monotonic()
        ex.evaluate(slow, *xyz20, [0.0, 0.1], 4.0, 7, owner="calibrate")
        per = (time.monotonic() - t0) / 2
        alone, beside = [], []
        stop = threading.Event()

        def hog():
            while not stop.is_set():
                try:
                    with ex.scope("slow-session", budget_s=None):
                        ex.evaluate(slow, *xyz20, [0.5 * i for i in range(8)], 4.0, 7)
                except FieldFailure:
                    pass

        for r in range(max(3, args.repeat // 2)):
            alone.append(_median_ms(lambda: _set_field_sized(ex, "fast-session", lava, full, sub), 3))
            hogs = [threading.Thread(target=hog) for _ in range(2)]  # two calls at once: it may use both
            for th in hogs:
                th.start()
            time.sleep(0.3)
            beside.append(_median_ms(lambda: _set_field_sized(ex, "fast-session", lava, full, sub), 3))
            stop.set()
            for th in hogs:
                th.join()
            stop.clear()
        a, b = statistics.median(alone), statistics.median(beside)
        print(f"[6b] a session's set_field-sized calls: alone {a:.0f} ms, beside a session whose field takes "
              f"{per:.2f} s a sample (two of its calls at once) {b:.0f} ms: ratio {b / a:.2f} (target <= 1.2)")

    for label, workers in (("one worker (before)", 1), ("pool", None)):
        with FieldExecutor(timeout_s=30.0, workers=workers) as ex:
            _set_field_sized(ex, "warm", lava, full, sub)
            spreads, lasts = [], []
            for r in range(3):
                ends = _together([lambda i=i: _set_field_sized(ex, f"s{r}-{i}", lava, full, sub) for i in range(8)])
                spreads.append(max(ends) - min(ends))
                lasts.append(max(ends))
            print(f"[6c] eight sessions' set_field-sized calls at once, {label} ({ex.pool_size} workers): "
                  f"all done after {statistics.median(lasts):.2f} s, first to last {statistics.median(spreads):.2f} s")


# ---- 7. memory ---------------------------------------------------------------------------

def _mem(pid) -> tuple[int, int]:
    """(PSS, RSS) bytes of a process, 0s if it is gone."""
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except OSError:
        return 0, 0
    vals = {line.split(":")[0]: int(line.split()[1]) * 1024 for line in text.splitlines()[1:] if line.endswith("kB")}
    return vals.get("Pss", 0), vals.get("Rss", 0)


def memory(args, files) -> None:
    n = args.big
    full = _points(n, 3)
    sway = compile_field((args.corpus / "benign" / "b01_raise_then_fade.py").read_bytes())
    rainbow = compile_field((args.corpus / "benign" / "b03_rainbow_loop.py").read_bytes())
    base_pss, base_rss = _mem(os.getpid())
    with FieldExecutor(timeout_s=60.0) as ex:
        peak = {"pss": 0, "rss": 0, "parent_pss": 0}
        stop = threading.Event()

        def sample():
            while not stop.is_set():
                pids = [os.getpid()] + [int(p) for p in _children()]
                got = [_mem(p) for p in pids]
                peak["pss"] = max(peak["pss"], sum(g[0] for g in got))
                peak["rss"] = max(peak["rss"], sum(g[1] for g in got))
                peak["parent_pss"] = max(peak["parent_pss"], got[0][0])
                time.sleep(0.02)

        sampler = threading.Thread(target=sample)
        sampler.start()
        ends = _together([lambda: _sheet_fields(ex, "mem-a", [sway], *full, [0.0, 1.0, 2.0, 3.0]),
                          lambda: _sheet_fields(ex, "mem-b", [rainbow], *full, [0.5, 1.5, 2.5, 3.5])])
        stop.set()
        sampler.join()
    gib = 2**30
    print(f"[7] {n:,} points, two sessions at once (fields + Jacobians, {max(ends):.1f} s): peak PSS "
          f"{peak['pss'] / gib:.2f} GiB summed over this process and {ex.pool_size} workers + spare (RSS sum "
          f"{peak['rss'] / gib:.2f} GiB, double-counting shared segments); this process {peak['parent_pss'] / gib:.2f}"
          f" GiB of which {base_pss / gib:.2f} GiB before (the inputs); executor share "
          f"{(peak['pss'] - base_pss) / gib:.2f} GiB of the 4 GB session budget")


def _children():
    """Child processes started by any thread of this process (the workers and the spare)."""
    out = []
    for task in Path(f"/proc/{os.getpid()}/task").iterdir():
        try:
            out += (task / "children").read_text().split()
        except OSError:
            pass
    return out


if __name__ == "__main__":
    main()
