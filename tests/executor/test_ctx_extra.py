"""Extra read-only ctx fields: one registry (contract.CTX_REGISTRY) for the validator, the docs and the worker."""

import numpy as np
import pytest

from pvfx_mcp.errors import InvalidArgument
from pvfx_mcp.executor import FieldExecutor, FieldFailure, FieldRefused, Outcome, compile_field
from pvfx_mcp.executor import contract as C
from pvfx_mcp.executor.namespace import unsafe_ctx_names

from .conftest import synthetic_points

N = 2000


def test_unit_m_reaches_field_code(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def centers(t, xyz, ctx):\n    out = xyz.copy()\n"
                         "    out[:, 2] += 0.10 / ctx.unit_m\n    return out\n")
    [fr] = executor.evaluate(prog, xyz, rgb, alpha, [1.0], 4.0, 7, ctx_extra={"unit_m": 0.25})
    np.testing.assert_allclose(fr["centers"][:, 2], xyz[:, 2] + np.float32(0.4), rtol=1e-6)
    with pytest.raises(FieldFailure) as info:  # not supplied: an error naming the field, not a crash
        executor.evaluate(prog, xyz, rgb, alpha, [1.0], 4.0, 7)
    assert info.value.outcome is Outcome.ERROR and "ctx.unit_m is not available" in info.value.message


def test_a_scope_gives_its_ctx_fields_to_every_evaluate_inside(executor):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def centers(t, xyz, ctx):\n    out = xyz.copy()\n"
                         "    out[:, 2] += 0.10 / ctx.unit_m\n    return out\n")
    with executor.scope("scoped", budget_s=None, ctx_extra={"unit_m": 0.5}):
        [fr] = executor.evaluate(prog, xyz, rgb, alpha, [1.0], 4.0, 7)
        np.testing.assert_allclose(fr["centers"][:, 2], xyz[:, 2] + np.float32(0.2), rtol=1e-6)
        [fr] = executor.evaluate(prog, xyz, rgb, alpha, [1.0], 4.0, 7, ctx_extra={"unit_m": 0.25})  # its own wins
        np.testing.assert_allclose(fr["centers"][:, 2], xyz[:, 2] + np.float32(0.4), rtol=1e-6)
    with pytest.raises(FieldFailure):  # outside the scope it is gone again
        executor.evaluate(prog, xyz, rgb, alpha, [1.0], 4.0, 7)


@pytest.mark.parametrize("extra,msg", [
    ({"speed": 1.0}, "unknown ctx field 'speed'"),
    ({"unit_m": "1"}, "finite number"),
    ({"unit_m": float("nan")}, "finite number"),
    ({"unit_m": True}, "finite number"),
    ({"xyz": np.zeros((N, 3))}, "unknown ctx field 'xyz'"),  # the always-present fields are not extras
])
def test_ctx_extra_is_checked_against_the_registry(executor, extra, msg):
    xyz, rgb, alpha = synthetic_points(N)
    prog = compile_field("def centers(t, xyz, ctx):\n    return xyz.copy()\n")
    with pytest.raises(InvalidArgument, match=msg):
        executor.evaluate(prog, xyz, rgb, alpha, [1.0], 4.0, 7, ctx_extra=extra)


def test_the_registry_feeds_the_validator_and_the_contract():
    assert "unit_m" in C.ctx_names() and "unit_m" not in C.CTX_FIELDS
    compile_field("def centers(t, xyz, ctx):\n    return xyz * ctx.unit_m\n")
    with pytest.raises(FieldRefused) as info:
        compile_field("def centers(t, xyz, ctx):\n    return xyz * ctx.metres\n")
    assert "unit_m" in info.value.message  # the refusal lists the registry's names
    md = C.contract_markdown()
    assert "`ctx.unit_m`" in md and "metres per scene unit" in md
    for name in C.ctx_names():
        assert name in md


def test_registered_names_cannot_open_other_objects():
    assert unsafe_ctx_names(C.ctx_names()) == []
    assert set(unsafe_ctx_names(["base", "data", "ctypes", "tofile", "normal", "_x", "a__b", "sin", "np",
                                 "bit_generator", "real", "mro", "k", "pid"])) == {
        "base", "data", "ctypes", "tofile", "normal", "_x", "a__b", "sin", "np", "bit_generator", "real", "mro"}


@pytest.fixture
def registry_with_arrays(monkeypatch):
    """Two array fields, as a later issue would add them (issue 13's particle pools: per-point ids and weights)."""
    fields = C.CTX_REGISTRY + (
        C.CtxField("weights", "array", "per-point weights", extra=True, dtype="float32", shape=("N",)),
        C.CtxField("ids", "array", "per-point ids", extra=True, dtype="int32", shape=("N",)),
        C.CtxField("anchors", "array", "any number of 3D points", extra=True, dtype="float32", shape=("M", 3)),
        C.CtxField("level", "int", "an integer", extra=True),
    )
    monkeypatch.setattr(C, "CTX_REGISTRY", fields)
    with FieldExecutor(timeout_s=10.0, workers=1) as ex:  # workers started now get this registry
        yield ex


def test_array_fields_travel_read_only_like_the_inputs(registry_with_arrays):
    ex = registry_with_arrays
    xyz, rgb, alpha = synthetic_points(N)
    w = np.linspace(0.0, 1.0, N).astype(np.float32)
    pid = np.arange(N, dtype=np.int64) * 3  # cast to the registered int32
    anchors = np.array([[0.0, 0.0, 1.0], [1.0, 2.0, 3.0]])
    prog = compile_field(
        "def centers(t, xyz, ctx):\n"
        "    out = xyz.copy()\n"
        "    out[:, 0] += ctx.weights\n"
        "    out[:, 1] += ctx.ids % 7\n"
        "    out[:, 2] += ctx.anchors.mean(axis=0)[2] * ctx.level\n"
        "    return out\n")
    extra = {"weights": w, "ids": pid, "anchors": anchors, "level": 2}
    [fr] = ex.evaluate(prog, xyz, rgb, alpha, [0.0], 4.0, 7, ctx_extra=extra)
    np.testing.assert_allclose(fr["centers"][:, 0], xyz[:, 0] + w, rtol=1e-6)
    np.testing.assert_allclose(fr["centers"][:, 1], xyz[:, 1] + (pid % 7), rtol=1e-6)
    np.testing.assert_allclose(fr["centers"][:, 2], xyz[:, 2] + 4.0, rtol=1e-6)
    writer = compile_field("def centers(t, xyz, ctx):\n    w = ctx.weights\n    w[0] = 1.0\n    return xyz.copy()\n")
    with pytest.raises(FieldFailure) as info:
        ex.evaluate(writer, xyz, rgb, alpha, [0.0], 4.0, 7, ctx_extra=extra)
    assert "read-only" in info.value.message
    with pytest.raises(InvalidArgument, match=r"shape \(N,\)"):
        ex.evaluate(prog, xyz, rgb, alpha, [0.0], 4.0, 7, ctx_extra={**extra, "weights": w[:-1]})
    with pytest.raises(InvalidArgument, match=r"shape \(M, 3\)"):
        ex.evaluate(prog, xyz, rgb, alpha, [0.0], 4.0, 7, ctx_extra={**extra, "anchors": anchors[:, :2]})
