"""Allowlist validator: text checks, parse, AST rules, then a small rewrite.

Everything not named here is refused, including node types added by future
Python versions. The tree returned is the one that gets compiled (the text is
never re-parsed). Rules and the reasons for them: docs in contract.py and
../shared/notes/sandbox.md section 3.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
import unicodedata
from dataclasses import dataclass

from pvfx_mcp.executor import contract as C
from pvfx_mcp.executor.namespace import IMUL_NAME, MUL_NAME, POW_NAME, SLICE_NAME
from pvfx_mcp.executor.outcomes import FieldRefused

_FORBIDDEN_CHARS = {
    **{chr(c): "control character" for c in range(0x20) if chr(c) not in "\t\n"},
    "\x7f": "control character",
    **{chr(c): "control character" for c in range(0x80, 0xA0)},
    **{c: "bidirectional control character (Trojan Source)" for c in
       "\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069"},
    **{c: "zero-width or invisible character" for c in "\u200b\u200c\u200d\u2060\u2061\u2062\u2063\u2064\u180e\u00ad"},
    "\ufeff": "byte order mark",
    "\u2028": "line separator", "\u2029": "paragraph separator",
}
_FORBIDDEN_RE = re.compile("[" + "".join(re.escape(c) for c in _FORBIDDEN_CHARS) + "]")
_CODING_RE = re.compile(r"^[ \t\f]*#.*?coding[:=][ \t]*([-\w.]+)")

_BINOPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.FloorDiv, ast.Mod, ast.Pow, ast.MatMult,
           ast.BitAnd, ast.BitOr, ast.BitXor)
_UNARY = (ast.UAdd, ast.USub, ast.Not, ast.Invert)
_CMPOPS = (ast.Eq, ast.NotEq, ast.Lt, ast.LtE, ast.Gt, ast.GtE, ast.Is, ast.IsNot, ast.In, ast.NotIn)
_RESERVED = frozenset(C.PREBOUND)
_ENTRY = frozenset(C.ENTRY_ARITY)

_NODE_HINTS = {
    "Import": "`import` is not allowed; `np` is already bound to the curated namespace "
              "(np.sin, np.cos, np.clip, np.where, np.linalg.norm, ...) and the helpers smoothstep, lerp, "
              "ease_in_out, clamp01, seeded_rng are pre-bound",
    "ImportFrom": "`from ... import` is not allowed; `np` and the helpers are already bound",
    "While": "`while` loops are not allowed; use `for i in range(n)` (n <= 4096) or vectorise with numpy",
    "Try": "`try` is not allowed; guard values instead (np.clip, np.where, + 1e-6 in denominators)",
    "TryStar": "`try`/`except*` is not allowed; guard values instead (np.clip, np.where)",
    "With": "`with` is not allowed (no files or contexts are available)",
    "Lambda": "`lambda` is not allowed; define a top-level helper `def` instead",
    "ClassDef": "`class` is not allowed; use functions and arrays",
    "ListComp": "comprehensions are not allowed; use numpy operations or a `for` loop over range()",
    "SetComp": "comprehensions are not allowed; use numpy operations",
    "DictComp": "comprehensions are not allowed; use numpy operations",
    "GeneratorExp": "generator expressions are not allowed; use numpy operations or a list literal",
    "Yield": "`yield` is not allowed; return an array", "YieldFrom": "`yield` is not allowed; return an array",
    "Await": "async code is not allowed", "AsyncFunctionDef": "async functions are not allowed; use `def`",
    "AsyncFor": "async code is not allowed", "AsyncWith": "async code is not allowed",
    "Global": "`global` is not allowed; pass values as arguments or use module-level constants (read-only)",
    "Nonlocal": "`nonlocal` is not allowed; pass values as arguments",
    "NamedExpr": "the walrus operator `:=` is not allowed; assign on its own line",
    "Delete": "`del` is not allowed; just stop using the name",
    "Raise": "`raise` is not allowed; return a valid array",
    "Assert": "`assert` is not allowed; clip or guard values instead",
    "Match": "`match` is not allowed; use if/elif/else",
    "JoinedStr": "f-strings are not allowed (no strings in field code)",
    "FormattedValue": "f-strings are not allowed (no strings in field code)",
    "Dict": "dict literals are not allowed; use lists, tuples or arrays",
    "Set": "set literals are not allowed; use lists, tuples or arrays",
    "Starred": "`*` unpacking is not allowed; pass arguments explicitly (np.stack([a, b, c], axis=1))",
    "Slice": "slices are only allowed inside subscripts",
}


_ATTRS_CACHE: dict = {}


def _other_attrs() -> frozenset:
    """Attributes allowed on any value but `np`: array attributes, rng methods and the ctx registry
    (read when validating, so the registry stays the one place that says which ctx fields exist)."""
    key = C.ctx_registry()
    got = _ATTRS_CACHE.get(id(key))
    if got is None or got[0] is not key:
        got = (key, frozenset(C.ARRAY_ATTRS) | frozenset(C.ctx_names()) | frozenset(C.RNG_METHODS))
        _ATTRS_CACHE.clear()
        _ATTRS_CACHE[id(key)] = got
    return got[1]


@dataclass(frozen=True)
class ValidatedSource:
    tree: ast.Module  # rewritten, ready for compile()
    functions: frozenset  # output names: centers / colors / opacities
    style: str  # "pvfx" | "paper"
    entry_names: dict  # output name -> function name in the source
    particles: int = 0  # the PARTICLES pool size (0: no emitter)
    particle_functions: frozenset = frozenset()  # particle_* entry points defined


def refuse(msg, node=None, rule="", line=None, col=None):
    if node is not None:
        line = getattr(node, "lineno", line)
        col = getattr(node, "col_offset", None)
        col = None if col is None else col + 1
    raise FieldRefused(msg, line=line, col=col, rule=rule)


# ---- text ---------------------------------------------------------------

def decode_source(source) -> str:
    if isinstance(source, (bytes, bytearray, memoryview)):
        raw = bytes(source)
        if len(raw) > 4 * C.MAX_SOURCE_CHARS:
            refuse(f"the source is {len(raw):,} bytes; at most {C.MAX_SOURCE_CHARS:,} characters are allowed",
                   rule="size")
        try:
            text = raw.decode("utf-8", errors="strict")
        except UnicodeDecodeError as e:
            line = raw[: e.start].count(b"\n") + 1
            refuse(f"the source is not valid UTF-8 (byte {e.start}); save it as UTF-8", rule="encoding", line=line)
    elif isinstance(source, str):
        text = source
        try:
            text.encode("utf-8", errors="strict")
        except UnicodeEncodeError:
            refuse("the source contains characters that are not valid UTF-8 (lone surrogates)", rule="encoding")
    else:
        refuse("the source must be text (str or UTF-8 bytes)", rule="encoding")
    if len(text) > C.MAX_SOURCE_CHARS:
        refuse(f"the source is {len(text):,} characters; at most {C.MAX_SOURCE_CHARS:,} are allowed: "
               "write shorter, vectorised code", rule="size")
    text = text.replace("\r\n", "\n")
    m = _FORBIDDEN_RE.search(text)
    if m:
        line = text.count("\n", 0, m.start()) + 1
        col = m.start() - (text.rfind("\n", 0, m.start()) + 1) + 1
        ch = m.group()
        refuse(f"{_FORBIDDEN_CHARS[ch]} U+{ord(ch):04X} is not allowed; remove it (plain text only)",
               rule="characters", line=line, col=col)
    for i, ln in enumerate(text.split("\n", 2)[:2]):
        cm = _CODING_RE.match(ln)
        if cm and cm.group(1).lower().replace("_", "-") not in ("utf-8", "utf8"):
            refuse(f"coding cookie `{cm.group(1)}` is not allowed; the source is always UTF-8: delete that comment",
                   rule="encoding", line=i + 1, col=1)
    return text


def _check_identifiers_ascii(text: str) -> None:
    # NFKC folds fullwidth letters onto ASCII in the AST, so check the tokens.
    if text.isascii():
        return
    try:
        for tok in tokenize.generate_tokens(io.StringIO(text).readline):
            if tok.type == tokenize.NAME and not tok.string.isascii():
                norm = unicodedata.normalize("NFKC", tok.string)
                refuse(f"identifier `{tok.string}` (reads as `{norm}`) uses non-ASCII letters; "
                       "identifiers must be plain ASCII", rule="characters", line=tok.start[0], col=tok.start[1] + 1)
    except (tokenize.TokenError, SyntaxError, IndentationError):
        return  # the parser reports it


def parse_source(text: str) -> ast.Module:
    _check_identifiers_ascii(text)
    try:
        tree = ast.parse(text, filename="<field>", mode="exec")
    except SyntaxError as e:
        msg = e.msg or "invalid syntax"
        refuse(f"syntax error: {msg}", rule="syntax", line=e.lineno, col=e.offset)
    except (ValueError, RecursionError, MemoryError, OverflowError) as e:
        refuse(f"the source could not be parsed ({type(e).__name__}): simplify it "
               "(no NUL bytes, no deep nesting, no huge literals)", rule="syntax")
    return tree


def check_size(tree: ast.AST) -> None:
    count = 0
    stack = [(tree, 0)]
    while stack:
        node, depth = stack.pop()
        count += 1
        if count > C.MAX_AST_NODES:
            refuse(f"the program has more than {C.MAX_AST_NODES:,} syntax nodes; write shorter, vectorised code",
                   node if hasattr(node, "lineno") else None, rule="size")
        if depth > C.MAX_AST_DEPTH:
            refuse(f"expressions are nested more than {C.MAX_AST_DEPTH} deep; split them into named steps",
                   node if hasattr(node, "lineno") else None, rule="depth")
        for child in ast.iter_child_nodes(node):
            stack.append((child, depth + 1))


# ---- AST rules ------------------------------------------------------------

def _name_rule(name: str, node, what: str) -> None:
    if name.startswith("_") or "__" in name:
        refuse(f"{what} `{name}` is not allowed: names starting with `_` or containing `__` are reserved",
               node, rule="underscore")
    if not name.isascii() or not name.isidentifier():
        refuse(f"{what} `{name}` must be a plain ASCII identifier", node, rule="characters")


def _is_docstring(stmt) -> bool:
    return isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and isinstance(stmt.value.value, str)


def _stored_names(target, out: list) -> None:
    if isinstance(target, ast.Name):
        out.append(target)
    elif isinstance(target, (ast.Tuple, ast.List)):
        for elt in target.elts:
            _stored_names(elt, out)


class _FunctionChecker:
    """Checks one function body (or module-level constant expressions)."""

    def __init__(self, module_names: set, functions: dict, name: str | None, params=()):
        self.module_names = module_names  # module constants
        self.functions = functions  # user function name -> FunctionDef
        self.name = name
        self.params = set(params)
        self.locals = set(params)
        self.calls: list[tuple[str, ast.AST, bool]] = []  # (user function, node, is a direct 2-arg self call)

    # statements
    def body(self, stmts, loops: int) -> None:
        for i, s in enumerate(stmts):
            if i == 0 and _is_docstring(s) and self.name is not None and loops == 0 and stmts is self._top:
                continue
            self.stmt(s, loops)

    def run(self, fn: ast.FunctionDef) -> None:
        # locals: every name stored anywhere in the body (Python's own rule)
        for n in ast.walk(fn):
            if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store):
                self.locals.add(n.id)
        self._top = fn.body
        self.body(fn.body, 0)

    def stmt(self, s, loops: int) -> None:
        t = type(s).__name__
        if isinstance(s, ast.Assign):
            for target in s.targets:
                self.target(target)
            self.expr(s.value)
        elif isinstance(s, ast.AugAssign):
            if isinstance(s.op, ast.Pow):
                refuse("`**=` is not allowed; write `x = x ** y`", s, rule="statement")
            if isinstance(s.op, (ast.LShift, ast.RShift)) or not isinstance(s.op, _BINOPS):
                refuse(f"operator `{type(s.op).__name__}` is not allowed", s, rule="operator")
            if not isinstance(s.target, (ast.Name, ast.Subscript)):
                refuse("augmented assignment only to a name or a subscript (out[:, 2] += 1.0)", s, rule="statement")
            self.target(s.target)
            if isinstance(s.target, ast.Name):
                self.load_name(s.target)
            self.expr(s.value)
        elif isinstance(s, ast.If):
            self.expr(s.test)
            self.body(s.body, loops)
            self.body(s.orelse, loops)
        elif isinstance(s, ast.For):
            if loops >= C.MAX_LOOP_NESTING:
                refuse(f"`for` loops may be nested at most {C.MAX_LOOP_NESTING} deep; vectorise the inner loops "
                       "with numpy", s, rule="loops")
            if s.orelse:
                refuse("`for ... else` is not allowed", s, rule="loops")
            it = s.iter
            if not (isinstance(it, ast.Call) and isinstance(it.func, ast.Name) and it.func.id == "range"
                    and not it.keywords and 1 <= len(it.args) <= 3):
                refuse("`for` may only loop over `range(...)` (at most 4096 items), e.g. `for k in range(3):`",
                       s, rule="loops")
            self.target(s.target)
            self.expr(it)
            self.body(s.body, loops + 1)
        elif isinstance(s, ast.Return):
            if s.value is not None:
                self.expr(s.value)
        elif isinstance(s, (ast.Pass, ast.Break, ast.Continue)):
            pass
        elif isinstance(s, ast.Expr):
            if not isinstance(s.value, ast.Call):
                if _is_docstring(s):
                    refuse("string literals are only allowed as the first statement (docstring); use `#` comments",
                           s, rule="strings")
                refuse("an expression on its own line does nothing; assign it or return it", s, rule="statement")
            self.expr(s.value)
        elif isinstance(s, ast.FunctionDef):
            refuse("nested `def` is not allowed; define helpers at the top level", s, rule="def")
        else:
            refuse(_NODE_HINTS.get(t, f"`{t}` statements are not allowed"), s, rule="statement")

    def target(self, target) -> None:
        if isinstance(target, ast.Name):
            _name_rule(target.id, target, "name")
            if target.id in _RESERVED:
                refuse(f"`{target.id}` is a pre-bound name and cannot be rebound; choose another name",
                       target, rule="reserved")
            if target.id in self.functions:
                refuse(f"`{target.id}` is a function defined in this source and cannot be rebound",
                       target, rule="reserved")
        elif isinstance(target, (ast.Tuple, ast.List)):
            for elt in target.elts:
                if isinstance(elt, ast.Starred):
                    refuse("`*` unpacking is not allowed in assignments", elt, rule="statement")
                self.target(elt)
        elif isinstance(target, ast.Subscript):
            self.expr(target.value)
            self.subscript_index(target.slice)
        elif isinstance(target, ast.Attribute):
            refuse(f"assigning to an attribute (`.{target.attr} = ...`) is not allowed; build a new array instead",
                   target, rule="attribute-store")
        else:
            refuse(f"cannot assign to `{type(target).__name__}`", target, rule="statement")

    # expressions
    def subscript_index(self, sl) -> None:
        parts = sl.elts if isinstance(sl, ast.Tuple) else [sl]
        for p in parts:
            if isinstance(p, ast.Slice):
                for v in (p.lower, p.upper, p.step):
                    if v is not None:
                        self.expr(v)
            else:
                self.expr(p)

    def load_name(self, node: ast.Name) -> None:
        name = node.id
        _name_rule(name, node, "name")
        if name in self.functions:
            self.calls.append((name, node, False))
            return
        if name in self.locals or name in _RESERVED or name in self.module_names:
            return
        refuse(f"unknown name `{name}`; available: np, {', '.join(C.HELPERS)}, {', '.join(C.BUILTINS)}, "
               "the function's parameters, its local variables and module-level constants", node, rule="name")

    def expr(self, e) -> None:
        t = type(e).__name__
        if isinstance(e, ast.Constant):
            v = e.value
            if isinstance(v, bool) or v is None or v is Ellipsis or isinstance(v, float):
                return
            if isinstance(v, int):
                if abs(v) > C.MAX_INT_LITERAL:
                    refuse("integer literal larger than 10**12; use a float (e.g. 1e15)", e, rule="constant")
                return
            if isinstance(v, (str, bytes)):
                refuse("string literals are not allowed in field code (only a docstring as the first statement); "
                       "use numbers and arrays", e, rule="strings")
            refuse(f"constant of type {type(v).__name__} is not allowed; use real numbers", e, rule="constant")
        elif isinstance(e, ast.Name):
            if not isinstance(e.ctx, ast.Load):
                refuse("unexpected name store", e, rule="statement")
            self.load_name(e)
        elif isinstance(e, ast.BinOp):
            if not isinstance(e.op, _BINOPS):
                refuse(f"operator `{type(e.op).__name__}` is not allowed (no shifts); use arithmetic", e,
                       rule="operator")
            self.expr(e.left)
            self.expr(e.right)
        elif isinstance(e, ast.UnaryOp):
            if not isinstance(e.op, _UNARY):
                refuse("operator not allowed", e, rule="operator")
            self.expr(e.operand)
        elif isinstance(e, ast.BoolOp):
            for v in e.values:
                self.expr(v)
        elif isinstance(e, ast.Compare):
            if not all(isinstance(o, _CMPOPS) for o in e.ops):
                refuse("comparison operator not allowed", e, rule="operator")
            self.expr(e.left)
            for c in e.comparators:
                self.expr(c)
        elif isinstance(e, ast.IfExp):
            self.expr(e.test)
            self.expr(e.body)
            self.expr(e.orelse)
        elif isinstance(e, (ast.Tuple, ast.List)):
            if not isinstance(e.ctx, ast.Load):
                refuse("unexpected store", e, rule="statement")
            for elt in e.elts:
                if isinstance(elt, ast.Starred):
                    refuse(_NODE_HINTS["Starred"], elt, rule="statement")
                self.expr(elt)
        elif isinstance(e, ast.Subscript):
            self.expr(e.value)
            self.subscript_index(e.slice)
        elif isinstance(e, ast.Attribute):
            self.attribute(e)
        elif isinstance(e, ast.Call):
            self.call(e)
        else:
            refuse(_NODE_HINTS.get(t, f"`{t}` expressions are not allowed"), e, rule="expression")

    def attribute(self, e: ast.Attribute) -> None:
        if not isinstance(e.ctx, ast.Load):
            refuse(f"assigning to an attribute (`.{e.attr}`) is not allowed", e, rule="attribute-store")
        _name_rule(e.attr, e, "attribute")
        base = e.value
        if isinstance(base, ast.Name) and base.id == "np":
            if e.attr not in C.NP_NAMES:
                refuse(f"`np.{e.attr}` is not in the curated namespace; available: "
                       f"{', '.join(C.NP_FUNCTIONS)}, {', '.join(C.NP_CONSTANTS)}, np.linalg.norm", e, rule="attribute")
            return
        if (isinstance(base, ast.Attribute) and base.attr == "linalg" and isinstance(base.value, ast.Name)
                and base.value.id == "np"):
            if e.attr not in C.NP_LINALG:
                refuse(f"`np.linalg.{e.attr}` is not available; only np.linalg.norm is", e, rule="attribute")
            return
        if e.attr not in _other_attrs():
            hint = " (write it directly on `np`, e.g. np.sin)" if e.attr in C.NP_NAMES else ""
            refuse(f"attribute `{e.attr}` is not allowed{hint}; allowed array attributes: "
                   f"{', '.join(C.ARRAY_ATTRS)}; ctx fields: {', '.join(C.ctx_names())}; "
                   f"rng methods: {', '.join(C.RNG_METHODS)}", e, rule="attribute")
        self.expr(base)

    def call(self, e: ast.Call) -> None:
        f = e.func
        if isinstance(f, ast.Name):
            _name_rule(f.id, f, "function")
            if f.id in self.functions:
                is_self = (f.id == self.name and f.id in C.PAPER_FUNCTIONS and len(e.args) == 2
                           and not e.keywords)
                self.calls.append((f.id, f, is_self))
            elif f.id in _RESERVED and f.id != "np":
                pass
            else:
                refuse(f"`{f.id}(...)`: only pre-bound functions ({', '.join(C.HELPERS + C.BUILTINS)}), np.* "
                       "functions and functions defined in this source may be called, by their own name", f,
                       rule="call")
        elif isinstance(f, ast.Attribute):
            self.attribute(f)
        else:
            refuse("only named functions and methods may be called (no calls of call results or subscripts)",
                   e, rule="call")
        for a in e.args:
            if isinstance(a, ast.Starred):
                refuse(_NODE_HINTS["Starred"], a, rule="call")
            self.expr(a)
        for kw in e.keywords:
            if kw.arg is None:
                refuse("`**` keyword unpacking is not allowed; write keywords explicitly (axis=1)", kw, rule="call")
            if kw.arg not in C.KEYWORDS:
                refuse(f"keyword `{kw.arg}=` is not allowed; allowed keywords: {', '.join(C.KEYWORDS)}",
                       kw, rule="keyword")
            if kw.arg == "dtype":
                v = kw.value
                if not (isinstance(v, ast.Attribute) and isinstance(v.value, ast.Name) and v.value.id == "np"
                        and v.attr in C.ALLOWED_DTYPES):
                    refuse("`dtype=` must be np.float32, np.float64, np.int32 or np.int64", kw, rule="dtype")
            self.expr(kw.value)


def _check_signature(fn: ast.FunctionDef) -> None:
    if fn.decorator_list:
        refuse("decorators are not allowed", fn.decorator_list[0], rule="def")
    if getattr(fn, "type_params", None):
        refuse("type parameters are not allowed", fn, rule="def")
    a = fn.args
    if a.posonlyargs or a.kwonlyargs or a.vararg or a.kwarg:
        refuse(f"`{fn.name}`: only plain positional parameters are allowed (no /, *, *args, **kwargs)", fn,
               rule="signature")
    if a.defaults or a.kw_defaults:
        refuse(f"`{fn.name}`: parameter defaults are not allowed", fn, rule="signature")
    for p in a.args:
        _name_rule(p.arg, p, "parameter")
        if p.arg in _RESERVED:
            refuse(f"parameter `{p.arg}` shadows a pre-bound name; rename it", p, rule="reserved")
        p.annotation = None
        p.type_comment = None
    fn.returns = None
    fn.type_comment = None
    want = C.ENTRY_ARITY.get(fn.name)
    if want is not None and len(a.args) != want:
        sig = {**{n: f"{n}(t, ctx)" for n in C.PARTICLE_FUNCTIONS},
               "centers": "centers(t, xyz, ctx)", "colors": "colors(t, rgb, ctx)",
               "opacities": "opacities(t, alpha, ctx)", "compute_centers": "compute_centers(t, centers)",
               "compute_rgbs": "compute_rgbs(t, rgbs)", "compute_opacities": "compute_opacities(t, opacities)"}
        refuse(f"`{fn.name}` must take exactly {want} parameters: def {sig[fn.name]}", fn, rule="signature")


def _check_cycles(edges: dict) -> None:
    state: dict = {}
    for start in edges:
        if start in state:
            continue
        stack = [(start, iter(edges[start]))]
        state[start] = 1
        path = [start]
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
                continue
            callee, where = nxt
            if state.get(callee) == 1:
                cyc = path[path.index(callee):] + [callee]
                refuse("recursion is not allowed (" + " -> ".join(cyc) + "); any reference to a function counts. "
                       "Use a `for` loop over range(), or (paper style only) call compute_* directly with an "
                       "earlier t", where, rule="recursion")
            if callee not in state:
                state[callee] = 1
                path.append(callee)
                stack.append((callee, iter(edges[callee])))


def _call(name: str, *args) -> ast.Call:
    return ast.Call(func=ast.Name(id=name, ctx=ast.Load()), args=list(args), keywords=[])


def _index_expr(sl):
    """A subscript's index as a plain expression (slices become slice() calls, as Python builds them)."""
    if isinstance(sl, ast.Slice):
        return _call(SLICE_NAME, *(v if v is not None else ast.Constant(None) for v in (sl.lower, sl.upper, sl.step)))
    if isinstance(sl, ast.Tuple):
        return ast.Tuple(elts=[_index_expr(e) for e in sl.elts], ctx=ast.Load())
    return sl


_TMP_CONTAINER, _TMP_INDEX = "__pvfx_container__", "__pvfx_index__"


class _GuardRewriter(ast.NodeTransformer):
    """`a ** b` and `a * b` become bounded calls (Python integers and list repetition can outgrow their
    operands); `x *= y` and `c[i] *= y` keep Python's in-place semantics and evaluation order."""

    def visit_BinOp(self, node):
        self.generic_visit(node)
        if isinstance(node.op, ast.Pow):
            return ast.copy_location(_call(POW_NAME, node.left, node.right), node)
        if isinstance(node.op, ast.Mult):
            return ast.copy_location(_call(MUL_NAME, node.left, node.right), node)
        return node

    def visit_AugAssign(self, node):
        self.generic_visit(node)
        if not isinstance(node.op, ast.Mult):
            return node
        t = node.target
        if isinstance(t, ast.Name):
            new = ast.Assign(targets=[ast.Name(id=t.id, ctx=ast.Store())],
                             value=_call(IMUL_NAME, ast.Name(id=t.id, ctx=ast.Load()), node.value))
            return ast.copy_location(new, node)
        # c[i] *= v: c and i once, then c[i] (get), v, in-place multiply, set: exactly Python's order
        def tmp(name, ctx):
            return ast.Name(id=name, ctx=ctx)

        item = ast.Subscript(value=tmp(_TMP_CONTAINER, ast.Load()), slice=tmp(_TMP_INDEX, ast.Load()), ctx=ast.Load())
        stmts = [ast.Assign(targets=[tmp(_TMP_CONTAINER, ast.Store())], value=t.value),
                 ast.Assign(targets=[tmp(_TMP_INDEX, ast.Store())], value=_index_expr(t.slice)),
                 ast.Assign(targets=[ast.Subscript(value=tmp(_TMP_CONTAINER, ast.Load()),
                                                   slice=tmp(_TMP_INDEX, ast.Load()), ctx=ast.Store())],
                            value=_call(IMUL_NAME, item, node.value))]
        return [ast.copy_location(st, node) for st in stmts]


def validate_tree(tree: ast.Module) -> ValidatedSource:
    check_size(tree)
    functions: dict = {}
    module_names: set = set()
    body = tree.body
    for i, s in enumerate(body):
        if isinstance(s, ast.FunctionDef):
            _name_rule(s.name, s, "function name")
            if s.name in _RESERVED:
                refuse(f"`def {s.name}` would rebind a pre-bound name; choose another name", s, rule="reserved")
            if s.name in functions or s.name in module_names:
                refuse(f"`{s.name}` is defined twice", s, rule="def")
            functions[s.name] = s
        elif isinstance(s, ast.Assign):
            if len(s.targets) != 1 or not isinstance(s.targets[0], ast.Name):
                refuse("module level allows only `NAME = expression` constants", s, rule="module")
            n = s.targets[0].id
            _name_rule(n, s.targets[0], "name")
            if n in _RESERVED:
                refuse(f"`{n}` is a pre-bound name and cannot be rebound; choose another name", s, rule="reserved")
            if n in functions:
                refuse(f"`{n}` is already a function", s, rule="reserved")
            module_names.add(n)
        elif i == 0 and _is_docstring(s):
            continue
        else:
            t = type(s).__name__
            refuse(_NODE_HINTS.get(t, f"module level allows only `def`, `NAME = expression` constants and a "
                                      f"docstring, not `{t}`"), s, rule="module")
    # module constants: only earlier constants and pre-bound names, never user functions
    seen: set = set()
    for s in body:
        if isinstance(s, ast.Assign):
            chk = _FunctionChecker(seen, functions, None)
            chk.locals = set()
            chk.expr(s.value)
            if chk.calls:
                refuse(f"module-level code may not reference the functions defined here (`{chk.calls[0][0]}`)",
                       chk.calls[0][1], rule="module")
            seen.add(s.targets[0].id)
    edges: dict = {}
    for name, fn in functions.items():
        _check_signature(fn)
        chk = _FunctionChecker(module_names, functions, name, [p.arg for p in fn.args.args])
        chk.run(fn)
        edges[name] = [(callee, node) for callee, node, is_self in chk.calls if not is_self]
    _check_cycles(edges)

    pvfx = [n for n in C.PVFX_FUNCTIONS if n in functions]
    paper = [n for n in C.PAPER_FUNCTIONS if n in functions]
    particle_fns = [n for n in C.PARTICLE_FUNCTIONS if n in functions]
    particles = _particle_pool(body, particle_fns, functions)
    if pvfx and paper:
        refuse(f"do not mix styles: define {', '.join(pvfx)} (pvfx style, f(t, values, ctx)) or "
               f"{', '.join(paper)} (paper style, f(t, values)), not both", functions[paper[0]], rule="style")
    if paper and particle_fns:
        refuse("particle functions go with the pvfx style: write centers(t, xyz, ctx) etc. instead of compute_*",
               functions[paper[0]], rule="style")
    if not pvfx and not paper and not particle_fns:
        refuse("define at least one of centers(t, xyz, ctx), colors(t, rgb, ctx), opacities(t, alpha, ctx) "
               "(or, with PARTICLES = K, particle_centers(t, ctx), particle_colors(t, ctx), "
               "particle_opacities(t, ctx))", rule="entry", line=1)
    entry = {n: n for n in pvfx} if pvfx or not paper else {C.PAPER_FUNCTIONS[n]: n for n in paper}
    entry.update({n: n for n in particle_fns})
    tree = _GuardRewriter().visit(tree)
    ast.fix_missing_locations(tree)
    return ValidatedSource(tree=tree, functions=frozenset(n for n in entry if n not in C.PARTICLE_FUNCTIONS),
                           style="paper" if paper else "pvfx", entry_names=entry, particles=particles,
                           particle_functions=frozenset(particle_fns))


def _const_int(e) -> int | None:
    """An integer literal, or literals joined by + - * // (50_000, 200 * 1000); else None."""
    if isinstance(e, ast.Constant) and type(e.value) is int:
        return e.value
    if isinstance(e, ast.BinOp) and isinstance(e.op, (ast.Add, ast.Sub, ast.Mult, ast.FloorDiv)):
        a, b = _const_int(e.left), _const_int(e.right)
        if a is None or b is None or abs(a) > C.MAX_INT_LITERAL or abs(b) > C.MAX_INT_LITERAL:
            return None
        if isinstance(e.op, ast.Add):
            return a + b
        if isinstance(e.op, ast.Sub):
            return a - b
        if isinstance(e.op, ast.Mult):
            return a * b
        return a // b if b else None
    return None


def _particle_pool(body, particle_fns, functions) -> int:
    """PARTICLES = K: known before anything runs (it sizes the result buffers), so it must be an integer
    literal (or literals joined by + - * //), 1 <= K <= MAX_PARTICLES, with the required particle functions."""
    node = next((s for s in body if isinstance(s, ast.Assign) and isinstance(s.targets[0], ast.Name)
                 and s.targets[0].id == C.PARTICLES_NAME), None)
    if node is None:
        if particle_fns:
            refuse(f"`{particle_fns[0]}` needs a particle pool: declare `{C.PARTICLES_NAME} = K` (an integer, "
                   f"at most {C.MAX_PARTICLES:,}) at module level", functions[particle_fns[0]], rule="particles")
        return 0
    k = _const_int(node.value)
    if k is None:
        refuse(f"`{C.PARTICLES_NAME}` must be an integer literal (e.g. {C.PARTICLES_NAME} = 20000): the pool size "
               "is fixed before the field runs", node, rule="particles")
    if k < 1 or k > C.MAX_PARTICLES:
        refuse(f"`{C.PARTICLES_NAME} = {k:,}`: the pool holds 1 to {C.MAX_PARTICLES:,} particles; use fewer, "
               "larger particles (particle_sizes) for dense effects", node, rule="particles")
    missing = [n for n in C.PARTICLE_REQUIRED if n not in functions]
    if missing:
        refuse(f"`{C.PARTICLES_NAME}` declares a particle pool: define {', '.join(f'{n}(t, ctx)' for n in missing)} "
               "too", node, rule="particles")
    return int(k)


def validate(source) -> tuple[str, ValidatedSource]:
    text = decode_source(source)
    tree = parse_source(text)
    return text, validate_tree(tree)
