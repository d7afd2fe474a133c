"""Named things in a scene: the parts the model named (through selections) and the parts it did not.

A named selection names the parts it covers (at least half of a part's
Gaussians are in it) when it is made of them (most of its own Gaussians lie
in those parts): "vase" = candidate 3, "table" = support 2, "vase and plant"
= candidates 2 and 3. A selection mixing a support and objects (such as
"all") names nothing. When two selections share a name, the later one wins.
Parts nobody named keep their key ("candidate 5", "support 1").

References (what tools accept): a name (exact, then case-insensitive), a
selection id, or a part key.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from pvfx_mcp.errors import NotFoundError
from pvfx_mcp.layout.scene_layout import SceneLayout

COVER_SHARE = 0.5  # a part counts as named when this share of it is in the selection
MADE_OF_SHARE = 0.7  # ... and this share of the selection lies in the parts it names
_KEY = re.compile(r"^\s*(candidate|support)\s*#?\s*(\d+)\s*$", re.IGNORECASE)


@dataclass
class NamedSelection:
    """What the studio knows about a selection the model named (creation order matters)."""

    name: str
    selection_id: str
    mask: np.ndarray = field(repr=False)
    forward: tuple[float, float, float] | None = None


@dataclass
class Entity:
    name: str
    kind: str  # "support" or "object"
    mask: np.ndarray = field(repr=False)  # (N,) bool
    parts: list[int]  # indices into layout.parts
    selection_id: str | None = None
    forward: np.ndarray | None = None  # unit vector in the horizontal plane, or None
    part_keys: tuple[str, ...] = ()  # "candidate 3", ... (a key finds the entity holding that part)

    @property
    def named(self) -> bool:
        return self.selection_id is not None


def unit_forward(forward) -> np.ndarray | None:
    if forward is None:
        return None
    f = np.asarray(forward, np.float64).reshape(3).copy()
    f[2] = 0.0
    n = np.linalg.norm(f)
    return f / n if n > 1e-9 else None


def covered_parts(layout: SceneLayout, mask: np.ndarray) -> tuple[list[int], float]:
    """Parts at least half inside ``mask``, and the share of ``mask`` lying in them."""
    total = int(mask.sum())
    if total == 0:
        return [], 0.0
    covered, inside = [], 0
    for k, p in enumerate(layout.parts):
        n_in = int(mask[p.index].sum())
        if n_in >= COVER_SHARE * len(p.index):
            covered.append(k)
            inside += n_in
    return covered, inside / total


def build_entities(layout: SceneLayout, named: list[NamedSelection]) -> list[Entity]:
    """Supports first (lowest first), then objects; named ones carry their selection."""
    entities: list[Entity] = []
    taken: set[str] = set()
    named_parts: set[int] = set()
    for sel in reversed(named):  # the latest selection with a name wins
        if sel.name in taken:
            continue
        parts, made_of = covered_parts(layout, sel.mask)
        kinds = {layout.parts[k].kind for k in parts}
        if not parts or made_of < MADE_OF_SHARE or len(kinds) > 1:
            continue
        if kinds == {"support"} and len(parts) > 1:
            continue  # one support per name: a support is one surface
        taken.add(sel.name)
        named_parts.update(parts)
        entities.append(Entity(name=sel.name, kind=kinds.pop(), mask=sel.mask, parts=parts,
                               selection_id=sel.selection_id, forward=unit_forward(sel.forward),
                               part_keys=tuple(layout.parts[k].key for k in parts)))
    for k, p in enumerate(layout.parts):
        if k in named_parts:
            continue
        mask = np.zeros(layout.n, bool)
        mask[p.index] = True
        entities.append(Entity(name=p.key, kind=p.kind, mask=mask, parts=[k], part_keys=(p.key,)))

    def order(e: Entity):
        if e.kind == "support":
            return (0, layout.parts[e.parts[0]].plane[2], e.name)
        return (1, min(layout.parts[k].number for k in e.parts), e.name)

    return sorted(entities, key=order)


def find_entity(entities: list[Entity], ref: str) -> Entity | None:
    """The entity a reference names (name, selection id or part key), or None."""
    ref = str(ref).strip()
    for e in entities:
        if e.name == ref or (e.selection_id is not None and e.selection_id == ref):
            return e
    low = ref.lower()
    for e in entities:
        if e.name.lower() == low:
            return e
    m = _KEY.match(ref)
    if m:
        key = f"{m.group(1).lower()} {int(m.group(2))}"
        holding = [e for e in entities if key in e.part_keys]
        if holding:  # the entity that is just that part (named or not), else the smallest group holding it
            return min(holding, key=lambda e: (len(e.parts), not e.named))
    return None


def resolve_entity(entities: list[Entity], ref: str, what: str = "object") -> Entity:
    e = find_entity(entities, ref)
    if e is None:
        names = ", ".join(x.name for x in entities) or "none"
        raise NotFoundError(f"no {what} {ref!r} in this scene; known: {names}. Name one with "
                            "select_gaussians(scene_id, candidate=N or support=N, name=...)")
    return e
