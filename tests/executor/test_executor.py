"""The worker: results, determinism, ctx_xyz, paper style, threads, isolation."""

import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

from pvfx_mcp.executor import FieldFailure, Outcome, compile_field
from pvfx_mcp.executor.runtime import evaluate_frame, make_inputs

from .conftest import synthetic_points

N = 5000


def test_matches_in_process_and_is_bitwise_deterministic(executor, corpus_dir):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field((corpus_dir / "benign" / "b04_powder_keg.py").read_bytes())
    a = executor.evaluate(prog, xyz, rgb, alpha, [0.5, 2.0, 3.5], 4.0, 7)
    b = executor.evaluate(prog, xyz, rgb, alpha, [3.5], 4.0, 7)
    assert np.array_equal(a[2]["centers"], b[0]["centers"])
    inp = make_inputs(xyz, rgb, alpha)
    ref = evaluate_frame(prog, inp, 2.0, 4.0, 7, ["centers", "opacities"])
    assert np.array_equal(a[1]["centers"], ref["centers"])
    assert np.array_equal(a[1]["opacities"], ref["opacities"])
    # a different seed changes the draws
    c = executor.evaluate(prog, xyz, rgb, alpha, [3.5], 4.0, 8)
    assert not np.array_equal(c[0]["centers"], b[0]["centers"])


def test_functions_filter_and_clipping(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def colors(t, rgb, ctx):\n    return rgb * 5.0 - 1.0\n"
                         "def opacities(t, alpha, ctx):\n    return alpha + 3\n")
    [fr] = executor.evaluate(prog, xyz, rgb, alpha, [1.0], 4.0, 7, functions=["colors"])
    assert set(fr) == {"colors"}
    assert fr["colors"].min() == 0.0 and fr["colors"].max() == 1.0
    np.testing.assert_array_equal(fr["colors"], np.clip(rgb * 5.0 - 1.0, 0, 1).astype(np.float32))


def test_ctx_stays_the_rest_pose_with_ctx_xyz(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def centers(t, xyz, ctx):\n    return xyz + ctx.center + 0.0 * ctx.xyz\n")
    shifted = xyz + np.float32(1e-3)
    [fr] = executor.evaluate(prog, shifted, rgb, alpha, [0.0], 4.0, 7, ctx_xyz=xyz)
    center = (xyz.min(0) + xyz.max(0)) / 2
    np.testing.assert_allclose(fr["centers"], shifted + center, rtol=0, atol=1e-6)


def test_ctx_bounds_are_what_ctx_reports_for_a_sample_of_a_larger_rest_pose(executor):
    """A sample of the points, ctx reporting the whole set's bounds: a field about ctx.center gives on the
    sample what it gives those points on the whole set. Bad bounds are refused, naming what is wrong."""
    from pvfx_mcp.errors import InvalidArgument
    from pvfx_mcp.executor.namespace import context_bounds

    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def centers(t, xyz, ctx):\n    return (xyz - ctx.center) * 2.0 + ctx.bbox_min * t\n")
    whole = executor.evaluate(prog, xyz, rgb, alpha, [1.5], 4.0, 7)[0]["centers"]
    pick = np.arange(0, N, 7)
    bounds = context_bounds(xyz)
    sample = [np.ascontiguousarray(a[pick]) for a in (xyz, rgb, alpha)]
    [fr] = executor.evaluate(prog, *sample, [1.5], 4.0, 7, ctx_bounds=bounds)
    np.testing.assert_array_equal(fr["centers"], whole[pick])
    [own] = executor.evaluate(prog, *sample, [1.5], 4.0, 7)  # without: the sample's own, smaller box
    assert np.abs(own["centers"] - whole[pick]).max() > 1e-3
    for bad, says in (({**bounds, "center": [0.0, np.nan, 0.0]}, "center must be 3 finite numbers"),
                      ({k: v for k, v in bounds.items() if k != "extent"}, "must map exactly"),
                      ({**bounds, "bbox_min": [0.0, 1.0]}, "bbox_min must be 3 finite numbers")):
        with pytest.raises(InvalidArgument, match=says):
            executor.evaluate(prog, *sample, [1.5], 4.0, 7, ctx_bounds=bad)


def test_paper_style_phase_chaining_and_opacity_shape(executor):
    xyz, rgb, alpha = synthetic_points(N)
    src = textwrap.dedent("""
        def compute_centers(t, centers):
            if t <= 1.0:
                out = centers.copy()
                out[:, 2] += t
                return out
            out = compute_centers(1.0, centers)
            out[:, 0] += t - 1.0
            return out

        def compute_opacities(t, opacities):
            return opacities * 0.5
    """)
    prog = compile_field(src)
    assert prog.style == "paper" and prog.functions == {"centers", "opacities"}
    [fr] = executor.evaluate(prog, xyz, rgb, alpha, [3.0], 4.0, 7)
    np.testing.assert_allclose(fr["centers"][:, 2], xyz[:, 2] + 1.0, atol=1e-6)
    np.testing.assert_allclose(fr["centers"][:, 0], xyz[:, 0] + 2.0, atol=1e-6)
    assert fr["opacities"].shape == (N,)
    bad = compile_field("def compute_centers(t, centers):\n    return compute_centers(t, centers)\n")
    with pytest.raises(FieldFailure) as info:
        executor.evaluate(bad, xyz, rgb, alpha, [1.0], 4.0, 7)
    assert info.value.outcome is Outcome.ERROR and "earlier time" in info.value.message
    deep = compile_field("def compute_centers(t, centers):\n    if t < 1.0:\n        return centers.copy()\n"
                         "    return compute_centers(t - 0.01, centers)\n")
    with pytest.raises(FieldFailure) as info:
        executor.evaluate(deep, xyz, rgb, alpha, [2.0], 4.0, 7)
    assert "nested" in info.value.message


def test_runtime_error_reports_user_line_function_and_t(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def helper(a):\n    return a.reshape(7, 7)\n\ndef centers(t, xyz, ctx):\n"
                         "    return helper(xyz)\n")
    with pytest.raises(FieldFailure) as info:
        executor.evaluate(prog, xyz, rgb, alpha, [0.0, 1.5], 4.0, 7)
    e = info.value
    assert (e.outcome, e.line, e.function, e.t) == (Outcome.ERROR, 2, "helper", 0.0)
    assert "Traceback" not in str(e) and "site-packages" not in str(e)


def test_many_threads_share_one_executor(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def centers(t, xyz, ctx):\n    return xyz * (1.0 + t)\n")
    errors, results = [], {}

    def work(i):
        try:
            results[i] = executor.evaluate(prog, xyz, rgb, alpha, [float(i)], 4.0, 7)[0]["centers"]
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(6)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
    for i, arr in results.items():
        np.testing.assert_allclose(arr, xyz * (1.0 + i), rtol=1e-6)


def test_landlock_denies_file_access_after_restrict():
    from pvfx_mcp.executor import landlock

    if landlock.abi_version() == 0:
        pytest.skip("kernel without Landlock: workers rely on rlimits only")
    code = ("from pvfx_mcp.executor import landlock\nassert landlock.restrict_self() > 0\n"
            "try:\n    open('/etc/hostname').read()\nexcept PermissionError:\n    print('denied')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "denied", out.stderr


def test_memory_limit_is_enforced(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def centers(t, xyz, ctx):\n    big = [0.0] * 1000000000\n    return xyz.copy()\n")
    with pytest.raises(FieldFailure) as info:
        executor.evaluate(prog, xyz, rgb, alpha, [0.0], 4.0, 7)
    assert info.value.outcome is Outcome.MEMORY and info.value.line == 2


def test_input_reuse_only_for_the_same_read_only_arrays(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def centers(t, xyz, ctx):\n    return xyz + ctx.center\n")
    xyz.setflags(write=False)
    first = executor.evaluate(prog, xyz, rgb, alpha, [0.0], 4.0, 7)[0]["centers"]
    again = executor.evaluate(prog, xyz, rgb, alpha, [0.0], 4.0, 7)[0]["centers"]
    other = (xyz * 2.0).astype(np.float32)
    other.setflags(write=False)
    moved = executor.evaluate(prog, other, rgb, alpha, [0.0], 4.0, 7)[0]["centers"]
    assert np.array_equal(first, again)
    center2 = (other.min(0) + other.max(0)) / 2
    np.testing.assert_allclose(moved, other + center2, atol=1e-6)
    writable = xyz.copy()
    writable[:, 0] += 1.0  # same object mutated between calls must be re-copied
    a = executor.evaluate(prog, writable, rgb, alpha, [0.0], 4.0, 7)[0]["centers"]
    writable[:, 0] += 1.0
    b = executor.evaluate(prog, writable, rgb, alpha, [0.0], 4.0, 7)[0]["centers"]
    assert not np.array_equal(a, b)


def test_read_only_view_of_a_writeable_array_is_copied_again(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def centers(t, xyz, ctx):\n    return xyz.copy()\n")
    base = xyz.copy()
    view = base.view()
    view.setflags(write=False)  # read-only, but its memory is still written through `base`
    first = executor.evaluate(prog, view, rgb, alpha, [0.0], 4.0, 7)[0]["centers"]
    base[:, 2] += 1.0
    second = executor.evaluate(prog, view, rgb, alpha, [0.0], 4.0, 7)[0]["centers"]
    assert np.array_equal(first, xyz) and np.array_equal(second, base)


def test_read_only_inputs_reused_across_calls_give_the_same_results(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def centers(t, xyz, ctx):\n    return xyz + ctx.extent\n"
                         "def opacities(t, alpha, ctx):\n    return alpha * 0.5\n")
    for a in (xyz, alpha):
        a.setflags(write=False)  # alpha reaches the executor as a new reshape view each call
    runs = [executor.evaluate(prog, xyz, rgb, alpha, [0.0], 4.0, 7)[0] for _ in range(3)]
    extent = xyz.max(axis=0) - xyz.min(axis=0)
    for r in runs:
        np.testing.assert_array_equal(r["opacities"], alpha * np.float32(0.5))
        np.testing.assert_array_equal(r["centers"], xyz + extent)


def test_returned_arrays_stay_the_callers_after_later_calls(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def centers(t, xyz, ctx):\n    return xyz + t\n"
                         "def colors(t, rgb, ctx):\n    return rgb * 0.0 + t / 4.0\n")
    kept = executor.evaluate(prog, xyz, rgb, alpha, [1.0, 2.0], 4.0, 7)
    snapshot = [{k: v.copy() for k, v in f.items()} for f in kept]
    for t in (3.0, 0.5, 1.5):  # dropped results are recycled; kept ones must never be written
        later = executor.evaluate(prog, xyz, rgb, alpha, [t, t], 4.0, 7)
        for f in later:
            assert all(not np.shares_memory(f[k], g[k]) for g in kept for k in f)
        del later
    for f, s in zip(kept, snapshot):
        assert f.keys() == s.keys() and all(np.array_equal(f[k], s[k]) and f[k].dtype == np.float32 for k in f)
    assert np.array_equal(kept[1]["centers"], xyz + np.float32(2.0))
    kept[0]["centers"][:] = 0.0  # writable, and only this array changes
    assert np.array_equal(kept[1]["centers"], snapshot[1]["centers"])


def test_workers_map_inputs_through_a_read_only_descriptor():
    import mmap
    import os

    from pvfx_mcp.executor.executor import _Segment

    seg = _Segment("in", mmap.PAGESIZE)
    fd = seg.read_only_fd()
    try:
        with pytest.raises(PermissionError):
            mmap.mmap(fd, seg.nbytes, flags=mmap.MAP_SHARED, prot=mmap.PROT_READ | mmap.PROT_WRITE)
        ro = mmap.mmap(fd, seg.nbytes, flags=mmap.MAP_SHARED, prot=mmap.PROT_READ)
        seg.map[:4] = b"pvfx"  # the parent's writes show through
        assert ro[:4] == b"pvfx"
        ro.close()
    finally:
        os.close(fd)
        seg.close()
