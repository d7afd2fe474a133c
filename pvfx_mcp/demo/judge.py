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


def signature(key: str, d: dict, facts: dict) -> list[tuple[bool, int, str]]:
    """(passed, points, what) checks that say 'this looks like the prompt'."""
    o = _overall(d)
    c, col, op = o.get("centers", {}), o.get("colors", {}), o.get("opacities", {})
    ext = _extent(facts)
    shift = c.get("centroid_shift_from_rest_end") or [0.0, 0.0, 0.0]
    height = (facts.get("extent") or [1, 1, 1])[2]
    if key == "lava":
        return [(col.get("change_from_rest_end", 0) > 0.15, 15, "colours turn to lava"),
                (shift[2] < -0.2 * height, 15, "the mass slides down"),
                (c.get("moved_from_rest_max", 0) > 0.3 * height, 10, "the shape flows, not just tints")]
    if key == "accelerate":
        phases = d.get("phases") or [{}]
        speed_max = (phases[0].get("centers") or {}).get("centroid_speed_max", 0)
        speed_mean = (phases[0].get("centers") or {}).get("centroid_speed_mean", 0)
        return [(shift[0] > 0.5 * ext, 15, "moves forward (+x) by more than half its size"),
                (speed_max > 1.5 * speed_mean > 0, 10, "speed increases (acceleration)"),
                (abs(shift[1]) < 0.1 * ext, 5, "keeps its heading")]
    if key == "rainbow":
        return [(col.get("change_from_rest_max", 0) > 0.2, 15, "colours change strongly"),
                (col.get("change_from_rest_end", 1) < 0.05, 15, "returns to its original colours"),
                (c.get("moved_from_rest_max", 0) < 0.01 * ext, 5, "stays in place")]
    if key == "explosion":
        return [(c.get("moved_from_rest_max", 0) > 1.0 * ext, 15, "debris flies far"),
                (op.get("visible_share_end", 1) < 0.3, 10, "the debris fades away"),
                (col.get("change_from_rest_max", 0) > 0.2, 10, "a hot glow before the burst")]
    if key == "breathing":
        moved = c.get("moved_from_rest_max", 0)
        return [(0.02 * ext < moved < 0.25 * ext, 15, "visible but gentle expansion"),
                (c.get("moved_from_rest_mean_end", 1) < 0.01 * ext, 10, "ends where it started")]
    return []


def judge(key: str, diagnostics: dict, facts: dict) -> tuple[int, str]:
    score, notes = 55, []
    for ok, pts, what in signature(key, diagnostics, facts):
        score += pts if ok else -pts // 2
        notes.append(("+ " if ok else "- ") + what)
    for con in diagnostics.get("constraints", []):
        if not con.get("passed", True):
            score -= 30
            notes.append(f"- constraint failed: {con.get('message', con.get('kind'))}")
    for name, fl in (diagnostics.get("flicker") or {}).items():
        if fl.get("flagged"):
            score -= 20
            notes.append(f"- flicker in {name}")
    return max(0, min(100, score)), "; ".join(notes)
