"""Runs a compiled field program on arrays and checks the results.

Used inside the worker process (and by tests/benchmarks in-process for
comparison). Every time sample gets a fresh globals dict and a fresh ctx (and
so a fresh rng), which makes a result depend only on (source, t, seed, inputs).
"""

from __future__ import annotations

import numpy as np

from pvfx_mcp.executor import alloc_guard
from pvfx_mcp.executor import contract as C
from pvfx_mcp.executor.messages import clean_message
from pvfx_mcp.executor.namespace import (SIZE_ADVICE, FieldContext, FieldRuntimeError, FieldSizeError,
                                         base_globals, context_bounds, fmt_bytes)
from pvfx_mcp.executor.program import FILENAME, FieldProgram
from pvfx_mcp.executor.outcomes import Outcome

_SHAPES = {"centers": 3, "colors": 3, "opacities": None,
           "particle_centers": 3, "particle_colors": 3, "particle_opacities": None, "particle_sizes": None}
_INPUT_OF = {"centers": "xyz", "colors": "rgb", "opacities": "alpha"}
_POSITIONS = ("centers", "particle_centers")


def _value_range(name: str, limit) -> tuple[float, float] | None:
    """The clip range of a result: colours, opacities [0, 1]; particle sizes [0, R]; centres: none."""
    if name in _POSITIONS:
        return None
    if name == "particle_sizes":
        return 0.0, (limit[0] if limit is not None else _F32_MAX_SIZE)
    return 0.0, 1.0


_F32_MAX_SIZE = 1e30


class FieldRunError(Exception):
    """A classified failure inside one evaluation (outcome, message, line, function, t)."""

    def __init__(self, outcome, message, line=None, function=None, t=None):
        super().__init__(message)
        self.outcome, self.message, self.line, self.function, self.t = outcome, message, line, function, t


def _user_location(tb):
    line = func = None
    while tb is not None:
        code = tb.tb_frame.f_code
        if code.co_filename == FILENAME:
            line, func = tb.tb_lineno, code.co_name
        tb = tb.tb_next
    return line, func


_OVERFLOW_HINTS = (
    ("to float", "a Python integer is too large for a float (over about 1.8e308)"),
    ("infinity to integer", "int() or round() of an infinite value"),
    ("out of bounds for", "a Python integer does not fit the array's integer type (int64: about 9.2e18)"),
    ("too large to convert", "an integer is too large for numpy or for an index (int64: about 9.2e18)"),
    ("out of range", "a float operation overflowed (over about 1.8e308)"),
)
_OVERFLOW_ADVICE = "compute with floats (1e20, not 10**20) and keep values near the scene's scale"


def _describe(exc: BaseException) -> str:
    text = clean_message(str(exc))
    name = type(exc).__name__
    if isinstance(exc, ValueError) and "read-only" in text:
        return (f"{name}: {text}. Inputs and ctx arrays are read-only: copy first "
                "(out = xyz.copy(); out[:, 2] += 1.0) or build a new array")
    if isinstance(exc, (NameError, UnboundLocalError)):
        return f"{name}: {text}. Assign a local before reading it"
    if isinstance(exc, RecursionError):
        return f"{name}: {text}. Recursion is not allowed"
    if isinstance(exc, OverflowError):
        what = next((h for key, h in _OVERFLOW_HINTS if key in text), "a number is too large for its type")
        return f"OverflowError: {what}; {_OVERFLOW_ADVICE}"
    if isinstance(exc, FieldRuntimeError):
        return text
    return f"{name}: {text}" if text else name


def memory_message(exc: MemoryError) -> str:
    """The cap that refused (with the array's shape when numpy gave it), or the address-space limit."""
    refusal = alloc_guard.take_refusal()
    shape, dtype = getattr(exc, "shape", None), getattr(exc, "dtype", None)
    what = "an array"
    if shape is not None and dtype is not None:
        what = f"an array of shape {tuple(int(s) for s in shape)} {np.dtype(dtype).name}"
    if refusal is not None:
        nbytes, kind, live = refusal
        if kind == "array":
            return (f"{what} needs {fmt_bytes(nbytes)}; one array may hold at most {C.MAX_ARRAY_BYTES // 2**20} MiB "
                    f"(64 M float64 values): {SIZE_ADVICE}")
        return (f"{what} needs {fmt_bytes(nbytes)} while the field already holds {fmt_bytes(live or 0)}; all "
                f"arrays alive at once may hold at most {C.MAX_LIVE_BYTES // 2**30} GiB: drop big temporaries "
                f"and {SIZE_ADVICE}")
    return f"out of memory (the worker allows 3 GiB of address space); use fewer or smaller arrays: {SIZE_ADVICE}"


def classify(exc: BaseException, default_function, t) -> FieldRunError:
    line, func = _user_location(exc.__traceback__)
    if func in (None, "<module>"):
        func = default_function if func is None else "module level"
    if isinstance(exc, FieldSizeError):
        alloc_guard.take_refusal()
        return FieldRunError(Outcome.MEMORY, clean_message(str(exc), limit=600), line, func, t)
    if isinstance(exc, MemoryError):
        return FieldRunError(Outcome.MEMORY, f"MemoryError: {memory_message(exc)}", line, func, t)
    return FieldRunError(Outcome.ERROR, _describe(exc), line, func, t)


def _guard_chain(fn, name):
    """Paper-style phase chaining: self-calls at strictly earlier t, bounded depth."""
    stack: list = []

    def chained(t, values):
        try:
            tf = float(t)
        except (TypeError, ValueError):
            raise FieldRuntimeError(f"{name}(t, ...) needs a number for t") from None
        if stack:
            if not tf < stack[-1]:
                raise FieldRuntimeError(f"{name} may call itself only at an earlier time "
                                        f"(called at t={tf:g} from t={stack[-1]:g})")
            if len(stack) > C.MAX_SELF_CALL_DEPTH:
                raise FieldRuntimeError(f"{name} self-calls nested more than {C.MAX_SELF_CALL_DEPTH} deep")
        stack.append(tf)
        try:
            return fn(t, values)
        finally:
            stack.pop()

    return chained


def _checked_shape(name: str, value, n: int):
    """Type/shape/dtype checks; returns the value (an (N, 1) opacity reshaped to (N,))."""
    if type(value) is not np.ndarray:
        raise FieldRunError(Outcome.REJECT, f"{name} returned {type(value).__name__}, not a numpy array; "
                            "return an array (e.g. np.stack([...], axis=1) instead of a list)", function=name)
    want = (n, 3) if _SHAPES[name] == 3 else (n,)
    shape = value.shape
    if _SHAPES[name] is None and shape == (n, 1):
        value = value.reshape(n)
        shape = value.shape
    if shape != want:
        hint = " (transposed? use .T or axis=1 in np.stack)" if shape == want[::-1] else ""
        raise FieldRunError(Outcome.REJECT, f"{name} returned shape {shape}; it must be exactly {want}{hint}",
                            function=name)
    if value.dtype.kind not in "biuf":
        raise FieldRunError(Outcome.REJECT, f"{name} returned dtype {value.dtype}; it must be a real number dtype",
                            function=name)
    return value


def _check_finite(name: str, out: np.ndarray) -> None:
    """On the float32 values, so float64 results beyond float32 (now Inf) are refused too."""
    if not np.isfinite(out).all():
        bad = int(np.count_nonzero(~np.isfinite(out)))
        raise FieldRunError(Outcome.REJECT, f"{name} returned {bad:,} NaN/Inf values (or values beyond float32); "
                            "guard divisions (+ 1e-6) and clip", function=name)


def center_limit(bounds: dict) -> tuple[float, float, float]:
    """(R, lowest, highest) allowed centre coordinate: ctx.center -/+ MAX_CENTER_SPAN x R, R the largest of
    the rest extent, |ctx.center| and 1 scene unit (see the contract)."""
    center = np.asarray(bounds["center"], np.float64)
    r = max(float(np.max(bounds["extent"])), float(np.max(np.abs(center))), 1.0)
    span = C.MAX_CENTER_SPAN * r
    return r, float(center.min() - span), float(center.max() + span)


def _check_span(name: str, d: np.ndarray, limit) -> None:
    if limit is None or name not in _POSITIONS or not d.size:
        return
    r, lo, hi = limit
    if d.min() < lo or d.max() > hi:
        far = float(max(lo - d.min(), d.max() - hi, 0.0)) + C.MAX_CENTER_SPAN * r
        raise FieldRunError(Outcome.REJECT, f"{name} returned a point about {far:.3g} scene units from ctx.center; "
                            f"centres must stay within {C.MAX_CENTER_SPAN:,.0f} x R = {C.MAX_CENTER_SPAN * r:.3g} of "
                            f"it (R = {r:.3g}: the rest extent, |ctx.center| or 1 unit): anything farther is off "
                            "every view. Scale motion with ctx.extent and clip it (np.clip); watch for integer "
                            "overflow (astype(np.int64) of huge values)", function=name)


def check_result(name: str, value, n: int, style: str, limit=None) -> np.ndarray:
    """Type/shape/dtype/finiteness checks (and the centre span, given ``limit`` from center_limit), cast to
    float32, clip colours/opacities."""
    value = _checked_shape(name, value, n)
    out = value.astype(np.float32, copy=False) if value.dtype != np.float32 else value
    _check_finite(name, out)
    _check_span(name, out, limit)
    rng = _value_range(name, limit)
    if rng is not None:
        out = np.clip(out, *rng)
    return out


_CHUNK_FLOATS = 1 << 17  # 512 KiB: a chunk stays in cache between its copy, check and clip


_F32_MAX = float(np.finfo(np.float32).max)


def check_result_into(name: str, value, n: int, dst: np.ndarray, limit=None) -> np.ndarray:
    """check_result writing straight into ``dst`` (float32, the output segment): the same values and
    refusals, but cast, copy, check and clip run chunk by chunk while the chunk is in cache, and
    allocate nothing the size of the result. One min and one max per chunk check finiteness (NaN and
    Inf fall outside any finite range) and the centre span together."""
    value = _checked_shape(name, value, n)
    clip = _value_range(name, limit)
    lo, hi = (limit[1], limit[2]) if limit is not None and name in _POSITIONS else (-_F32_MAX, _F32_MAX)
    rows = max(1, _CHUNK_FLOATS // max(1, dst.size // max(1, n)))
    for r0 in range(0, n, rows):
        d = dst[r0:r0 + rows]
        np.copyto(d, value[r0:r0 + rows], casting="unsafe")  # the rounding (and overflow to Inf) of astype
        if not (lo <= float(d.min()) and float(d.max()) <= hi):
            if not np.isfinite(d).all():
                np.copyto(dst, value, casting="unsafe")
                _check_finite(name, dst)  # raises, counting the bad values over the whole result
            _check_span(name, d, limit)  # raises
        if clip is not None:
            np.clip(d, clip[0], clip[1], out=d)
    return dst


def evaluate_frame(program: FieldProgram, inputs: dict, t: float, duration: float, seed: int,
                   functions, bounds=None, out: dict | None = None, ctx_extra: dict | None = None) -> dict:
    """Runs the requested functions at one t; returns {name: float32 array} (into `out` arrays if given).
    ``ctx_extra``: the extra ctx fields (already checked against the registry), read-only."""
    g = base_globals()
    try:
        exec(program.code, g)
    except BaseException as exc:  # module-level constants raised
        raise classify(exc, "module level", t) from None
    if program.style == "paper":
        for fname in program.entry_names.values():  # self-calls go through the guard too
            g[fname] = _guard_chain(g[fname], fname)
    ctx_xyz = inputs["ctx_xyz"]
    n = int(ctx_xyz.shape[0])
    if bounds is None:
        bounds = context_bounds(ctx_xyz)
    limit = center_limit(bounds)
    result = {}
    k = int(getattr(program, "particles", 0))
    for name in functions:
        fname = program.entry_names[name]
        fn = g[fname]
        count = k if name in C.PARTICLE_FUNCTIONS else n
        if name in C.PARTICLE_FUNCTIONS:
            args = (t, FieldContext(ctx_xyz, duration, seed, bounds, ctx_extra, rgb=inputs.get("rgb"), particles=k))
        elif program.style == "paper":
            arg = inputs[_INPUT_OF[name]]
            if name == "opacities":
                arg = arg.reshape(n, 1)
            args = (t, arg)
        else:
            arg = inputs[_INPUT_OF[name]]
            args = (t, arg, FieldContext(ctx_xyz, duration, seed, bounds, ctx_extra,
                                         rgb=inputs.get("rgb") if name == "colors" else None, particles=k))
        try:
            value = fn(*args)
        except FieldRunError:
            raise
        except BaseException as exc:
            raise classify(exc, fname, t) from None
        into = out.get(name) if out is not None else None
        try:
            if into is not None:
                result[name] = check_result_into(name, value, count, into, limit)
            else:
                checked = check_result(name, value, count, program.style, limit)
                result[name] = checked if checked is not value else checked.copy()
        except FieldRunError as e:
            e.function, e.t = fname, t
            raise
        except MemoryError:
            raise FieldRunError(Outcome.MEMORY, "MemoryError while checking the result", None, fname, t) from None
    return result


def make_inputs(xyz, rgb, alpha, ctx_xyz=None) -> dict:
    """Read-only float32 views for in-process use (tests, benchmarks)."""
    def ro(a, shape_tail):
        a = np.ascontiguousarray(a, dtype=np.float32)
        a = a.view()
        a.setflags(write=False)
        return a

    xyz = ro(xyz, 3)
    inp = {"xyz": xyz, "rgb": ro(rgb, 3), "alpha": ro(np.asarray(alpha).reshape(-1), 0)}
    inp["ctx_xyz"] = xyz if ctx_xyz is None else ro(ctx_xyz, 3)
    return inp


__all__ = ["evaluate_frame", "check_result", "check_result_into", "center_limit", "make_inputs", "FieldRunError",
           "context_bounds"]
