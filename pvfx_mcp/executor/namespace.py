"""The curated names user code runs with: `np`, helpers, builtins, ctx, rng.

Built from numpy but never exposing the module, a dispatcher or a
Generator's internals: every value is a wrapper whose only reachable
attributes are the allowlisted ones (``contract.py``). Wrappers also refuse
object/str dtypes (numpy object loops call element methods from C) and
oversized constructor/rng requests before any allocation.
"""

from __future__ import annotations

import math
import sys
from types import SimpleNamespace

import numpy as np

from pvfx_mcp.executor import contract as C

_NUMERIC_KINDS = frozenset("biuf")
_DTYPES = {getattr(np, n) for n in C.ALLOWED_DTYPES}


class FieldRuntimeError(Exception):
    """Raised by a runtime guard (range cap, bounded pow, phase chaining)."""


class FieldSizeError(MemoryError):
    """An allocation refused by a size check before it happened."""


def _check_result(name, value):
    if isinstance(value, np.ndarray) and value.dtype.kind not in _NUMERIC_KINDS:
        raise TypeError(f"np.{name} produced a {value.dtype} array; only numeric arrays are allowed "
                        "(build arrays from numbers and arrays, not other objects)")
    return value


def _check_dtype(name, kwargs):
    dt = kwargs.get("dtype")
    if dt is not None and dt not in _DTYPES:
        raise TypeError(f"np.{name}: dtype must be one of np.float32, np.float64, np.int32, np.int64")


def _wrap(name, fn):
    def curated(*args, **kwargs):
        _check_dtype(name, kwargs)
        return _check_result(name, fn(*args, **kwargs))

    curated.__name__ = name
    curated.__qualname__ = f"np.{name}"
    return curated


def _count(shape) -> int:
    if isinstance(shape, (int, np.integer)):
        return int(shape)
    total = 1
    for s in shape:
        total *= int(s)
    return total


def _sized(name, fn, count_of):
    def curated(*args, **kwargs):
        _check_dtype(name, kwargs)
        n = count_of(*args, **kwargs)
        if n > C.MAX_CONSTRUCTOR_ELEMENTS:
            raise FieldSizeError(f"np.{name} asked for {n:,} elements; at most "
                                 f"{C.MAX_CONSTRUCTOR_ELEMENTS:,} are allowed")
        return _check_result(name, fn(*args, **kwargs))

    curated.__name__ = name
    curated.__qualname__ = f"np.{name}"
    return curated


def _shape_count(shape, *a, **k):
    return _count(shape)


def _arange_count(*args, **kwargs):
    a = list(args) + [kwargs[k] for k in ("start", "stop", "step") if k in kwargs]
    if len(a) == 1:
        start, stop, step = 0, a[0], 1
    elif len(a) == 2:
        (start, stop), step = a, 1
    else:
        start, stop, step = a[:3]
    if step == 0:
        return 0
    return max(0, math.ceil((float(stop) - float(start)) / float(step)))


def _linspace_count(start, stop, num=50, *a, **k):
    return int(k.get("num", num))


def _build_np() -> SimpleNamespace:
    ns = {}
    counters = {"zeros": _shape_count, "ones": _shape_count, "full": _shape_count,
                "arange": _arange_count, "linspace": _linspace_count}
    for name in C.NP_FUNCTIONS:
        fn = getattr(np, name)
        ns[name] = _sized(name, fn, counters[name]) if name in counters else _wrap(name, fn)
    for name in C.NP_CONSTANTS:
        ns[name] = getattr(np, name)
    ns["linalg"] = SimpleNamespace(norm=_wrap("linalg.norm", np.linalg.norm))
    return SimpleNamespace(**ns)


NP = _build_np()


class SafeRng:
    """A numpy Generator reduced to the allowlisted draws, each size-checked."""

    __slots__ = ("_gen",)

    def __init__(self, seed):
        object.__setattr__(self, "_gen", np.random.default_rng(seed))

    def __setattr__(self, name, value):
        raise AttributeError("rng is read-only")

    def _draw(self, method, args, kwargs, size_pos):
        size = kwargs.get("size", args[size_pos] if len(args) > size_pos else None)
        if size is not None and _count(size) > C.MAX_CONSTRUCTOR_ELEMENTS:
            raise FieldSizeError(f"rng.{method} asked for {_count(size):,} samples; at most "
                                 f"{C.MAX_CONSTRUCTOR_ELEMENTS:,} are allowed")
        _check_dtype(f"rng.{method}", kwargs)
        return getattr(self._gen, method)(*args, **kwargs)

    def normal(self, *args, **kwargs):
        return self._draw("normal", args, kwargs, 2)

    def uniform(self, *args, **kwargs):
        return self._draw("uniform", args, kwargs, 2)

    def random(self, *args, **kwargs):
        return self._draw("random", args, kwargs, 0)

    def standard_normal(self, *args, **kwargs):
        return self._draw("standard_normal", args, kwargs, 0)

    def integers(self, *args, **kwargs):
        return self._draw("integers", args, kwargs, 2)


def seeded_rng(key):
    """A Generator deterministic in the integer key."""
    return SafeRng(abs(int(key)))


class FieldContext:
    """Read-only ctx: rest-pose bounds, the rest centres, n, duration, seed and a fresh rng."""

    __slots__ = C.CTX_FIELDS

    def __init__(self, rest_xyz: np.ndarray, duration: float, seed: int, bounds=None):
        def put(k, v):
            object.__setattr__(self, k, v)

        if bounds is None:
            bounds = context_bounds(rest_xyz)
        for k, v in bounds.items():
            put(k, v)
        put("xyz", rest_xyz)
        put("n", int(rest_xyz.shape[0]))
        put("duration", float(duration))
        put("seed", int(seed))
        put("rng", SafeRng(int(seed)))

    def __setattr__(self, name, value):
        raise AttributeError("ctx is read-only")

    def __delattr__(self, name):
        raise AttributeError("ctx is read-only")


_WIDE_ROWS = 1024


def _column_reduce(ufunc, xyz: np.ndarray) -> np.ndarray:
    """ufunc.reduce over axis 0 of an (N, 3) array, exactly, ~50x faster than xyz.min(axis=0) at 1M
    (a 3-wide inner loop does not vectorise: fold rows 1024 at a time into 3072-wide rows first)."""
    n = xyz.shape[0]
    m = (n // _WIDE_ROWS) * _WIDE_ROWS if xyz.flags.c_contiguous else 0
    if not m:
        return ufunc.reduce(xyz, axis=0)
    folded = ufunc.reduce(xyz[:m].reshape(-1, 3 * _WIDE_ROWS), axis=0).reshape(_WIDE_ROWS, 3)
    acc = ufunc.reduce(folded, axis=0)
    return ufunc(acc, ufunc.reduce(xyz[m:], axis=0)) if m < n else acc


def context_bounds(rest_xyz: np.ndarray) -> dict:
    if rest_xyz.shape[0]:
        lo = _column_reduce(np.minimum, rest_xyz).astype(np.float32)
        hi = _column_reduce(np.maximum, rest_xyz).astype(np.float32)
    else:
        lo = hi = np.zeros(3, np.float32)
    out = {"bbox_min": lo, "bbox_max": hi, "center": ((lo + hi) / 2).astype(np.float32),
           "extent": (hi - lo).astype(np.float32)}
    for v in out.values():
        v.setflags(write=False)
    return out


# ---- helpers -------------------------------------------------------------

def clamp01(x):
    if isinstance(x, np.ndarray):
        return np.clip(x, 0.0, 1.0)
    return min(max(float(x), 0.0), 1.0) if np.ndim(x) == 0 else np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)


def smoothstep(e0, e1, x):
    """3k^2 - 2k^3 of k = clamp((x - e0) / (e1 - e0)); a float for a scalar x."""
    d = e1 - e0
    if np.ndim(x) == 0 and np.ndim(e0) == 0 and np.ndim(e1) == 0:
        k = 1.0 if float(d) == 0.0 and float(x) >= float(e1) else (
            0.0 if float(d) == 0.0 else (float(x) - float(e0)) / float(d))
        k = min(max(k, 0.0), 1.0)
        return k * k * (3.0 - 2.0 * k)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.clip((np.asarray(x) - e0) / np.where(np.asarray(d) == 0, 1e-12, d), 0.0, 1.0)
    return k * k * (3.0 - 2.0 * k)


def lerp(a, b, w):
    """a + (b - a) * w; b may be a 3-item list (a constant colour)."""
    if isinstance(b, (list, tuple)):
        b = np.asarray(b, dtype=np.float32)
        if b.dtype.kind not in _NUMERIC_KINDS:
            raise TypeError("lerp: b must be numbers")
    if isinstance(a, (list, tuple)):
        a = np.asarray(a, dtype=np.float32)
    return a + (b - a) * w


def ease_in_out(x):
    """Cubic in-out of clamp(x, 0, 1)."""
    if np.ndim(x) == 0:
        k = min(max(float(x), 0.0), 1.0)
        return 4.0 * k * k * k if k < 0.5 else 1.0 - (-2.0 * k + 2.0) ** 3 / 2.0
    k = np.clip(x, 0.0, 1.0)
    return np.where(k < 0.5, 4.0 * k * k * k, 1.0 - (-2.0 * k + 2.0) ** 3 / 2.0)


HELPER_FUNCTIONS = {"smoothstep": smoothstep, "lerp": lerp, "ease_in_out": ease_in_out,
                    "clamp01": clamp01, "seeded_rng": seeded_rng}


# ---- builtins ------------------------------------------------------------

def capped_range(*args):
    r = range(*args)
    if len(r) > C.MAX_RANGE_ITEMS:
        raise FieldRuntimeError(f"range() of {len(r):,} items; at most {C.MAX_RANGE_ITEMS} are allowed "
                                "(vectorise with numpy instead of looping)")
    return r


def bounded_pow(a, b):
    """`a ** b` with a bound on Python integer results (numpy and floats pass through)."""
    if isinstance(a, int) and isinstance(b, int) and not isinstance(a, bool):
        if abs(b) > C.MAX_POW_EXPONENT and abs(a) > 1:
            raise FieldRuntimeError(f"integer power with exponent {b} (at most {C.MAX_POW_EXPONENT}); "
                                    "use floats (e.g. 10.0 ** x) for large values")
        if b > 0 and abs(a) > 1 and abs(a).bit_length() * b > C.MAX_POW_RESULT_BITS:
            raise FieldRuntimeError(f"integer power result over {C.MAX_POW_RESULT_BITS} bits; use floats")
    return a ** b


def _numpy_only_import(name, globals=None, locals=None, fromlist=(), level=0):
    # numpy C code sometimes imports lazily through the caller's builtins.
    if level == 0 and (name == "numpy" or name.startswith("numpy.")) and name in sys.modules:
        return sys.modules[name if fromlist else name.partition(".")[0]]
    raise ImportError("imports are not available to field code")


SAFE_BUILTINS = {"range": capped_range, "len": len, "abs": abs, "min": min, "max": max,
                 "float": float, "int": int, "round": round, "__import__": _numpy_only_import}

POW_NAME = "__pvfx_pow__"


def base_globals() -> dict:
    """A fresh globals dict for one execution of a field program."""
    g = {"__builtins__": SAFE_BUILTINS, "__name__": "field", "np": NP, POW_NAME: bounded_pow}
    g.update(HELPER_FUNCTIONS)
    return g
