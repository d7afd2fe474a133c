"""Error text that reaches the model: no memory addresses, object reprs, paths or internals.

Exception messages from Python and numpy quote their arguments' reprs
(``Invalid norm order '<function smoothstep at 0x7f...>'``, or the whole curated
namespace as ``namespace(sin=<function np.sin at 0x...>, ...)``). ``clean_message``
rewrites every such repr to the name field code knows it by, drops addresses and
paths, and truncates. Both the worker and the parent apply it (the parent never
trusts the worker's text).
"""

from __future__ import annotations

import re

MAX_CHARS = 300

_PATH_RE = re.compile(r"(?<![\w.])(/[\w.+-]+){2,}/?")
_ADDRESS_RE = re.compile(r"\b0x[0-9a-fA-F]{4,}\b")
_NAMED_REPR_RE = re.compile(
    r"<(?:built-in )?(?:function|method|method-wrapper|bound method|builtin_function_or_method|ufunc|class|"
    r"cyfunction|numpy\.ufunc)\s+'?([\w.]+?)'?(?:\s+of\s+[^<>]*)?(?:\s+at\s+0x[0-9a-fA-F]+)?>")
_MODULE_REPR_RE = re.compile(r"<module '?[\w.]+'?[^<>]*>")
_ANY_REPR_RE = re.compile(r"<[^<>]*\bat 0x[0-9a-fA-F]+>|<[\w.]+ object[^<>]*>")
# Our own objects' type names, as field code knows them.
_TYPE_NAMES = {
    "CuratedNamespace": "np", "SimpleNamespace": "np", "types.SimpleNamespace": "np", "namespace": "np",
    "FieldContext": "ctx", "SafeRng": "rng", "capped_range": "range",
}
_TYPE_NAME_RE = re.compile(r"\b(?:pvfx_mcp\.[\w.]+\.)?(" + "|".join(map(re.escape, _TYPE_NAMES)) + r")\b")


def _short(name: str) -> str:
    name = name.rsplit(".", 1)[-1]
    return _TYPE_NAMES.get(name, name)


def _drop_namespace_reprs(text: str) -> str:
    """`namespace(sin=..., cos=..., ...)` (balanced parentheses) -> `np`."""
    out, i = [], 0
    while True:
        j = text.find("namespace(", i)
        if j < 0:
            out.append(text[i:])
            return "".join(out)
        out.append(text[i:j] + "np")
        depth, k = 0, j + len("namespace")
        while k < len(text):
            depth += {"(": 1, ")": -1}.get(text[k], 0)
            k += 1
            if depth == 0:
                break
        i = k


def clean_message(text: str, limit: int = MAX_CHARS) -> str:
    text = str(text)
    text = _drop_namespace_reprs(text)
    for _ in range(4):  # nested reprs (a bound method of an object) resolve from the inside out
        new = _NAMED_REPR_RE.sub(lambda m: _short(m.group(1)), text)
        new = _MODULE_REPR_RE.sub("a module", new)
        new = _ANY_REPR_RE.sub("an object", new)
        if new == text:
            break
        text = new
    text = _TYPE_NAME_RE.sub(lambda m: _TYPE_NAMES[m.group(1)], text)
    text = _ADDRESS_RE.sub("0x...", text)
    text = _PATH_RE.sub("<path>", text)
    text = " ".join(text.split())
    if len(text) > limit:
        text = text[:limit].rstrip() + "..."
    return text
