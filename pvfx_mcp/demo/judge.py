"""The demo's scripted judge: scores a hypothesis from the server's diagnostics.

A real client's vision model scores the contact sheets; the demo has no
model, so it reads the numbers `set_field` returns (the same ones a model
gets) and checks them against what each prompt should look like. Honest and
simple: constraint failures and flicker cost points, the prompt's signature
earns them.
"""

from __future__ import annotations


def _overall(d: dict) -> dict:
    return d.get("overall") or {}


def _extent(facts: dict) -> float:
    return max(facts.get("extent") or [1.0])


def _frac(value: float, target: float) -> float:
    """How fully a 'more is better' criterion is met, in [0, 1]."""
    return float(max(0.0, min(1.0, value / target))) if target > 0 else 0.0


def signature(key: str, d: dict, facts: dict) -> list[tuple[float, int, str]]:
    """(how fully met 0..1, points, what) checks that say 'this looks like the prompt'."""
    o = _overall(d)
    c, col, op = o.get("centers", {}), o.get("colors", {}), o.get("opacities", {})
    ext = _extent(facts)
    size = facts.get("extent") or [1.0, 1.0, 1.0]
    shift = c.get("centroid_shift_from_rest_end") or [0.0, 0.0, 0.0]
    lo, hi = c.get("bbox_end_min") or [0, 0, 0], c.get("bbox_end_max") or [0, 0, 0]
    spread = max(hi[0] - lo[0], hi[1] - lo[1]) / max(size[0], size[1], 1e-9)
    if key == "lava":
        return [(_frac(col.get("change_from_rest_end", 0), 0.3), 15, "colours turn to lava"),
                (_frac(-shift[2], 0.3 * size[2]), 15, "the mass slides down"),
                (_frac(spread - 1.0, 0.6), 15, "it pools outward on the support")]
    if key == "accelerate":
        phases = d.get("phases") or [{}]
        pc = phases[0].get("centers") or {}
        speed_max, speed_mean = pc.get("centroid_speed_max", 0), pc.get("centroid_speed_mean", 0)
        return [(_frac(shift[0], 1.0 * ext), 15, "moves forward (+x) by about its length or more"),
                (_frac(speed_max / (speed_mean + 1e-9) - 1.0, 0.8), 10, "speed increases (acceleration)"),
                (1.0 - _frac(abs(shift[1]), 0.1 * ext), 5, "keeps its heading")]
    if key == "rainbow":
        return [(_frac(col.get("change_from_rest_max", 0), 0.45), 20, "colours change strongly"),
                (1.0 - _frac(col.get("change_from_rest_end", 1), 0.05), 15, "returns to its original colours"),
                (1.0 - _frac(c.get("moved_from_rest_max", 0), 0.01 * ext), 5, "stays in place")]
    if key == "explosion":
        return [(_frac(c.get("moved_from_rest_max", 0), 2.0 * ext), 15, "debris flies far"),
                (1.0 - _frac(op.get("visible_share_end", 1), 0.5), 10, "the debris fades away"),
                (_frac(col.get("change_from_rest_max", 0), 0.3), 10, "a hot glow before the burst")]
    if key == "sway":
        moved = c.get("moved_from_rest_max", 0)
        return [(_frac(moved, 0.04 * ext) * (1.0 - _frac(moved - 0.3 * ext, 0.1 * ext)), 15,
                 "a visible but gentle sway"),
                (1.0 - _frac(abs(shift[2]), 0.05 * ext), 5, "stays standing (no sinking or lifting)"),
                (1.0 - _frac(c.get("moved_from_rest_mean_end", 1), 0.01 * ext), 10, "ends where it started")]
    if key == "hop":
        phases = d.get("phases") or [{}]
        peak = max((ph.get("centers") or {}).get("moved_from_rest_max", 0) for ph in phases) if phases else 0
        return [(_frac(peak, 0.3 * size[2]), 15, "leaves the ground by a good part of its height"),
                (1.0 - _frac(c.get("moved_from_rest_mean_end", 1), 0.01 * ext), 10, "lands where it started"),
                (1.0 - _frac(abs(shift[0]) + abs(shift[1]), 0.05 * ext), 5, "hops straight up")]
    if key == "breathing":
        moved = c.get("moved_from_rest_max", 0)
        return [(_frac(moved, 0.08 * ext) * (1.0 - _frac(moved - 0.25 * ext, 0.1 * ext)), 15,
                 "visible but gentle expansion"),
                (1.0 - _frac(c.get("moved_from_rest_mean_end", 1), 0.01 * ext), 10, "ends where it started")]
    return []


IN_FRAME_MIN = 0.9  # below this share of what moves inside every shown cell, the subject left the frame


def judge(key: str, diagnostics: dict, facts: dict, in_frame: float | None = None) -> tuple[int, str]:
    """``in_frame``: render_snapshots' worst in-frame share for this hypothesis (None: not rendered)."""
    score, notes = 50, []
    for met, pts, what in signature(key, diagnostics, facts):
        score += round(pts * (2 * met - 1))  # fully met: +pts, not at all: -pts
        notes.append(f"{'+' if met >= 0.75 else ('~' if met >= 0.25 else '-')} {what} ({met:.0%})")
    for con in diagnostics.get("constraints", []):
        if not con.get("passed", True):
            score -= 25
            notes.append(f"- constraint failed: {con.get('message', con.get('kind'))}")
    for name, fl in (diagnostics.get("flicker") or {}).items():
        if fl.get("flagged"):
            score -= 20
            notes.append(f"- flicker in {name}")
    if in_frame is not None and in_frame < IN_FRAME_MIN:  # never praise what the viewer cannot see
        score = min(score, 40)
        notes.append(f"- leaves the frame (only {in_frame:.0%} of it in view in some cells)")
    return max(0, min(100, int(score))), "; ".join(notes)
