"""set_field's numbers for an emitter track: a dry run of its particle fields over its window, the
particles' alive count, opacity, height and spread over time, and their contact with the supports."""

from __future__ import annotations

import numpy as np

from pvfx_mcp.animation.contact import contact_line, particle_contact
from pvfx_mcp.animation.particles import particle_stats, scene_diagonal, stats_line
from pvfx_mcp.animation.track_kinds.emitter import check_emitter_program, source_points
from pvfx_mcp.executor.budget import FieldBudgetExceeded
from pvfx_mcp.executor.contract import DEFAULT_CALL_BUDGET_S
from pvfx_mcp.layout.support_map import support_map_of

SAMPLES = 21
CONTACT_TOL_OF_DIAGONAL = 0.002


def diagnose_emitter(studio, anim, track, program, owner: str, ctx_extra: dict | None = None) -> dict:
    """Raises PvfxError (FieldRefused / FieldFailure / InvalidArgument) where the code or track is wrong.
    ``ctx_extra``: what the track's code reads beyond the scene's fields (other tracks)."""
    check_emitter_program(program, track.id)
    scene = studio.scene(anim.scene_id, owner)
    xyz, rgb = source_points(scene.cloud, studio.track_index(anim, track, owner), dict(track.params or {}), track.id)
    start, end = anim.windows()[track.id]
    duration = max(end - start, 1e-3)
    times = [round(float(x), 4) for x in np.linspace(0.0, duration, SAMPLES)]
    with studio.field_scope(anim.scene_id, owner, DEFAULT_CALL_BUDGET_S, code=program.source) as scope:
        try:
            frames = studio.executor.evaluate_particles(program, xyz, rgb, times, duration, anim.seed,
                                                        ctx_extra=ctx_extra or None)
            skipped = []
        except FieldBudgetExceeded as e:
            frames, skipped = list(e.frames), list(e.times_missing)
    done = times[:len(frames)]
    stats = particle_stats(done, frames)
    smap = support_map_of(studio.scene_layout(anim.scene_id, owner))  # cached per scene
    contact = particle_contact(done, frames, smap, CONTACT_TOL_OF_DIAGONAL * scene_diagonal(scene.cloud))
    lines = [f"track {track.id!r} (emitter, {start:g}-{end:g} s on the shared clock, its own t 0-{duration:g} s): "
             f"{program.particles:,} particles from {len(xyz):,} source points", stats_line(stats)]
    line = contact_line(contact)
    if line:
        lines.append(line)
    if skipped:
        lines.append(f"PARTIAL: the field-time budget ran out; {len(skipped)} of {len(times)} sample times not evaluated")
    out = {"ok": (contact.get("below_share_max", 0.0) == 0.0) if contact.get("checked") else None,
           "track": track.id, "kind": "emitter", "window": [round(start, 3), round(end, 3)],
           "particles": stats, "contact": contact, "constraints": [], "flicker": {}, "partial": bool(skipped),
           "summary": "\n".join(lines),
           "field_time": {**scope.budget.report(), "dry_run_times": times, "dry_run_skipped": skipped}}
    note = studio.executor.protections_note()
    if note:
        out["protections"] = note
    return out
