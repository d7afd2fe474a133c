"""The field-function contract as data: what user code may name and call.

Everything here is quoted by the prompts and by refusal messages, and read by
the validator (``validator.py``) and the curated namespace (``namespace.py``),
so the three never disagree. Adding a name here widens the language: the
name must be a pure function of its arguments (no I/O, no process state, no
path to modules, frames or raw memory).
"""

from __future__ import annotations

# Entry points in the pvfx style: f(t, values, ctx).
PVFX_FUNCTIONS = ("centers", "colors", "opacities")
# The paper's style: f(t, values); opacities come in (and may go out) as (N, 1).
PAPER_FUNCTIONS = {
    "compute_centers": "centers",
    "compute_rgbs": "colors",
    "compute_opacities": "opacities",
}
ENTRY_ARITY = {**{n: 3 for n in PVFX_FUNCTIONS}, **{n: 2 for n in PAPER_FUNCTIONS}}

# Curated `np`: functions and constants, never the module.
NP_FUNCTIONS = (
    "sin cos tan arcsin arccos arctan arctan2 sinh cosh tanh "
    "exp log log1p expm1 sqrt square abs sign floor ceil round mod fmod floor_divide "
    "minimum maximum fmin fmax clip where hypot power interp radians degrees "
    "isfinite nan_to_num "
    "stack concatenate expand_dims reshape transpose broadcast_to "
    "mean min max sum cumsum any all argmin argmax dot cross matmul "
    "zeros_like ones_like full_like "
    "zeros ones full arange linspace "
    "array asarray"
).split()
NP_CONSTANTS = "float32 float64 int32 int64 pi e newaxis".split()
NP_LINALG = ("norm",)
NP_NAMES = tuple(NP_FUNCTIONS) + tuple(NP_CONSTANTS) + ("linalg",)
# Constructors whose element count is checked before allocating.
SIZE_CHECKED = ("zeros", "ones", "full", "arange", "linspace")
# numeric dtypes allowed for dtype=
ALLOWED_DTYPES = ("float32", "float64", "int32", "int64")

HELPERS = ("smoothstep", "lerp", "ease_in_out", "clamp01", "seeded_rng")
BUILTINS = ("range", "len", "abs", "min", "max", "float", "int", "round")
PREBOUND = ("np",) + HELPERS + BUILTINS

ARRAY_ATTRS = (
    "shape ndim size T copy reshape sum mean min max std var astype clip ravel "
    "flatten dot cumsum argmin argmax any all round transpose squeeze"
).split()
CTX_FIELDS = ("bbox_min", "bbox_max", "center", "extent", "xyz", "n", "duration", "seed", "rng")
RNG_METHODS = ("normal", "uniform", "random", "standard_normal", "integers")
KEYWORDS = ("axis", "keepdims", "size", "loc", "scale", "low", "high", "ord", "endpoint", "out", "dtype")

# Limits (static ones are checked by the validator, the rest at run time).
MAX_SOURCE_CHARS = 20_000
MAX_AST_NODES = 4_000
MAX_AST_DEPTH = 40
MAX_INT_LITERAL = 10**12
MAX_LOOP_NESTING = 2
MAX_RANGE_ITEMS = 4_096
MAX_CONSTRUCTOR_ELEMENTS = 64 * 2**20
MAX_POW_EXPONENT = 64
MAX_POW_RESULT_BITS = 4_096
MAX_SELF_CALL_DEPTH = 8
DEFAULT_TIMEOUT_S = 2.0
DEFAULT_MEMORY_LIMIT_BYTES = 3 << 30


def _names(seq) -> str:
    return " ".join(seq)


CONTRACT_MARKDOWN = f"""\
## Field functions: the contract

Write plain Python (UTF-8, at most {MAX_SOURCE_CHARS:,} characters, no `import`)
that defines any subset of these top-level functions; a missing one means
"unchanged":

| function | input | return |
|---|---|---|
| `centers(t, xyz, ctx)` | `xyz` float32 (N, 3) rest centres, read-only | array (N, 3) |
| `colors(t, rgb, ctx)` | `rgb` float32 (N, 3) in [0, 1], read-only | array (N, 3), clipped to [0, 1] |
| `opacities(t, alpha, ctx)` | `alpha` float32 (N,) in [0, 1], read-only | array (N,), clipped to [0, 1] |

The paper's style is accepted too (do not mix the two styles in one source):
`compute_centers(t, centers)`, `compute_rgbs(t, rgbs)`, `compute_opacities(t, opacities)`
with opacities shaped (N, 1) in and (N, 1) or (N,) out. Phases may be chained by
calling the function itself at an earlier time, e.g. `centers = compute_centers(2.0, centers)`
inside `compute_centers`: at most {MAX_SELF_CALL_DEPTH} nested self-calls, each at a
strictly earlier `t`.

- `t` is a float, seconds since the clip started (0 <= t <= ctx.duration). Loops take `t % ctx.duration`.
- Inputs are always the rest pose (never the previous frame). Units are scene units. **+z is up, +x is forward.**
- Inputs are read-only: copy before editing (`out = xyz.copy(); out[:, 2] += 1.0`).
- The result must be a plain numpy array of exactly the required shape, real dtype, all finite.

`ctx` (read-only): `bbox_min`, `bbox_max`, `center`, `extent` (float32 (3,)), `xyz` (rest centres (N, 3)),
`n`, `duration`, `seed`, and `rng`: a numpy Generator seeded with `seed`, rebuilt for every call
(the same draws every frame). rng methods: {_names(RNG_METHODS)}.

Pre-bound names (everything else is unknown):
- `np` (a curated namespace, not the numpy module): {_names(NP_FUNCTIONS)}, {_names(NP_CONSTANTS)}, `np.linalg.norm`.
  `{"`, `".join(SIZE_CHECKED)}` refuse more than {MAX_CONSTRUCTOR_ELEMENTS // 2**20} M elements.
- helpers: `smoothstep(e0, e1, x)`, `lerp(a, b, w)` (b may be a 3-item colour list), `ease_in_out(x)`,
  `clamp01(x)`, `seeded_rng(key)` (a Generator deterministic in the int key; `ctx.seed * K + frame` for new noise per frame).
- builtins: {_names(BUILTINS)} (`range` at most {MAX_RANGE_ITEMS} items).

Allowed attributes on values: {_names(ARRAY_ATTRS)}; on ctx: {_names(CTX_FIELDS)}.
Allowed keyword arguments: {_names(KEYWORDS)} (`dtype=` only np.float32/float64/int32/int64).
Statements: assignment (also tuple unpacking, `+=` etc. on names and slices), `if`/`elif`/`else`,
`for i in range(...)` (nested at most {MAX_LOOP_NESTING} deep), `return`, `pass`, `break`, `continue`.
Not allowed: imports, strings (other than docstrings), names starting with `_`, lambda, comprehensions,
`while`, `try`, `with`, `class`, `global`, `del`, recursion (other than the paper-style phase chaining).

Limits: {DEFAULT_TIMEOUT_S:g} s wall-clock per time sample, 3 GiB of address space,
no file writes and no network. Integer `**` is bounded (|exponent| <= {MAX_POW_EXPONENT}, <= {MAX_POW_RESULT_BITS} bits).
"""

SANDBOX_NOTES = """\
Where it runs: every call runs in a separate worker process (never the server), started with
minimal builtins and the curated namespace, inputs mapped read-only from shared memory,
RLIMIT_AS (3 GiB default), RLIMIT_FSIZE 0, RLIMIT_CORE 0, and a wall-clock deadline after which the
worker is SIGKILLed and replaced by a warm spare. Where the kernel has Landlock (ABI >= 1) the worker
also loses all file-system access it did not already hold (and, with ABI >= 4, TCP bind/connect);
where it has not, only the rlimits apply (file writes fail with EFBIG, but a file could still be
created empty), and the AST allowlist is the only barrier against reaching `open`.
"""
