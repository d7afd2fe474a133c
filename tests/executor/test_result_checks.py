"""The worker's in-place result checks agree with check_result; fast context bounds are exact."""

import numpy as np
import pytest

from pvfx_mcp.executor.namespace import context_bounds
from pvfx_mcp.executor.result_pool import ResultPool
from pvfx_mcp.executor.runtime import FieldRunError, check_result, check_result_into

N = 2000


def _values(rng, N=N):
    return [
        ("centers", rng.normal(size=(N, 3)) * 1e3),  # float64, cast like astype(float32)
        ("centers", rng.normal(size=(N, 3)).astype(np.float32)),
        ("colors", rng.normal(size=(N, 3))),  # clipped to [0, 1]
        ("colors", rng.integers(-3, 3, size=(N, 3))),
        ("opacities", rng.normal(size=(N, 1)).astype(np.float32)),  # paper style (N, 1)
        ("opacities", rng.random(N) > 0.5),
        ("centers", np.asfortranarray(rng.normal(size=(N, 3)))),
    ]


@pytest.mark.filterwarnings("ignore:overflow encountered in cast")
@pytest.mark.parametrize("n", [0, 1, N, 100_003])  # 100k rows: several chunks and a partial one
def test_in_place_checks_give_the_same_float32_values(n):
    rng = np.random.default_rng(3)
    for name, value in _values(rng, n):
        ref = check_result(name, value, n, "pvfx")
        dst = np.full(ref.shape, np.nan, np.float32)
        got = check_result_into(name, value, n, dst)
        assert got is dst and np.array_equal(got, ref), name


@pytest.mark.filterwarnings("ignore:overflow encountered in cast")
@pytest.mark.parametrize("bad", [np.nan, np.inf, 1e39])  # 1e39 is finite in float64, Inf in float32
@pytest.mark.parametrize("n", [N, 100_003])
def test_in_place_checks_refuse_what_check_result_refuses(bad, n):
    value = np.zeros((n, 3))
    value[[7, n - 1], 1] = bad  # in the first chunk and in the last
    for fn in (lambda: check_result("colors", value, n, "pvfx"),
               lambda: check_result_into("colors", value, n, np.empty((n, 3), np.float32))):
        with pytest.raises(FieldRunError, match="2 NaN/Inf"):
            fn()
    with pytest.raises(FieldRunError, match="shape"):
        check_result_into("centers", value.T, N, np.empty((N, 3), np.float32))


@pytest.mark.parametrize("n", [1, 7, 1023, 1024, 1025, 5000, 70001])
def test_context_bounds_equal_plain_min_max(n):
    rng = np.random.default_rng(n)
    for xyz in (rng.normal(size=(n, 3)).astype(np.float32) * 50, rng.normal(size=(n, 3)),
                rng.normal(size=(2 * n, 3)).astype(np.float32)[::2]):
        b = context_bounds(xyz)
        assert np.array_equal(b["bbox_min"], xyz.min(axis=0).astype(np.float32))
        assert np.array_equal(b["bbox_max"], xyz.max(axis=0).astype(np.float32))
        assert all(v.dtype == np.float32 and not v.flags.writeable for v in b.values())


def test_result_pool_recycles_only_unreferenced_arrays():
    pool = ResultPool(max_bytes=10 * 4 * 3 * 4)
    a = pool.take((10, 3))
    b = pool.take((10, 3))
    assert not np.shares_memory(a, b)
    part = a[2:5]  # a view of a keeps its memory the caller's
    del a
    c = pool.take((10, 3))
    assert not np.shares_memory(c, part) and not np.shares_memory(c, b)
    free = {x.ctypes.data for x in pool._arrays if not np.shares_memory(x, b)}  # addresses, not references
    del part, c
    d = pool.take((10, 3))  # now a's and c's memory is free again: recycled, not allocated
    assert len(pool._arrays) == 3 and d.ctypes.data in free
    assert pool._bytes <= pool.max_bytes
    big = pool.take((100, 3))  # over the cap: plain memory, not pooled
    assert big.shape == (100, 3) and not any(np.shares_memory(big, x) for x in pool._arrays)
