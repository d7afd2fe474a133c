"""The field-function contract as data: what user code may name and call.

Everything here is quoted by the prompts and by refusal messages, and read by
the validator (``validator.py``) and the curated namespace (``namespace.py``),
so the three never disagree. Adding a name here widens the language: the
name must be a pure function of its arguments (no I/O, no process state, no
path to modules, frames or raw memory).
"""

from __future__ import annotations

from dataclasses import dataclass

# Entry points in the pvfx style: f(t, values, ctx).
PVFX_FUNCTIONS = ("centers", "colors", "opacities")
# The paper's style: f(t, values); opacities come in (and may go out) as (N, 1).
PAPER_FUNCTIONS = {
    "compute_centers": "centers",
    "compute_rgbs": "colors",
    "compute_opacities": "opacities",
}
# Emitters: a module constant PARTICLES = K declares a pool of K new Gaussians; these entry points
# (f(t, ctx)) give each particle's centre, colour, opacity (0 = not born yet / dead) and size.
PARTICLES_NAME = "PARTICLES"
MAX_PARTICLES = 200_000
PARTICLE_FUNCTIONS = ("particle_centers", "particle_colors", "particle_opacities", "particle_sizes")
PARTICLE_REQUIRED = ("particle_centers", "particle_colors", "particle_opacities")
ENTRY_ARITY = {**{n: 3 for n in PVFX_FUNCTIONS}, **{n: 2 for n in PAPER_FUNCTIONS},
               **{n: 2 for n in PARTICLE_FUNCTIONS}}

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
TRACK_HELPERS = ("track_at", "track_reaches")  # other tracks' motion (executor/track_ctx.py)
# particles and contact (executor/particle_helpers.py): pure numpy functions
PARTICLE_HELPERS = ("pid_random", "particle_life", "ballistic", "support_height", "curl_noise", "color_ramp",
                    "fire_ramp")
HELPERS = HELPERS + TRACK_HELPERS + PARTICLE_HELPERS
BUILTINS = ("range", "len", "abs", "min", "max", "float", "int", "round")
PREBOUND = ("np",) + HELPERS + BUILTINS

ARRAY_ATTRS = (
    "shape ndim size T copy reshape sum mean min max std var astype clip ravel "
    "flatten dot cumsum argmin argmax any all round transpose squeeze"
).split()
RNG_METHODS = ("normal", "uniform", "random", "standard_normal", "integers")
KEYWORDS = ("axis", "keepdims", "size", "loc", "scale", "low", "high", "ord", "endpoint", "out", "dtype",
            # the particle helpers' options
            "start", "end", "lifetime", "spread", "t0", "gravity", "restitution", "friction", "speed", "z")


@dataclass(frozen=True)
class CtxField:
    """One read-only ``ctx`` field.

    ``extra=False``: always there (built by the worker from the rest centres, duration and seed).
    ``extra=True``: supplied by the caller through ``FieldExecutor.evaluate(ctx_extra={...})`` when it
    knows the value; reading it when the caller did not supply it is a clear run-time error.
    ``kind``: "float", "int", "array" (``dtype`` float32 or int32; ``shape`` entries are ints, "N" for
    the number of points, or "M" for any length) or "rng".
    """

    name: str
    kind: str
    doc: str
    extra: bool = False
    dtype: str = ""
    shape: tuple = ()
    missing: str = "write the field without it"  # what to do when an extra field is not supplied


_TRACKS_MISSING = ("name the tracks this one reads first: propose_phases(animation_id=..., track=<this>, "
                   "reads=[<other track>])")

# THE registry of ctx names: the validator's attribute allowlist, the contract text below, the worker's
# ctx object and evaluate()'s ctx_extra checks all read it. A later field is one entry here (with
# extra=True); a name must not be an attribute of arrays, numbers, functions or the rng (a test checks).
CTX_REGISTRY: tuple[CtxField, ...] = (
    CtxField("bbox_min", "array", "lowest rest centre on each axis", dtype="float32", shape=(3,)),
    CtxField("bbox_max", "array", "highest rest centre on each axis", dtype="float32", shape=(3,)),
    CtxField("center", "array", "(bbox_min + bbox_max) / 2", dtype="float32", shape=(3,)),
    CtxField("extent", "array", "bbox_max - bbox_min", dtype="float32", shape=(3,)),
    CtxField("xyz", "array", "the rest centres", dtype="float32", shape=("N", 3)),
    CtxField("n", "int", "the number of points N"),
    CtxField("duration", "float", "the clip length in seconds"),
    CtxField("seed", "int", "the animation's seed"),
    CtxField("rng", "rng", "a numpy Generator seeded with `seed`, rebuilt for every call"),
    CtxField("rgb", "array", "the rest colours (in colors() and the particle functions)", dtype="float32",
             shape=("N", 3)),
    CtxField("k", "int", "the particle pool size K (PARTICLES; 0 without a pool)"),
    CtxField("pid", "array", "the particle ids: a read-only int32 arange(K)", dtype="int32", shape=("K",)),
    CtxField("unit_m", "float", "metres per scene unit (the scene's real scale), where the scene's scale is "
             "known: rise 10 cm = `0.10 / ctx.unit_m` scene units", extra=True,
             missing="state the scene's real size first (load_scene with height_m= or unit_m=), or write the "
                     "field in scene units"),
    CtxField("support_tops", "array", "the scene's support surfaces as height maps: (L, GX, GY) top heights of "
             "L stacked supports per grid cell (lowest level first; the scene's bottom where a cell has none); "
             "read them through support_height(ctx, xy, z)", extra=True, dtype="float32", shape=("M", "M", "M"),
             missing="the scene has no layout (no supports found); land on a height of your own"),
    CtxField("support_grid", "array", "the support maps' grid: (origin x, origin y, cell edge) in scene units",
             extra=True, dtype="float32", shape=(3,),
             missing="the scene has no layout (no supports found); land on a height of your own"),
    # Other tracks, read-only, for a track whose `reads` names them (in that order: track 0, 1, ...).
    CtxField("track_rest", "array", "rest centroid of each track this track reads (row i: track i of its "
             "`reads`)", extra=True, dtype="float32", shape=("M", 3), missing=_TRACKS_MISSING),
    CtxField("track_size", "array", "rest extent (bounding box size) of each read track", extra=True,
             dtype="float32", shape=("M", 3), missing=_TRACKS_MISSING),
    CtxField("track_times", "array", "the sample times of `track_path` on this track's own clock (negative "
             "before it starts)", extra=True, dtype="float32", shape=("M",), missing=_TRACKS_MISSING),
    CtxField("track_path", "array", "each read track's centroid at `track_times` (rows i*S to i*S+S-1 for "
             "track i, S = len(track_times)); read it with `track_at(ctx, i, t)` and "
             "`track_reaches(ctx, i, point, radius)`", extra=True, dtype="float32", shape=("M", 3),
             missing=_TRACKS_MISSING),
)
CTX_EXTRA_KINDS = ("float", "int", "array")
CTX_ARRAY_DTYPES = ("float32", "int32")


def ctx_registry() -> tuple[CtxField, ...]:
    return CTX_REGISTRY


def ctx_names() -> tuple[str, ...]:
    return tuple(f.name for f in CTX_REGISTRY)


def ctx_extra_fields() -> dict[str, CtxField]:
    return {f.name: f for f in CTX_REGISTRY if f.extra}


# The always-present fields (kept under their historical name).
CTX_FIELDS = tuple(f.name for f in CTX_REGISTRY if not f.extra)

# Limits (static ones are checked by the validator, the rest at run time).
MAX_SOURCE_CHARS = 20_000
MAX_AST_NODES = 4_000
MAX_AST_DEPTH = 40
MAX_INT_LITERAL = 10**12
MAX_LOOP_NESTING = 2
MAX_RANGE_ITEMS = 4_096
# Memory: one array (any way it is made: constructors, operators and broadcasting, indexing, astype,
# rng draws...) and all arrays alive at once. Checked by the worker's numpy allocator before any
# allocation, so they bind before the address-space limit does.
MAX_ARRAY_BYTES = 512 * 2**20
MAX_ARRAY_FLOAT64 = MAX_ARRAY_BYTES // 8
MAX_LIVE_BYTES = 2 * 2**30
# Values one constructor (zeros ones full arange linspace), rng draw or broadcast_to may ask for
# (refused from the arguments, with the function's name, before the allocator is reached).
MAX_CONSTRUCTOR_ELEMENTS = 64 * 2**20
MAX_SEQUENCE_ITEMS = MAX_CONSTRUCTOR_ELEMENTS  # Python lists/tuples made by `*` repetition
MAX_INT_BITS = 4_096  # Python integers made by `*` and `**`
MAX_POW_EXPONENT = 64
MAX_POW_RESULT_BITS = MAX_INT_BITS
MAX_SELF_CALL_DEPTH = 8
# Results: centres must stay within MAX_CENTER_SPAN x R of ctx.center, R = the largest of the rest
# extent, |ctx.center| and 1 scene unit (anything farther is off every view and breaks float32 maths).
MAX_CENTER_SPAN = 1_000.0
DEFAULT_TIMEOUT_S = 2.0
# a sample that has used less CPU than its limit is still stopped at this many times it on the wall clock
# (a worker that makes no progress without using the CPU: stopped, or paging)
WALL_BACKSTOP = 4.0
# ... or at this many times for a sample that yielded the CPU to other work and still progresses
YIELDED_BACKSTOP = 16.0
# Field time one tool call may spend (time in a queue for a worker does not count).
DEFAULT_CALL_BUDGET_S = 20.0
DEFAULT_MEMORY_LIMIT_BYTES = 3 << 30

# What the worker relies on, and what is lost where a protection is missing (reported at start-up
# and in check-field / set_field results).
PROTECTIONS = {
    "landlock": ("Landlock (no file-system access, no TCP)",
                 "code that got past the validator could read files the server can read and open TCP "
                 "connections"),
    "rlimit_as": ("the address-space limit (RLIMIT_AS; macOS does not enforce it)",
                  "only the per-array and live-memory caps bound a field's memory"),
    "rlimit_fsize": ("the file-size limit (RLIMIT_FSIZE 0)", "code that got past the validator could write files"),
    "rlimit_nproc": ("the process limit (RLIMIT_NPROC 0)", "code that got past the validator could start processes"),
    "alloc_cap": ("the numpy allocation caps", "only the address-space limit bounds a single array"),
}


def protections_note(missing) -> str:
    """One sentence for results and logs; '' when nothing is missing."""
    missing = [m for m in PROTECTIONS if m in set(missing)]
    if not missing:
        return ""
    parts = [f"{PROTECTIONS[m][0]}: {PROTECTIONS[m][1]}" for m in missing]
    return ("field sandbox protections missing on this machine: " + "; ".join(parts)
            + ". The AST validator, the curated namespace, the separate worker process and the "
            "wall-clock deadline still apply.")


def _names(seq) -> str:
    return " ".join(seq)


def _ctx_lines() -> str:
    base = [f for f in CTX_REGISTRY if not f.extra]
    arrays = [f"`{f.name}`" for f in base if f.kind == "array" and f.shape == (3,)]
    extra = [f for f in CTX_REGISTRY if f.extra]
    lines = [f"`ctx` (read-only): {', '.join(arrays)} (float32 (3,)), `xyz` (rest centres (N, 3)),",
             "`n`, `duration`, `seed`, and `rng`: a numpy Generator seeded with `seed`, rebuilt for every call",
             f"(the same draws every frame). rng methods: {_names(RNG_METHODS)}.",
             "`rgb` (rest colours (N, 3); in colors() and the particle functions), `k` (the pool size K, 0 without",
             "PARTICLES) and `pid` (read-only int32 arange(K))."]
    if extra:
        lines.append("Only where the server knows them (reading one it did not supply is an error naming it):")
        lines += [f"- `ctx.{f.name}`: {f.doc}." for f in extra]
    return "\n".join(lines)


PARTICLES_MARKDOWN = f"""\
**Particles (emitters).** A module constant `{PARTICLES_NAME} = K` (an integer literal, 1 to {MAX_PARTICLES:,})
declares a pool of K new Gaussians, emitted from the source selection: `ctx.xyz` / `ctx.rgb` are its
rest centres and colours. Define `particle_centers(t, ctx)` -> (K, 3), `particle_colors(t, ctx)` -> (K, 3)
in [0, 1] and `particle_opacities(t, ctx)` -> (K,) in [0, 1] (0 before a particle is born and after it
dies), and optionally `particle_sizes(t, ctx)` -> (K,) (splat radius in scene units; default 0.3% of the
scene diagonal). Same checks as above. There is no state between frames: derive everything from `ctx.pid` and `t`.
Particle helpers (pure functions; `ctx` is the call's ctx):
- `pid_random(ctx, salt)`: (K,) in [0, 1), fixed per particle (per point in scene fields) and salt.
- `age, frac, alive = particle_life(t, ctx, start=0.0, end=None, lifetime=1.0, spread=0.3)`: births spread
  over [start, end) (end: ctx.duration), lifetimes lifetime x (1 +/- spread); frac = age / lifetime in [0, 1],
  alive = 1.0 while born and not dead, else 0.0.
- `ballistic(t, p0, v0, ctx, t0=0.0, gravity=None, restitution=0.4, friction=0.4, z=None)`: (M, 3) points
  launched from p0 with velocity v0 (scene units / s) at t0 (scalar or (M,)), falling under gravity (default
  9.81 m/s^2 through ctx.unit_m, else 9.81 units / s^2), **bouncing on the support under each point** (the
  table top, the floor: the scene's supports, so debris lands instead of passing through) with restitution
  and friction, sliding and coming to rest; `z=` a fixed ground height instead. Works in centers() too.
- `support_height(ctx, xy, z=None)`: (M,) height of the support surface under xy (M, 2+), the highest one
  at or below z when given.
- `curl_noise(p, t, scale=1.0, speed=1.0)`: (M, 3) smooth swirling (divergence-free) field in about [-1, 1];
  `scale` the eddy size in scene units.
- `color_ramp(x, colors)` (evenly spaced [r, g, b] stops over x in [0, 1]); `fire_ramp(x)`: white, yellow,
  orange, red, smoke grey.

```python
PARTICLES = 20000                      # smoke rising from the source (a mug)

def particle_centers(t, ctx):
    age, frac, alive = particle_life(t, ctx, lifetime=2.5)
    src = ctx.xyz[ctx.pid % ctx.n]     # each particle starts on a point of the source
    a = np.maximum(age, 0.0)
    up = np.stack([0.0 * a, 0.0 * a, 0.12 * a + 0.02 * a * a], axis=1)
    return src + up + 0.05 * a[:, None] * curl_noise(src + up, t, scale=0.15)

def particle_colors(t, ctx):
    age, frac, alive = particle_life(t, ctx, lifetime=2.5)
    return color_ramp(frac, [[0.9, 0.9, 0.9], [0.55, 0.55, 0.58]])

def particle_opacities(t, ctx):
    age, frac, alive = particle_life(t, ctx, lifetime=2.5)
    return alive * 0.5 * (1.0 - frac)

def particle_sizes(t, ctx):
    age, frac, alive = particle_life(t, ctx, lifetime=2.5)
    return 0.01 + 0.03 * frac
```
Debris that lands (in centers(), on the selection's own Gaussians): `v0 = (xyz - ctx.center) * 3.0 +
[0, 0, 1.5]`, then `return ballistic(t, xyz, v0, ctx, t0=1.0, restitution=0.45)`. An emitter runs as its
own track (kind `emitter`, its selection the source); propose_phases with `track_kind="emitter"` returns
worked programs (smoke, sparks, fire, snow, an explosion's debris and smoke cloud), also the `particles` prompt.
"""


def contract_markdown() -> str:
    """The contract text (prompts, README, docs), built from the lists and limits above."""
    return f"""\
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
- Inputs are always the rest pose (never the previous frame). Units are scene units (where the scene's real size was stated at load, `ctx.unit_m` is metres per unit and the diagnostics print metres beside them). **+z is up, +x is forward.**
- Inputs are read-only: copy before editing (`out = xyz.copy(); out[:, 2] += 1.0`).
- The result must be a plain numpy array of exactly the required shape, real dtype, all finite;
  centres within {MAX_CENTER_SPAN:,.0f} x R of `ctx.center` (R: the largest of `ctx.extent`, `|ctx.center|`
  and 1 scene unit).

{_ctx_lines()}

Pre-bound names (everything else is unknown):
- `np` (a curated namespace, not the numpy module): {_names(NP_FUNCTIONS)}, {_names(NP_CONSTANTS)}, `np.linalg.norm`.
- helpers: `smoothstep(e0, e1, x)`, `lerp(a, b, w)` (b may be a 3-item colour list), `ease_in_out(x)`,
  `clamp01(x)`, `seeded_rng(key)` (a Generator deterministic in the int key; `ctx.seed * K + frame` for new noise per frame);
  the particle helpers below.
- other tracks (a track that `reads` them): `track_at(ctx, i, t)` (read track i's centroid at this track's time t),
  `track_reaches(ctx, i, point, radius)` (the first t its centroid is within radius of point, `inf` if never), e.g. the
  mug tips when the ball arrives: `t0 = track_reaches(ctx, 0, ctx.center, 0.6 * ctx.extent.max())`, then
  `a = 1.2 * smoothstep(t0, t0 + 0.5, t)`.
- builtins: {_names(BUILTINS)} (`range` at most {MAX_RANGE_ITEMS} items).

{PARTICLES_MARKDOWN}
Allowed attributes on values: {_names(ARRAY_ATTRS)}; on ctx: {_names(ctx_names())}.
Allowed keyword arguments: {_names(KEYWORDS)} (`dtype=` only np.float32/float64/int32/int64).
Statements: assignment (also tuple unpacking, `+=` etc. on names and slices), `if`/`elif`/`else`,
`for i in range(...)` (nested at most {MAX_LOOP_NESTING} deep), `return`, `pass`, `break`, `continue`.
Not allowed: imports, strings (other than docstrings), names starting with `_`, lambda, comprehensions,
`while`, `try`, `with`, `class`, `global`, `del`, recursion (other than the paper-style phase chaining).

Limits: {DEFAULT_TIMEOUT_S:g} s of field time per time sample; {DEFAULT_CALL_BUDGET_S:g} s of field time per `set_field`
(a call that runs out keeps what it evaluated and says which times it skipped). Field time is the
worker's CPU time, so a busy machine does not count against a field; a sample is also stopped after
{WALL_BACKSTOP * DEFAULT_TIMEOUT_S:g} s on the wall clock ({YIELDED_BACKSTOP * DEFAULT_TIMEOUT_S:g} s for a slow one that yields the CPU to other
work and still progresses). Memory: any one array
at most {MAX_ARRAY_BYTES // 2**20} MiB however it is made (constructors, broadcasting, indexing, `astype`, rng draws);
`{"`, `".join(SIZE_CHECKED)}`, rng draws and `np.broadcast_to` at most {MAX_CONSTRUCTOR_ELEMENTS // 2**20} M values;
all arrays alive at once {MAX_LIVE_BYTES // 2**30} GiB; 3 GiB of address space. Python integers at most
{MAX_INT_BITS} bits (`**` exponent at most {MAX_POW_EXPONENT}); lists made by `*` at most {MAX_SEQUENCE_ITEMS // 2**20} M items.
No file writes, no network.
"""


CONTRACT_MARKDOWN = contract_markdown()

SANDBOX_NOTES = f"""\
Where it runs: every call runs in a separate worker process (never the server), started with
minimal builtins and the curated namespace, inputs mapped read-only from shared memory, numpy
allocations capped in the worker's allocator ({MAX_ARRAY_BYTES // 2**20} MiB per array, {MAX_LIVE_BYTES // 2**30} GiB alive),
RLIMIT_AS (3 GiB default), RLIMIT_FSIZE 0, RLIMIT_CORE 0, RLIMIT_NPROC 0 (a worker started as root
first becomes `nobody`, so that the limit holds), and a wall-clock deadline after which the worker
is SIGKILLed and replaced by a warm spare. Where the kernel has Landlock (ABI >= 1) the worker also
loses all file-system access it did not already hold (and, with ABI >= 4, TCP bind/connect). Each
worker probes every protection when it starts; a missing one ({", ".join(PROTECTIONS)}) is logged at
start-up and named in check-field and set_field results.
"""
