"""Runs a compiled field program on arrays and checks the results.

Used inside the worker process (and by tests/benchmarks in-process for
comparison). Every time sample gets a fresh globals dict and a fresh ctx (and
so a fresh rng), which makes a result depend only on (source, t, seed, inputs).
"""

from __future__ import annotations

import re

import numpy as np

from pvfx_mcp.executor import contract as C
from pvfx_mcp.executor.namespace import (FieldContext, FieldRuntimeError, FieldSizeError, base_globals,
                                         context_bounds)
from pvfx_mcp.executor.program import FILENAME, FieldProgram
from pvfx_mcp.executor.outcomes import Outcome

_PATH_RE = re.compile(r"(/[\w.+-]+)+/?")
_SHAPES = {"centers": 3, "colors": 3, "opacities": None}
_INPUT_OF = {"centers": "xyz", "colors": "rgb", "opacities": "alpha"}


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


def _describe(exc: BaseException) -> str:
    text = str(exc)
    text = _PATH_RE.sub("<path>", text)
    if len(text) > 300:
        text = text[:300] + "..."
    name = type(exc).__name__
    if isinstance(exc, ValueError) and "read-only" in text:
        return (f"{name}: {text}. Inputs and ctx arrays are read-only: copy first "
                "(out = xyz.copy(); out[:, 2] += 1.0) or build a new array")
    if isinstance(exc, (NameError, UnboundLocalError)):
        return f"{name}: {text}. Assign a local before reading it"
    if isinstance(exc, RecursionError):
        return f"{name}: {text}. Recursion is not allowed"
    return f"{name}: {text}" if text else name


def classify(exc: BaseException, default_function, t) -> FieldRunError:
    line, func = _user_location(exc.__traceback__)
    if func in (None, "<module>"):
        func = default_function if func is None else "module level"
    if isinstance(exc, FieldSizeError):
        outcome = Outcome.MEMORY
    elif isinstance(exc, MemoryError):
        outcome = Outcome.MEMORY
        msg = "MemoryError: out of memory (the worker allows 3 GiB); use fewer or smaller arrays"
        return FieldRunError(outcome, msg, line, func, t)
    else:
        outcome = Outcome.ERROR
    return FieldRunError(outcome, _describe(exc), line, func, t)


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
    if name == "opacities" and shape == (n, 1):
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


def check_result(name: str, value, n: int, style: str) -> np.ndarray:
    """Type/shape/dtype/finiteness checks, cast to float32, clip colours/opacities."""
    value = _checked_shape(name, value, n)
    out = value.astype(np.float32, copy=False) if value.dtype != np.float32 else value
    _check_finite(name, out)
    if name != "centers":
        out = np.clip(out, 0.0, 1.0)
    return out


_CHUNK_FLOATS = 1 << 17  # 512 KiB: a chunk stays in cache between its copy, check and clip


def check_result_into(name: str, value, n: int, dst: np.ndarray) -> np.ndarray:
    """check_result writing straight into ``dst`` (float32, the output segment): the same values and
    refusals, but cast, copy, check and clip run chunk by chunk while the chunk is in cache, and
    allocate nothing the size of the result."""
    value = _checked_shape(name, value, n)
    clip = name != "centers"
    rows = max(1, _CHUNK_FLOATS // max(1, dst.size // max(1, n)))
    finite = np.empty((min(rows, n),) + dst.shape[1:], dtype=bool)
    for r0 in range(0, n, rows):
        d = dst[r0:r0 + rows]
        np.copyto(d, value[r0:r0 + rows], casting="unsafe")  # the rounding (and overflow to Inf) of astype
        ok = finite[:d.shape[0]]
        np.isfinite(d, out=ok)
        if not ok.all():
            np.copyto(dst, value, casting="unsafe")
            _check_finite(name, dst)  # raises, counting the bad values over the whole result
        if clip:
            np.clip(d, 0.0, 1.0, out=d)
    return dst


def evaluate_frame(program: FieldProgram, inputs: dict, t: float, duration: float, seed: int,
                   functions, bounds=None, out: dict | None = None) -> dict:
    """Runs the requested functions at one t; returns {name: float32 array} (into `out` arrays if given)."""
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
    result = {}
    for name in functions:
        fname = program.entry_names[name]
        fn = g[fname]
        arg = inputs[_INPUT_OF[name]]
        if program.style == "paper":
            if name == "opacities":
                arg = arg.reshape(n, 1)
            args = (t, arg)
        else:
            args = (t, arg, FieldContext(ctx_xyz, duration, seed, bounds))
        try:
            value = fn(*args)
        except FieldRunError:
            raise
        except BaseException as exc:
            raise classify(exc, fname, t) from None
        into = out.get(name) if out is not None else None
        try:
            if into is not None:
                result[name] = check_result_into(name, value, n, into)
            else:
                checked = check_result(name, value, n, program.style)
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


__all__ = ["evaluate_frame", "check_result", "check_result_into", "make_inputs", "FieldRunError", "context_bounds"]
