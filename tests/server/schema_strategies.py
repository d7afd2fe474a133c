"""Hypothesis strategies from a tool's JSON schema (the subset pydantic writes).

hypothesis-jsonschema would be the library for this, but its last release (0.23.1) calls a hypothesis
internal that current hypothesis removed (``conjecture.utils.many``), so it cannot run here; this covers
what our tool schemas use: type, enum, const, anyOf/oneOf, $ref into $defs, numeric and length bounds,
items/prefixItems, properties/required, additionalProperties.

Values are mostly schema-valid (so they get past argument validation and reach the studio) and lean on
the edges: bounds, huge and tiny numbers, empty and odd strings, ids the session really has.
"""

from __future__ import annotations

import math
from typing import Any, Callable

from hypothesis import strategies as st

ODD_TEXT = ["", " ", "\x00", "../../etc/passwd", "/dev/zero", "tabletop", "builtin:nope", "A", "a" * 300,
            "💥", "NaN", "-1", "scn_000000", "def centers(t, xyz, ctx):\n    return xyz\n", "\u202e", "%s%n"]
ID_PREFIX = {"scene_id": "scn_", "selection_id": "sel_", "base": "sel_", "animation_id": "anim_", "job_id": "job_"}
# Values that make a call go further than "unknown id" (drawn often, beside the live ids).
LIKELY = {"hypothesis": ["A", "B", "C"], "label": ["ball", "vase", "floor", "nope"], "path": ["tabletop", "default"],
          "action": None, "name": ["x", "all"]}


class Strategies:
    """``for_tool(schema, known)``: a strategy of argument dicts; ``known()`` gives the session's live ids."""

    def __init__(self, known: Callable[[], list[str]], limits: dict[str, Any] | None = None,
                 likely: dict[str, list] | None = None):
        self.known = known
        self.likely = {**LIKELY, **(likely or {})}
        self.limits = limits or {}  # property name -> a strategy that replaces the schema's (speed caps)

    def for_tool(self, schema: dict) -> st.SearchStrategy[dict]:
        return self._object(schema, schema.get("$defs", {}), top=True)

    # -- one node
    def node(self, s: dict, defs: dict, name: str = "") -> st.SearchStrategy:
        if "$ref" in s:
            return st.deferred(lambda: self.node(defs[s["$ref"].split("/")[-1]], defs, name))
        if "const" in s:
            return st.just(s["const"])
        if "enum" in s:
            return st.sampled_from(s["enum"])
        for key in ("anyOf", "oneOf"):
            if key in s:
                return st.one_of([self.node(sub, defs, name) for sub in s[key]])
        t = s.get("type")
        if isinstance(t, list):
            return st.one_of([self.node({**s, "type": x}, defs, name) for x in t])
        if t == "null":
            return st.none()
        if t == "boolean":
            return st.booleans()
        if t == "integer":
            return self._integer(s)
        if t == "number":
            return self._number(s)
        if t == "string":
            return self._string(s, name)
        if t == "array":
            return self._array(s, defs, name)
        if t == "object" or "properties" in s:
            return self._object(s, defs)
        return st.none()

    def _integer(self, s: dict) -> st.SearchStrategy[int]:
        lo = s.get("minimum", (s["exclusiveMinimum"] + 1) if "exclusiveMinimum" in s else None)
        hi = s.get("maximum", (s["exclusiveMaximum"] - 1) if "exclusiveMaximum" in s else None)
        edges = [v for v in (lo, hi, 0, 1, -1, 2**31, 2**63 - 1, -(2**63)) if v is not None
                 and (lo is None or v >= lo) and (hi is None or v <= hi)]
        return st.one_of(st.integers(lo, hi), st.sampled_from(edges or [0]))

    def _number(self, s: dict) -> st.SearchStrategy[float]:
        lo, hi = s.get("minimum"), s.get("maximum")
        excl_lo, excl_hi = "exclusiveMinimum" in s, "exclusiveMaximum" in s
        lo = s.get("exclusiveMinimum", lo)
        hi = s.get("exclusiveMaximum", hi)
        floats = st.floats(lo, hi, allow_nan=False, allow_infinity=False, exclude_min=excl_lo and lo is not None,
                           exclude_max=excl_hi and hi is not None)
        edges = [v for v in (0.0, 1e-300, 1e-9, 1.0, -1.0, 1e6, 1e30, 1e308, -1e308, 3.4e38)
                 if (lo is None or v > lo or (v == lo and not excl_lo)) and (hi is None or v < hi or (v == hi and not excl_hi))]
        return st.one_of(floats, st.sampled_from(edges)) if edges else floats

    def _string(self, s: dict, name: str) -> st.SearchStrategy[str]:
        lo, hi = s.get("minLength", 0), s.get("maxLength", 5000)
        fits = [x for x in ODD_TEXT if lo <= len(x) <= hi]
        odd = st.one_of(st.text(min_size=lo, max_size=min(hi, 64)), *([st.sampled_from(fits)] if fits else []))
        if name in ID_PREFIX:
            prefix = ID_PREFIX[name]

            def pick(i: int) -> str:
                ids = [x for x in self.known() if x.startswith(prefix)] or self.known() or ["none"]
                return ids[i % len(ids)]

            live = st.builds(pick, st.integers(0, 99))
            return st.one_of(live, live, live, odd)  # mostly ids the session has: the calls go deeper
        if self.likely.get(name):
            return st.one_of(st.sampled_from(self.likely[name]), odd)
        return odd

    def _array(self, s: dict, defs: dict, name: str) -> st.SearchStrategy[list]:
        if "prefixItems" in s:
            return st.tuples(*[self.node(x, defs, name) for x in s["prefixItems"]]).map(list)
        lo, hi = s.get("minItems", 0), s.get("maxItems", 8)
        return st.lists(self.node(s.get("items", {}), defs, name), min_size=lo, max_size=min(hi, max(lo, 6)))

    def _object(self, s: dict, defs: dict, top: bool = False) -> st.SearchStrategy[dict]:
        props = s.get("properties") or {}
        required = set(s.get("required") or [])

        def prop(key):
            if top and key in self.limits:
                return self.limits[key]
            return self.node(props[key], defs, key)

        return st.fixed_dictionaries({k: prop(k) for k in props if k in required},
                                     optional={k: prop(k) for k in props if k not in required})


def finite(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(finite(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(finite(v) for v in value)
    return True
