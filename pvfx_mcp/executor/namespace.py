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

from pvfx_mcp.executor.track_ctx import TRACK_HELPER_FUNCTIONS
from pvfx_mcp.executor import contract as C
from pvfx_mcp.executor.particle_helpers import PARTICLE_HELPERS

_NUMERIC_KINDS = frozenset("biuf")
_DTYPES = {getattr(np, n) for n in C.ALLOWED_DTYPES}


class FieldRuntimeError(Exception):
    """Raised by a runtime guard (range cap, bounded pow, phase chaining)."""


class FieldSizeError(MemoryError):
    """An allocation refused by a size check before it happened."""


def _fmt_count(n: int) -> str:
    if n < 10**15:
        return f"{n:,}"
    return f"{float(n):.2e}" if n < 10**300 else "more than 1e300"


def fmt_bytes(n: int) -> str:
    if n >= 10**15:
        return f"{_fmt_count(n)} bytes"
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n} bytes"


SIZE_ADVICE = ("work per point (arrays of N or (N, 3)), not per pair of points: an (N, 1) against a (1, N) "
               "broadcast, np.broadcast_to or a big size= makes N x N")


def _check_result(name, value):
    if isinstance(value, np.ndarray) and value.dtype.kind not in _NUMERIC_KINDS:
        raise TypeError(f"np.{name} produced an array of dtype {value.dtype}; only numeric arrays are allowed "
                        "(build arrays from numbers and arrays, not other objects)")
    return value


def _is_dtype_like(v) -> bool:
    return isinstance(v, (type, np.dtype))


def _dtype_spec(v) -> bool:
    """A dtype or a sub-array dtype spec such as (np.float64, (4096, 8192))."""
    return _is_dtype_like(v) or (isinstance(v, tuple) and len(v) == 2 and _is_dtype_like(v[0]))


def _check_dtype_value(name, v):
    base = v[0] if isinstance(v, tuple) else v
    if base is None or base in _DTYPES or base in (float, int):
        return
    raise TypeError(f"np.{name}: dtype must be one of np.float32, np.float64, np.int32, np.int64")


def _check_dtype(name, args, kwargs):
    """dtype= and any positional dtype (np.zeros(4, np.float32)). A sub-array dtype (np.float64, (4096, 8192))
    multiplies every element: the size checks count it (see _element_size), the element type must be allowed."""
    if "dtype" in kwargs:
        _check_dtype_value(name, kwargs["dtype"])
    for a in args:
        if _dtype_spec(a):
            _check_dtype_value(name, a)


def _element_size(args, kwargs) -> tuple[int, int]:
    """(values per element, bytes per value) of the requested dtype: a sub-array dtype
    (np.float64, (4096, 8192)) makes every element 4096 x 8192 values."""
    dt = kwargs.get("dtype")
    if dt is None:
        dt = next((a for a in args if _dtype_spec(a)), None)
    if dt is None:
        return 1, 8
    try:
        d = np.dtype(dt)
    except (TypeError, ValueError, OverflowError, MemoryError):
        return 1, 8
    base = d.base if d.shape else d
    return (math.prod(d.shape) if d.shape else 1), base.itemsize


def check_values(what: str, values: int, value_bytes: int = 8, shape=None) -> None:
    """Refuses a request for more than MAX_CONSTRUCTOR_ELEMENTS values or MAX_ARRAY_BYTES, before allocating."""
    nbytes = values * value_bytes
    if values > C.MAX_CONSTRUCTOR_ELEMENTS or nbytes > C.MAX_ARRAY_BYTES:
        shape_txt = f" (shape {tuple(int(s) for s in shape)})" if shape is not None else ""
        raise FieldSizeError(f"{what} asks for {_fmt_count(values)} values ({fmt_bytes(nbytes)}){shape_txt}; one "
                             f"array may hold at most {C.MAX_CONSTRUCTOR_ELEMENTS // 2**20} M values and "
                             f"{C.MAX_ARRAY_BYTES // 2**20} MiB: {SIZE_ADVICE}")


def _wrap(name, fn):
    def curated(*args, **kwargs):
        _check_dtype(name, args, kwargs)
        return _check_result(name, fn(*args, **kwargs))

    curated.__name__ = name
    curated.__qualname__ = f"np.{name}"
    return curated


def _count(shape) -> int:
    if isinstance(shape, (int, np.integer)):
        return max(0, int(shape))
    if isinstance(shape, np.ndarray) and shape.ndim == 0:
        return max(0, int(shape))
    total = 1
    for s in shape:
        total *= max(0, int(s))
    return total


def _sized(name, fn, count_of):
    """A constructor whose output size is known from its arguments: refused before allocating."""
    def curated(*args, **kwargs):
        _check_dtype(name, args, kwargs)
        try:
            n = count_of(*args, **kwargs)
        except (TypeError, ValueError, OverflowError):
            n = 0  # numpy reports the bad argument itself
        per, value_bytes = _element_size(args, kwargs)
        check_values(f"np.{name}", n * per, value_bytes)
        return _check_result(name, fn(*args, **kwargs))

    curated.__name__ = name
    curated.__qualname__ = f"np.{name}"
    return curated


def _shape_count(shape, *a, **k):
    return _count(shape)


def _arange_count(*args, **kwargs):
    a = [x for x in args if not _dtype_spec(x)] + [kwargs[k] for k in ("start", "stop", "step") if k in kwargs]
    if len(a) == 1:
        start, stop, step = 0, a[0], 1
    elif len(a) == 2:
        (start, stop), step = a, 1
    else:
        start, stop, step = a[:3]
    start, stop, step = float(start), float(stop), float(step)
    if step == 0 or not all(math.isfinite(v) for v in (start, stop, step)):
        return 0
    return max(0, math.ceil((stop - start) / step))


def _linspace_count(start, stop, num=50, *a, **k):
    # array endpoints: num values for each element of their broadcast
    per = _count(np.broadcast_shapes(np.shape(start), np.shape(stop)))
    return int(k.get("num", num)) * per


def _broadcast_to(array, shape, *args, **kwargs):
    """A view, not an allocation, but every later use of it costs its full size: capped like an array."""
    try:
        n = _count(shape)
    except (TypeError, ValueError, OverflowError):
        n = 0
    check_values("np.broadcast_to", n, int(getattr(array, "itemsize", 8)), shape=shape if n else None)
    return np.broadcast_to(array, shape, *args, **kwargs)


class CuratedNamespace(SimpleNamespace):
    """`np` for field code: chosen functions and constants (prints as its name, never its contents)."""

    def __repr__(self):
        return self.__dict__.get("_label", "np")


def _build_np() -> CuratedNamespace:
    ns = {}
    counters = {"zeros": _shape_count, "ones": _shape_count, "full": _shape_count,
                "arange": _arange_count, "linspace": _linspace_count}
    for name in C.NP_FUNCTIONS:
        fn = _broadcast_to if name == "broadcast_to" else getattr(np, name)
        ns[name] = _sized(name, fn, counters[name]) if name in counters else _wrap(name, fn)
    for name in C.NP_CONSTANTS:
        ns[name] = getattr(np, name)
    ns["linalg"] = CuratedNamespace(norm=_wrap("linalg.norm", np.linalg.norm), _label="np.linalg")
    return CuratedNamespace(**ns)


NP = _build_np()

_RNG_PARAMS = {"normal": ("loc", "scale"), "uniform": ("low", "high"), "integers": ("low", "high"),
               "random": (), "standard_normal": ()}


class SafeRng:
    """A numpy Generator reduced to the allowlisted draws, each size-checked."""

    __slots__ = ("_gen",)

    def __init__(self, seed):
        object.__setattr__(self, "_gen", np.random.default_rng(seed))

    def __setattr__(self, name, value):
        raise AttributeError("rng is read-only")

    def __repr__(self):
        return "rng"

    def _draw(self, method, args, kwargs, size_pos):
        size = kwargs.get("size", args[size_pos] if len(args) > size_pos else None)
        if size is not None:
            n = _count(size)
        else:  # parameters broadcast against each other: (N, 1) and (1, N) draw N x N values
            params = list(args[:size_pos]) + [kwargs[k] for k in _RNG_PARAMS[method] if k in kwargs]
            n = _count(np.broadcast_shapes(*(np.shape(p) for p in params))) if params else 1
        _check_dtype(f"rng.{method}", (), kwargs)
        check_values(f"rng.{method}", n)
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


_BASE_CTX = tuple(f.name for f in C.CTX_REGISTRY if not f.extra)
_PID_CACHE: dict = {}


def particle_ids(k: int) -> np.ndarray:
    """ctx.pid: a read-only int32 arange(K), shared by the calls of one pool size."""
    ids = _PID_CACHE.get(k)
    if ids is None:
        ids = np.arange(k, dtype=np.int32)
        ids.setflags(write=False)
        _PID_CACHE.clear()
        _PID_CACHE[k] = ids
    return ids


class FieldContext:
    """Read-only ctx: rest-pose bounds, the rest centres, n, duration, seed, a fresh rng, and the extra
    fields (``contract.CTX_REGISTRY`` with extra=True) the caller supplied."""

    __slots__ = _BASE_CTX + ("_extra",)

    def __init__(self, rest_xyz: np.ndarray, duration: float, seed: int, bounds=None, extra=None, rgb=None,
                 particles: int = 0):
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
        put("_extra", dict(extra or {}))
        put("k", int(particles))
        put("pid", particle_ids(int(particles)))
        if rgb is not None:  # else unset: reading it is the clear error below
            put("rgb", rgb)

    def __getattr__(self, name):  # only for names that are not set: the extra fields (and rgb)
        extra = object.__getattribute__(self, "_extra")
        if name in extra:
            return extra[name]
        if name == "rgb":
            raise AttributeError("ctx.rgb is only available in colors() and the particle functions; use the "
                                 "rgb argument of colors()")
        if name in C.ctx_extra_fields():
            field = C.ctx_extra_fields()[name]
            raise AttributeError(f"ctx.{name} is not available in this call ({field.doc}); {field.missing}")
        raise AttributeError(f"ctx has no field {name}")

    def __setattr__(self, name, value):
        raise AttributeError("ctx is read-only")

    def __delattr__(self, name):
        raise AttributeError("ctx is read-only")

    def __repr__(self):
        return "ctx"


# Types whose attributes field code can reach: a ctx name equal to one of theirs would open it.
_ATTRIBUTE_BEARERS = (np.ndarray, np.generic, np.float32, np.int64, np.dtype, np.random.Generator, SafeRng,
                      type(lambda: 0), type(len), int, float, bool, tuple, list, range, slice, type, object,
                      CuratedNamespace)


def unsafe_ctx_names(names) -> list[str]:
    """Registry names that would widen the language beyond ctx (attributes of reachable objects)."""
    bad = []
    for name in names:
        if (not name.isidentifier() or name.startswith("_") or "__" in name or name in C.NP_NAMES
                or name in C.PREBOUND or (name not in C.ARRAY_ATTRS
                                           and any(hasattr(t, name) for t in _ATTRIBUTE_BEARERS))):
            bad.append(name)
    return bad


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
    d = b - a
    # (a weight given as a list, or anything else numpy converts itself, takes the formula)
    if isinstance(d, np.ndarray) and isinstance(w, (int, float, np.generic, np.ndarray)) and \
            np.result_type(d, w) == d.dtype and np.broadcast_shapes(d.shape, np.shape(w)) == d.shape:
        # The same sums in place: one new array, not three (a 3M-colour fade spent a third of its
        # sample's time in lerp, most of it making and filling the temporaries).
        d *= w
        d += a
        return d
    return a + d * w


def ease_in_out(x):
    """Cubic in-out of clamp(x, 0, 1)."""
    if np.ndim(x) == 0:
        k = min(max(float(x), 0.0), 1.0)
        return 4.0 * k * k * k if k < 0.5 else 1.0 - (-2.0 * k + 2.0) ** 3 / 2.0
    k = np.clip(x, 0.0, 1.0)
    return np.where(k < 0.5, 4.0 * k * k * k, 1.0 - (-2.0 * k + 2.0) ** 3 / 2.0)


HELPER_FUNCTIONS = {"smoothstep": smoothstep, "lerp": lerp, "ease_in_out": ease_in_out,
                    "clamp01": clamp01, "seeded_rng": seeded_rng}
HELPER_FUNCTIONS.update(TRACK_HELPER_FUNCTIONS)  # reading other tracks (ctx.track_*)
HELPER_FUNCTIONS.update(PARTICLE_HELPERS)  # particles and contact
assert set(HELPER_FUNCTIONS) == set(C.HELPERS), "contract.HELPERS and the namespace disagree"


# ---- builtins ------------------------------------------------------------

def capped_range(*args):
    """range() of at most MAX_RANGE_ITEMS items (its length computed exactly, even for 10**24)."""
    try:
        r = range(*args)
    except OverflowError:
        raise FieldRuntimeError("range() arguments are too large; loop over at most "
                                f"{C.MAX_RANGE_ITEMS} items") from None
    count = max(0, -((r.start - r.stop) // r.step)) if r.step > 0 else max(0, -((r.stop - r.start) // -r.step))
    if count > C.MAX_RANGE_ITEMS:
        raise FieldRuntimeError(f"range() of {_fmt_count(count)} items; at most {C.MAX_RANGE_ITEMS} are allowed "
                                "(vectorise with numpy instead of looping)")
    return r


def bounded_pow(a, b):
    """`a ** b` with a bound on Python integer results (numpy and floats pass through)."""
    if type(a) is int and type(b) is int:
        if abs(b) > C.MAX_POW_EXPONENT and abs(a) > 1:
            raise FieldRuntimeError(f"integer power with exponent {_fmt_count(abs(b))} (at most "
                                    f"{C.MAX_POW_EXPONENT}); use floats (e.g. 10.0 ** x) for large values")
        if b > 0 and abs(a) > 1 and abs(a).bit_length() * b > C.MAX_POW_RESULT_BITS:
            raise FieldRuntimeError(f"integer power result over {C.MAX_POW_RESULT_BITS} bits; use floats "
                                    "(e.g. 10.0 ** x)")
    return a ** b


def _check_mul(a, b) -> None:
    """Python-level `*` whose result can outgrow its operands: integer products and list repetition."""
    ta, tb = type(a), type(b)
    if ta is int and tb is int:
        if a and b and a.bit_length() + b.bit_length() > C.MAX_INT_BITS:
            raise FieldRuntimeError(f"integer product over {C.MAX_INT_BITS} bits; use floats (1e20, not 10**20) "
                                    "and keep numbers near the scene's scale")
        return
    for seq, times in ((a, b), (b, a)):
        if type(seq) in (list, tuple) and type(times) in (int, bool):
            if len(seq) * max(times, 0) > C.MAX_SEQUENCE_ITEMS:
                raise FieldSizeError(f"a list repeated {_fmt_count(times)} times makes "
                                     f"{_fmt_count(len(seq) * times)} items; at most "
                                     f"{C.MAX_SEQUENCE_ITEMS // 2**20} M are allowed: build arrays with "
                                     "np.zeros/np.full/np.broadcast_to, per point rather than per pair")


def bounded_mul(a, b):
    """`a * b` (the validator rewrites every `*` to this)."""
    if type(a) is not np.ndarray and type(b) is not np.ndarray:  # arrays: the allocation caps apply
        _check_mul(a, b)
    return a * b


def bounded_imul(a, b):
    """`a *= b` on a name: in place where the type does it in place (arrays, lists), like Python."""
    if type(a) is not np.ndarray:
        _check_mul(a, b)
    a *= b
    return a


def _numpy_only_import(name, globals=None, locals=None, fromlist=(), level=0):
    # numpy C code sometimes imports lazily through the caller's builtins.
    if level == 0 and (name == "numpy" or name.startswith("numpy.")) and name in sys.modules:
        return sys.modules[name if fromlist else name.partition(".")[0]]
    raise ImportError("imports are not available to field code")


SAFE_BUILTINS = {"range": capped_range, "len": len, "abs": abs, "min": min, "max": max,
                 "float": float, "int": int, "round": round, "__import__": _numpy_only_import}

# Names the validator's rewrite calls (field code cannot name them: they start with `_`).
POW_NAME = "__pvfx_pow__"
MUL_NAME = "__pvfx_mul__"
IMUL_NAME = "__pvfx_imul__"
SLICE_NAME = "__pvfx_slice__"
_REWRITE_TARGETS = {POW_NAME: bounded_pow, MUL_NAME: bounded_mul, IMUL_NAME: bounded_imul, SLICE_NAME: slice}


def base_globals() -> dict:
    """A fresh globals dict for one execution of a field program."""
    g = {"__builtins__": SAFE_BUILTINS, "__name__": "field", "np": NP, **_REWRITE_TARGETS}
    g.update(HELPER_FUNCTIONS)
    return g


_bad = unsafe_ctx_names(C.ctx_names())
if _bad:  # a developer error: refuse to run with a ctx name that opens other objects' attributes
    raise RuntimeError(f"contract.CTX_REGISTRY: unsafe ctx field names {_bad}")
