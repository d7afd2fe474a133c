"""What error text may show: names, never addresses, object reprs, the curated namespace or paths."""

import numpy as np
import pytest

from pvfx_mcp.executor import FieldFailure, compile_field
from pvfx_mcp.executor.messages import clean_message
from pvfx_mcp.executor.namespace import NP, FieldContext, smoothstep

from .conftest import synthetic_points


@pytest.mark.parametrize("raw,want", [
    ("Invalid norm order '<function smoothstep at 0x7f3a2b1c0d60>' for vectors", "Invalid norm order 'smoothstep' for vectors"),
    ("bad <built-in function sin>", "bad sin"),
    ("got <bound method SafeRng.normal of <pvfx_mcp.executor.namespace.SafeRng object at 0x7f00deadbeef>>", "got normal"),
    ("from __array_ufunc__(<ufunc 'clip'>, '__call__', 1)", "from __array_ufunc__(clip, '__call__', 1)"),
    ("'FieldContext' object is not subscriptable", "'ctx' object is not subscriptable"),
    ("'pvfx_mcp.executor.namespace.CuratedNamespace' object", "'np' object"),
    ("<module 'os' from '/usr/lib/python3.11/os.py'>", "a module"),
    ("at /work/wt/exec/pvfx_mcp/executor/runtime.py line 3", "at <path> line 3"),
    ("id 0x7ffd1234abcd", "id 0x..."),
])
def test_clean_message_rewrites_reprs(raw, want):
    assert clean_message(raw) == want


def test_clean_message_drops_the_whole_namespace_and_truncates():
    text = f"operand {NP!r} and namespace(sin=<function np.sin at 0x7f1>, cos=namespace(a=(1, 2))) done"
    assert clean_message(text) == "operand np and np done"
    assert repr(NP) == "np" and repr(NP.linalg) == "np.linalg"
    assert repr(FieldContext(np.zeros((2, 3), np.float32), 4.0, 7)) == "ctx"
    long = clean_message("x" * 5000)
    assert len(long) <= 303 and long.endswith("...")
    assert "0x" not in clean_message(repr(smoothstep))


@pytest.mark.parametrize("body", [
    "k = np.linalg.norm(xyz[:, 0], ord=smoothstep)",
    "k = np.zeros(3, smoothstep)",
    "k = np.zeros(3, np)",
    "k = np.asarray(xyz, ctx)",
    "k = np.clip(xyz, ctx.rng, 1.0)",
    "k = xyz + np.linalg",
    "k = np.reshape(xyz, smoothstep)",
    "k = ctx[0]",
    "k = np.stack(np)",
    "k = float(ctx)",
    "k = len(ctx.rng)",
    "k = seeded_rng(smoothstep)",
    "k = lerp(np, ctx, 0.5)",
])
def test_runtime_errors_never_show_reprs(executor, body):
    xyz, rgb, alpha = synthetic_points(500)
    prog = compile_field(f"def centers(t, xyz, ctx):\n    {body}\n    return xyz.copy()\n")
    with pytest.raises(FieldFailure) as info:
        executor.evaluate(prog, xyz, rgb, alpha, [0.5], 4.0, 7)
    text = str(info.value)
    for bad in ("0x", "<function", "<built-in", "namespace(", "object at", "pvfx_mcp.", "SimpleNamespace",
                "FieldContext", "SafeRng", "sin="):
        assert bad not in text, text
    assert info.value.line == 2 and len(info.value.message) <= 800
