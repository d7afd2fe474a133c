"""Prompts that fit a user's capture: chosen from the candidate objects `find_objects` detects there.

The tabletop demo binds the paper's five prompts to labelled objects. A user's
capture has no labels, and a bulldozer prompt on whatever candidate 1 is would
be a bad first impression. So each candidate is described by what the server
reports (its size, shape, colour, what it rests on: `describe_scene(layout=true)`)
and given prompts that make sense for that shape: a tall thing sways, a compact
one on a support hops or blows up, anything can breathe or shift through the
rainbow, something standing on a support can melt into a pool on it.
"""

from __future__ import annotations

from dataclasses import dataclass

from pvfx_mcp.demo.scripts import BREATHE_A, BREATHE_B, KEG_A, KEG_B, LAVA_A, LAVA_B, RAINBOW_A, RAINBOW_B, DemoPrompt

MIN_GAUSSIANS = 500  # smaller candidates are crumbs or details, not subjects
MAX_PROMPTS = 5

SWAY_A = """\
def centers(t, xyz, ctx):
    # bend about the base, the top most: two slow sways in 4 s, back to rest at the end
    base = ctx.bbox_min[2]
    h = (xyz[:, 2] - base) / (ctx.extent[2] + 1e-6)
    ang = 0.25 * np.sin(2.0 * np.pi * t / 2.0) * h * h
    out = xyz.copy()
    out[:, 0] = xyz[:, 0] + (xyz[:, 2] - base) * np.sin(ang)
    out[:, 2] = base + (xyz[:, 2] - base) * np.cos(ang)
    return out
"""

SWAY_B = """\
def centers(t, xyz, ctx):
    # a wave that climbs the object: higher parts follow a little later
    base = ctx.bbox_min[2]
    h = (xyz[:, 2] - base) / (ctx.extent[2] + 1e-6)
    ang = 0.2 * np.sin(2.0 * np.pi * t / 2.0 - 1.2 * h) * h * smoothstep(0.0, 0.5, t) \\
        * (1.0 - smoothstep(3.5, 4.0, t))
    out = xyz.copy()
    out[:, 1] = xyz[:, 1] + (xyz[:, 2] - base) * np.sin(ang)
    out[:, 2] = base + (xyz[:, 2] - base) * np.cos(ang)
    return out
"""

HOP_A = """\
def centers(t, xyz, ctx):
    # crouch, jump one height up, land with a squash, settle
    base = ctx.bbox_min[2]
    rel = xyz[:, 2] - base
    u = clamp01((t - 0.6) / 1.6)
    lift = 4.0 * u * (1.0 - u) * 0.6 * ctx.extent[2]
    squash = 0.12 * (smoothstep(0.0, 0.6, t) - smoothstep(0.6, 0.8, t)) \\
        + 0.12 * (smoothstep(2.2, 2.4, t) - smoothstep(2.4, 3.0, t))
    out = xyz.copy()
    out[:, 0] = ctx.center[0] + (xyz[:, 0] - ctx.center[0]) * (1.0 + 0.5 * squash)
    out[:, 1] = ctx.center[1] + (xyz[:, 1] - ctx.center[1]) * (1.0 + 0.5 * squash)
    out[:, 2] = base + rel * (1.0 - squash) + lift
    return out
"""

HOP_B = """\
def centers(t, xyz, ctx):
    # a plain hop: up half its height and back down, no squash
    u = clamp01((t - 0.5) / 2.0)
    out = xyz.copy()
    out[:, 2] += 4.0 * u * (1.0 - u) * 0.5 * ctx.extent[2]
    return out
"""


@dataclass
class Candidate:
    """What the server told us about one candidate object."""

    id: int
    count: int
    color: str
    extent: tuple[float, float, float]
    rests_on: str | None

    @property
    def shape(self) -> str:
        w = max(self.extent[0], self.extent[1])
        if self.extent[2] > 1.3 * w:
            return "tall"
        if self.extent[2] < 0.45 * w:
            return "flat"
        return "compact"

    def words(self) -> str:
        return f"the {self.color} object (candidate {self.id})"


def candidates_from(found: dict, layout: dict | None) -> list[Candidate]:
    """Candidates large enough to animate, largest first, with what each rests on."""
    rests = {}
    for obj in (layout or {}).get("objects", []):
        on = obj.get("rests_on") or {}
        rests[obj.get("name")] = on.get("name")
    out = []
    for c in found.get("candidates", []):
        if c["count"] < MIN_GAUSSIANS:
            continue
        ext = tuple(float(b - a) for a, b in zip(c["bbox_min"], c["bbox_max"]))
        out.append(Candidate(c["id"], c["count"], c.get("color", "grey"), ext, rests.get(f"candidate {c['id']}")))
    return sorted(out, key=lambda k: -k.count)


def _prompt(key: str, text: str, cand: Candidate, phases: list[dict], constraints: list[dict],
            hyps: dict[str, str], **kw) -> DemoPrompt:
    return DemoPrompt(key, text, f"#{cand.id}", 4.0, phases, constraints, hyps, **kw)


def fitting_prompts(cands: list[Candidate]) -> list[DemoPrompt]:
    """Up to five prompts, each on a candidate whose shape suits it; different candidates where there are."""
    if not cands:
        return []
    subject = cands[0]
    second = cands[1] if len(cands) > 1 else subject
    smallest = cands[-1]
    prompts: list[DemoPrompt] = []
    motion = subject if subject.shape == "tall" else next((c for c in cands if c.shape == "tall"), subject)
    if motion.shape == "tall":
        prompts.append(_prompt(
            "sway", f"{motion.words().capitalize()} sways gently, as if in a breeze", motion,
            [{"start": 0.0, "end": 4.0, "title": "two slow sways",
              "centers": "bends about its base, the top most, and comes back to rest"}],
            [{"kind": "floor"}, {"kind": "return_to_rest", "attributes": ["centers"]}],
            {"A": SWAY_A, "B": SWAY_B}, times=[0.0, 0.5, 1.5, 2.5, 3.5]))
    else:
        prompts.append(_prompt(
            "hop", f"{motion.words().capitalize()} hops up and lands again", motion,
            [{"start": 0.0, "end": 0.6, "title": "crouch", "centers": "squashes a little"},
             {"start": 0.6, "end": 2.6, "title": "jump and land", "centers": "rises about half its height, falls back"},
             {"start": 2.6, "end": 4.0, "title": "settle", "centers": "back to rest"}],
            [{"kind": "floor"}, {"kind": "return_to_rest", "attributes": ["centers"]}],
            {"A": HOP_A, "B": HOP_B}, times=[0.0, 0.6, 1.6, 2.4, 3.5]))
    prompts.append(_prompt(
        "rainbow", f"{second.words().capitalize()} shifts through the colors of the rainbow", second,
        [{"start": 0.0, "end": 4.0, "title": "rainbow cycle",
          "colors": "cycle through the rainbow and return to the original colours"}],
        [{"kind": "stationary"}, {"kind": "return_to_rest", "attributes": ["colors"]}],
        {"A": RAINBOW_A, "B": RAINBOW_B}))
    prompts.append(_prompt(
        "breathing", f"{subject.words().capitalize()} expands and contracts like a lung", subject,
        [{"start": 0.0, "end": 4.0, "title": "two breaths",
          "centers": "expands and contracts twice, mostly sideways, anchored at the base"}],
        [{"kind": "floor"}, {"kind": "return_to_rest", "attributes": ["centers"]}],
        {"A": BREATHE_A, "B": BREATHE_B}, times=[0.0, 0.5, 1.0, 1.5, 2.0]))
    keg = smallest if smallest.shape != "tall" else second
    prompts.append(_prompt(
        "explosion", f"{keg.words().capitalize()} explodes like a powder keg", keg,
        [{"start": 0.0, "end": 1.0, "title": "rumble and glow", "centers": "shakes harder", "colors": "glows orange"},
         {"start": 1.0, "end": 4.0, "title": "burst", "centers": "flies apart and falls",
          "colors": "chars dark", "opacities": "fades out"}],
        [{"kind": "floor"}], {"A": KEG_A, "B": KEG_B}))
    melt = next((c for c in cands if c.rests_on), None)
    if melt is not None:
        prompts.append(_prompt(
            "lava", f"{melt.words().capitalize()} turns into lava and pools on {melt.rests_on}", melt,
            [{"start": 0.0, "end": 1.2, "title": "heat up", "colors": "glow lava orange, hottest at the base"},
             {"start": 1.2, "end": 4.0, "title": "melt and pool",
              "centers": "slide down like a thick liquid, outer shell first, pooling on its support",
              "colors": "stays lava"}],
            [{"kind": "floor"}], {"A": LAVA_A, "B": LAVA_B}))
    return prompts[:MAX_PROMPTS]
