"""What an object stands on (or sits in), and which way one thing lies from another."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pvfx_mcp.layout.body import drop_stray_below
from pvfx_mcp.layout.entities import Entity
from pvfx_mcp.layout.scene_layout import SceneLayout

COMPASS = ("front", "front-left", "left", "back-left", "back", "back-right", "right", "front-right")


def contact_tolerance(layout: SceneLayout) -> float:
    """Heights closer than this count as touching: one and a half grid cells."""
    return 1.5 * layout.grid.cell


@dataclass
class Contact:
    surface: Entity | None  # what it rests on (None: nothing below)
    relation: str  # "on", "in", "above" (not touching: a gap below), "nothing below"
    gap: float  # its bottom minus the surface's height under it (negative: sunk in a little)
    height: float  # the surface's height under it


def resting_on(layout: SceneLayout, entities: list[Entity], mask: np.ndarray,
               points: np.ndarray | None = None) -> Contact:
    """The entity under the lowest points of ``mask`` that touches them the most.

    ``points``: the object's solid centres somewhere else (a placement); entities sharing
    Gaussians with ``mask`` are never its surface.
    """
    tol = contact_tolerance(layout)
    pts = layout.means[mask & layout.solid] if points is None else np.asarray(points, np.float64)
    if len(pts) == 0:
        return Contact(None, "nothing below", 0.0, 0.0)
    pts = drop_stray_below(pts, layout.grid.cell)
    bottom = float(pts[:, 2].min())
    base = pts[pts[:, 2] <= bottom + tol]
    grid = layout.grid
    bix, biy, bin_ = grid.cells_of(base[:, :2])
    fix, fiy, _ = grid.cells_of(pts[:, :2])
    best, below = None, None
    for e in entities:
        if not (e.mask & ~mask).any():
            continue  # itself or a part of it
        # A group holding it (a vase named with its plant) counts by its other parts.
        parts = [k for k in e.parts if not mask[layout.parts[k].index].any()]
        touching, surface_z, rim = 0, [], -np.inf
        for k in parts:
            part = layout.parts[k]
            if part.kind == "support":
                top = part.top_at(base[:, :2])
                over = part.top_footprint[bix, biy] & bin_
                # Touching: at its top face, or sunk a little into the slab (a capture's base often is).
                hit = over & (base[:, 2] <= top + tol) & (base[:, 2] >= top + part.underside - tol)
                touching += int(hit.sum())
                surface_z += list(top[hit])
                under = over & (top < base[:, 2] - tol)
                if under.any():
                    z = float(np.median(top[under]))
                    if below is None or z > below[1]:
                        below = (e, z)
            else:
                lo, hi = part.cols.at(bix, biy)
                hit = bin_ & (lo <= base[:, 2] + tol) & (hi >= base[:, 2] - tol)
                touching += int(hit.sum())
                surface_z += list(np.minimum(hi[hit], base[hit, 2]))
                _, fhi = part.cols.at(fix, fiy)
                rim = max(rim, float(fhi.max(initial=-np.inf)))
                under = bin_ & np.isfinite(hi) & (hi < base[:, 2] - tol)
                if under.any():
                    z = float(hi[under].max())
                    if below is None or z > below[1]:
                        below = (e, z)
        if touching and (best is None or touching > best[1]):
            height = float(np.median(surface_z))
            relation = "in" if e.kind == "object" and rim > bottom + tol else "on"
            best = (e, touching, height, relation)
    if best is not None:
        e, _, height, relation = best
        return Contact(e, relation, bottom - height, height)
    if below is not None:
        return Contact(below[0], "above", bottom - below[1], below[1])
    return Contact(None, "nothing below", 0.0, 0.0)


def entity_contact(layout: SceneLayout, entities: list[Entity], e: Entity, known: dict | None = None) -> Contact:
    """What entity ``e`` rests on. Two entities never rest on each other: a mat thinner than the contact
    tolerance under a box read as standing 'in' the box it carries (a user test). Of such a pair the support
    is the base (of two alike, the one reaching lower: a box sinks a little into its mat), and its own contact
    is looked for without the other. ``known``: {name: resting_on result} shared across calls."""
    known = {} if known is None else known

    def raw(x: Entity) -> Contact:
        if x.name not in known:
            known[x.name] = resting_on(layout, entities, x.mask)
        return known[x.name]

    c = raw(e)
    other = c.surface
    if other is None or other is e or raw(other).surface is not e:
        return c
    supports = [x for x in (e, other) if x.kind == "support"]
    base = supports[0] if len(supports) == 1 else min((e, other), key=lambda x: _bottom(layout, x))
    return resting_on(layout, [x for x in entities if x is not other], e.mask) if base is e else c


def resting_contacts(layout: SceneLayout, entities: list[Entity]) -> dict:
    """``{name: Contact}``: what each entity rests on (``entity_contact``)."""
    known: dict = {}
    return {e.name: entity_contact(layout, entities, e, known) for e in entities}


def _bottom(layout: SceneLayout, e: Entity) -> float:
    z = layout.means[e.mask & layout.solid, 2]
    return float(z.min()) if len(z) else float("inf")


def compass(offset_xy, forward: np.ndarray | None = None) -> str:
    """The direction of an xy offset in words: canonical (+x front, +y left) or relative to ``forward``."""
    x, y = float(offset_xy[0]), float(offset_xy[1])
    angle = np.degrees(np.arctan2(y, x))
    if forward is not None:
        angle -= np.degrees(np.arctan2(forward[1], forward[0]))
    return COMPASS[int(np.round((angle % 360.0) / 45.0)) % 8]
