"""What the demo's scripted model "writes": for each of the paper's five prompts,
the object it picks, a phase plan, two hypotheses of field code, and (for one
prompt) a refinement written after reading the diagnostics.

The code is ordinary field code under the public contract (no special access):
it is what a capable LLM client would send through `set_field`.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class DemoPrompt:
    key: str
    prompt: str
    label: str  # the object of the default scene it animates
    duration: float
    phases: list[dict]
    constraints: list[dict]
    hypotheses: dict[str, str]  # name -> code
    views: list[str] = field(default_factory=lambda: ["front-left"])
    times: list[float] | None = None  # frames for the contact sheet (default: the phase boundaries)
    refine: str | None = None  # hypothesis refined after scoring (code built by `refinement`)


LAVA_A = """\
def colors(t, rgb, ctx):
    # heat up first: the hottest glow at the bottom, cooler crust on top
    k = smoothstep(0.0, 1.2, t)
    z = (ctx.xyz[:, 2] - ctx.bbox_min[2]) / (ctx.extent[2] + 1e-6)
    lava = np.stack([np.ones_like(z), 0.45 - 0.3 * z, 0.05 + 0.0 * z], axis=1)
    return lerp(rgb, lava, k)


def centers(t, xyz, ctx):
    floor = ctx.bbox_min[2]
    d = xyz - ctx.center
    r = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
    shell = r / (np.max(r) + 1e-6)
    # the outer shell starts to flow first, the core last
    start = 1.2 + 1.2 * (1.0 - shell)
    k = clamp01((t - start) / 1.4)
    k = k * k
    out = xyz.copy()
    out[:, 2] = floor + (xyz[:, 2] - floor) * (1.0 - 0.92 * k)
    spread = 1.0 + 0.9 * k
    out[:, 0] = ctx.center[0] + d[:, 0] * spread
    out[:, 1] = ctx.center[1] + d[:, 1] * spread
    return out
"""

LAVA_B = """\
def colors(t, rgb, ctx):
    k = smoothstep(0.0, 2.0, t)
    return lerp(rgb, [1.0, 0.3, 0.05], k)


def centers(t, xyz, ctx):
    floor = ctx.bbox_min[2]
    k = smoothstep(1.0, 4.0, t)
    out = xyz.copy()
    out[:, 2] = floor + (xyz[:, 2] - floor) * (1.0 - 0.6 * k)
    return out
"""

# The toy is on a table: A accelerates without looking where the table ends.
ACCEL_A = """\
def centers(t, xyz, ctx):
    # constant acceleration along +x (forward), starting from rest
    a = 0.9 * ctx.extent[0]
    out = xyz.copy()
    out[:, 0] += 0.5 * a * t * t
    return out
"""

ACCEL_B = """\
def centers(t, xyz, ctx):
    # accelerate forward with a small squat: the nose lifts while it speeds up
    a = 0.5 * ctx.extent[0]
    dx = 0.5 * a * t * t
    pitch = 0.06 * smoothstep(0.0, 0.6, t) * (1.0 - smoothstep(2.5, 4.0, t))
    rear = ctx.bbox_min[0]
    out = xyz.copy()
    px = xyz[:, 0] - rear
    pz = xyz[:, 2] - ctx.bbox_min[2]
    out[:, 0] = rear + px * np.cos(pitch) - pz * np.sin(pitch) + dx
    out[:, 2] = ctx.bbox_min[2] + px * np.sin(pitch) + pz * np.cos(pitch)
    return out
"""

RAINBOW_A = """\
def colors(t, rgb, ctx):
    # blend into a hue that travels round the colour wheel twice, then back to the original
    w = np.sin(np.pi * t / ctx.duration) ** 2
    h = 4.0 * np.pi * t / ctx.duration
    band = 2.0 * np.pi * (ctx.xyz[:, 2] - ctx.bbox_min[2]) / (ctx.extent[2] + 1e-6)
    hue = h + 0.5 * band
    rainbow = 0.5 + 0.5 * np.stack([np.cos(hue), np.cos(hue - 2.094), np.cos(hue + 2.094)], axis=1)
    return lerp(rgb, rainbow, 0.85 * w)
"""

RAINBOW_B = """\
def colors(t, rgb, ctx):
    w = smoothstep(0.0, 0.5, t) * (1.0 - smoothstep(3.5, 4.0, t))
    h = 2.0 * np.pi * t / ctx.duration
    c = [0.5 + 0.5 * np.cos(h), 0.5 + 0.5 * np.cos(h - 2.094), 0.5 + 0.5 * np.cos(h + 2.094)]
    return lerp(rgb, c, 0.6 * w)
"""

KEG_A = """\
def colors(t, rgb, ctx):
    glow = smoothstep(0.0, 1.0, t)
    hot = lerp(rgb, [1.0, 0.6, 0.15], glow)
    char = smoothstep(1.2, 3.5, t)
    return lerp(hot, [0.12, 0.1, 0.09], char)


def centers(t, xyz, ctx):
    floor = ctx.bbox_min[2]
    size = np.max(ctx.extent)
    out = xyz.copy()
    # 0-1 s: a growing rumble (fixed directions per Gaussian, so no flicker)
    jitter = ctx.rng.normal(size=(ctx.n, 3))
    out += jitter * (0.006 * size * smoothstep(0.0, 1.0, t) * np.sin(20.0 * t))
    if t <= 1.0:
        out[:, 2] = np.maximum(out[:, 2], floor)
        return out
    s = t - 1.0
    d = xyz - ctx.center
    d[:, 2] += 0.3 * ctx.extent[2]
    dirs = d / (np.linalg.norm(d, axis=1)[:, None] + 1e-6)
    speed = size * (1.5 + 2.5 * ctx.rng.random(size=ctx.n))
    out = xyz + dirs * (speed * s)[:, None]
    out[:, 2] -= 0.5 * 9.0 * size * s * s
    out[:, 2] = np.maximum(out[:, 2], floor)
    return out


def opacities(t, alpha, ctx):
    return alpha * (1.0 - smoothstep(2.2, 4.0, t))
"""

KEG_B = """\
def centers(t, xyz, ctx):
    if t < 1.0:
        return xyz.copy()
    s = t - 1.0
    d = xyz - ctx.center
    dirs = d / (np.linalg.norm(d, axis=1)[:, None] + 1e-6)
    return xyz + dirs * (1.2 * np.max(ctx.extent) * s)


def colors(t, rgb, ctx):
    return lerp(rgb, [1.0, 0.5, 0.1], smoothstep(0.8, 1.2, t))
"""

BREATHE_A = """\
def centers(t, xyz, ctx):
    s = 1.0 + 0.08 * np.sin(2.0 * np.pi * t / 2.0)
    return ctx.center + (xyz - ctx.center) * s
"""

BREATHE_B = """\
def centers(t, xyz, ctx):
    # inhale / exhale twice in 4 s, anchored at the base so it never sinks into its support
    breath = 0.5 - 0.5 * np.cos(2.0 * np.pi * t / 2.0)
    sxy = 1.0 + 0.18 * breath
    sz = 1.0 + 0.08 * breath
    base = ctx.bbox_min[2]
    out = xyz.copy()
    out[:, 0] = ctx.center[0] + (xyz[:, 0] - ctx.center[0]) * sxy
    out[:, 1] = ctx.center[1] + (xyz[:, 1] - ctx.center[1]) * sxy
    out[:, 2] = base + (xyz[:, 2] - base) * sz
    return out
"""


def accel_refinement(table_front_x: float, margin: float) -> str:
    """The fix a model writes after `stay_within` failed: brake to stop before the table's front edge."""
    return f"""\
def centers(t, xyz, ctx):
    # accelerate forward, then brake so the front stays {margin:.3f} behind the table edge
    room = {table_front_x:.4f} - {margin:.4f} - ctx.bbox_max[0]
    t_acc = 2.4
    a = room / (0.5 * t_acc * t_acc + t_acc * (4.0 - t_acc) * 0.5)
    v = a * t_acc
    if t <= t_acc:
        dx = 0.5 * a * t * t
    else:
        s = t - t_acc
        brake = v / (4.0 - t_acc)
        dx = 0.5 * a * t_acc * t_acc + v * s - 0.5 * brake * s * s
    pitch = 0.05 * smoothstep(0.0, 0.5, t) * (1.0 - smoothstep(1.8, 2.4, t))
    rear = ctx.bbox_min[0]
    px = xyz[:, 0] - rear
    pz = xyz[:, 2] - ctx.bbox_min[2]
    out = xyz.copy()
    out[:, 0] = rear + px * np.cos(pitch) - pz * np.sin(pitch) + dx
    out[:, 2] = ctx.bbox_min[2] + px * np.sin(pitch) + pz * np.cos(pitch)
    return out
"""


def demo_prompts(labels: dict[str, str]) -> list[DemoPrompt]:
    """The five prompts, bound to the default scene's objects (label role -> label name)."""
    return [
        DemoPrompt("lava", "Turn the vase into lava", labels["vase"], 4.0,
                   [{"start": 0.0, "end": 1.2, "title": "heat up", "colors": "glow lava orange, hottest at the base"},
                    {"start": 1.2, "end": 4.0, "title": "melt and pool",
                     "centers": "slide down like a thick liquid, outer shell first, pooling on the table",
                     "colors": "stays lava"}],
                   [{"kind": "floor"}], {"A": LAVA_A, "B": LAVA_B}),
        DemoPrompt("accelerate", "The bulldozer accelerates forward", labels["vehicle"], 4.0,
                   [{"start": 0.0, "end": 4.0, "title": "accelerate forward (+x)",
                     "centers": "moves forward with increasing speed, staying on the table"}],
                   [{"kind": "stay_within"}], {"A": ACCEL_A, "B": ACCEL_B}, views=["left"], refine="A"),
        DemoPrompt("rainbow", "Shift through the colors of the rainbow", labels["ball"], 4.0,
                   [{"start": 0.0, "end": 4.0, "title": "rainbow cycle",
                     "colors": "cycle through the rainbow and return to the original colours"}],
                   [{"kind": "stationary"}, {"kind": "return_to_rest", "attributes": ["colors"]}],
                   {"A": RAINBOW_A, "B": RAINBOW_B}),
        DemoPrompt("explosion", "An explosion like a powder keg", labels["keg"], 4.0,
                   [{"start": 0.0, "end": 1.0, "title": "rumble and glow", "centers": "shakes harder",
                     "colors": "glows orange"},
                    {"start": 1.0, "end": 4.0, "title": "burst", "centers": "flies apart, falls to the table",
                     "colors": "chars dark", "opacities": "fades out"}],
                   [{"kind": "floor"}], {"A": KEG_A, "B": KEG_B}, views=["back-left"]),
        DemoPrompt("breathing", "The plant expands and contracts like a lung", labels["breather"], 4.0,
                   [{"start": 0.0, "end": 4.0, "title": "two breaths",
                     "centers": "expands and contracts twice, mostly sideways, anchored at the base"}],
                   [{"kind": "floor"}, {"kind": "return_to_rest", "attributes": ["centers"]}],
                   {"A": BREATHE_A, "B": BREATHE_B}, times=[0.0, 0.5, 1.0, 1.5, 2.0]),
    ]
