"""Validator rules: refusals carry the rule, the place and what to write instead."""

import pytest

from pvfx_mcp.executor import FieldRefused, compile_field
from pvfx_mcp.executor.contract import CONTRACT_MARKDOWN, NP_FUNCTIONS


def refused(src):
    with pytest.raises(FieldRefused) as info:
        compile_field(src)
    return info.value


def test_import_message_names_the_namespace():
    e = refused("import numpy as np\ndef centers(t, xyz, ctx):\n    return xyz\n")
    assert e.line == 1 and e.col == 1 and e.rule == "module"
    assert "np.sin" in e.message and "already bound" in e.message


def test_attribute_message_lists_allowed_attributes():
    e = refused("def centers(t, xyz, ctx):\n    out = xyz.copy()\n    out.tofile(1)\n    return out\n")
    assert (e.line, e.col, e.rule) == (3, 5, "attribute")
    assert "tofile" in e.message and "copy" in e.message and "reshape" in e.message


@pytest.mark.parametrize("body,rule", [
    ("x = xyz.__class__", "underscore"),
    ("x = xyz._data", "underscore"),
    ("x = getattr(xyz, 1)", "call"),
    ("x = 1 << 5", "operator"),
    ("x = [k for k in range(3)]", "expression"),
    ("x = np.load", "attribute"),
    ("x = np.linalg.inv(xyz)", "attribute"),
    ("x = np.zeros(3, dtype=float)", "dtype"),
    ("x = xyz.sum(where=1)", "keyword"),
    ("x = 10 ** 13 + 10000000000000", "constant"),
    ("x = 1j", "constant"),
    ("np = 1", "reserved"),
    ("x = undefined_name", "name"),
    ("x = (lambda: 1)", "expression"),
    ("for k in [1, 2]:\n        pass", "loops"),
    ("while t:\n        pass", "statement"),
    ("xyz.flags = 1", "attribute-store"),
    ("x = 2\n    x **= 3", "statement"),
])
def test_refusals(body, rule):
    e = refused(f"def centers(t, xyz, ctx):\n    {body}\n    return xyz\n")
    assert e.rule == rule, e
    assert e.line is not None


def test_fullwidth_identifiers_are_refused_before_nfkc_folding():
    e = refused("def centers(t, xyz, ctx):\n    k = ｅｖａｌ\n    return xyz\n".encode())
    assert e.rule == "characters" and e.line == 2


def test_coding_cookie_and_bad_utf8():
    assert refused(b"# -*- coding: utf-7 -*-\ndef centers(t, xyz, ctx):\n    return xyz\n").rule == "encoding"
    assert refused(b"def centers(t, xyz, ctx):\n    return xyz \xff\n").rule == "encoding"


def test_recursion_rules():
    assert refused("def a(x):\n    return b(x)\ndef b(x):\n    return a(x)\n"
                   "def centers(t, xyz, ctx):\n    return a(xyz)\n").rule == "recursion"
    # pvfx-style self-calls stay refused; paper style may chain phases by calling itself
    assert refused("def centers(t, xyz, ctx):\n    return centers(0.0, xyz, ctx)\n").rule == "recursion"
    p = compile_field("def compute_centers(t, centers):\n    if t > 1.0:\n        return compute_centers(1.0, centers)\n"
                      "    return centers.copy()\n")
    assert p.style == "paper" and p.functions == {"centers"}
    # but not through an alias
    assert refused("def compute_centers(t, centers):\n    f = compute_centers\n    return centers\n").rule in (
        "recursion", "reserved")


def test_signatures_and_styles():
    assert refused("def centers(t, xyz):\n    return xyz\n").rule == "signature"
    assert refused("def centers(t, xyz, ctx):\n    return xyz\ndef compute_rgbs(t, rgbs):\n    return rgbs\n"
                   ).rule == "style"
    assert refused("X = 1\n").rule == "entry"
    p = compile_field(b'"""doc"""\nK = np.pi / 2\ndef helper(a):\n    return a * K\n'
                      b'def opacities(t: float, alpha, ctx) -> None:\n    """doc"""\n    return helper(alpha)\n')
    assert p.functions == {"opacities"} and p.style == "pvfx" and len(p.sha256) == 64


def test_contract_markdown_quotes_the_lists():
    for name in NP_FUNCTIONS:
        assert name in CONTRACT_MARKDOWN
    assert "centers(t, xyz, ctx)" in CONTRACT_MARKDOWN and "compute_opacities" in CONTRACT_MARKDOWN


def test_readme_quotes_the_contract_as_generated():
    from pathlib import Path

    from pvfx_mcp.executor.contract import contract_markdown

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    body = contract_markdown().split("\n", 2)[2].strip()
    assert body in readme, "README's field-contract section is out of date: paste contract_markdown() there"


@pytest.mark.parametrize("src,want", [
    ("k = 3\n    k *= 4\n    return xyz * k", 12.0),  # `*=` on a name
    ("out = xyz.copy()\n    out[:, 0:2] *= 2.0\n    return out - xyz", None),  # on a slice: in place
    ("a = [1.0, 2.0]\n    b = a\n    a *= 2\n    return xyz * len(b)", 4.0),  # lists in place, like Python
    ("c = [xyz.copy()]\n    c[0][:, 2] *= 3.0\n    return c[0] / xyz * 0.0 + 1.0", 1.0),
])
def test_guarded_multiplication_keeps_python_semantics(src, want):
    import numpy as np

    from pvfx_mcp.executor.runtime import evaluate_frame, make_inputs

    prog = compile_field(f"def centers(t, xyz, ctx):\n    {src}\n")
    xyz = np.arange(1, 13, dtype=np.float32).reshape(4, 3)
    out = evaluate_frame(prog, make_inputs(xyz, xyz, xyz[:, 0]), 0.0, 4.0, 7, ["centers"])["centers"]
    if want is None:
        np.testing.assert_array_equal(out[:, :2], xyz[:, :2])
        np.testing.assert_array_equal(out[:, 2], 0)
    else:
        np.testing.assert_allclose(out, xyz * want if want != 1.0 else np.ones_like(xyz))


def test_subscript_multiply_evaluates_container_and_index_once():
    import numpy as np

    from pvfx_mcp.executor.runtime import evaluate_frame, make_inputs

    # the index draws from the rng: evaluated twice it would draw different rows
    prog = compile_field("def centers(t, xyz, ctx):\n    out = xyz.copy()\n"
                         "    out[ctx.rng.integers(0, ctx.n, size=2)] *= 0.0\n    return out\n")
    xyz = np.arange(1, 301, dtype=np.float32).reshape(100, 3)
    out = evaluate_frame(prog, make_inputs(xyz, xyz, xyz[:, 0]), 0.0, 4.0, 7, ["centers"])["centers"]
    rows = np.random.default_rng(7).integers(0, 100, size=2)
    expect = xyz.copy()
    expect[rows] *= 0.0
    np.testing.assert_array_equal(out, expect)
