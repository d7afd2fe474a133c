"""Where things are: supports, free space, named objects and placement, from the scene's Gaussians (no MCP).

    from pvfx_mcp.layout import build_layout, build_entities, NamedSelection, layout_facts, place
    layout = build_layout(scene.cloud)                   # supports + candidates on a grid (find_candidates)
    entities = build_entities(layout, named_selections)  # names from the model's selections
    facts = layout_facts(layout, entities)               # supports, free space, objects
    placement = place(layout, entities, obj, "under", table)   # pose, route, checks
    context = PlacementContext(layout, entities, selection_mask)  # for stays_on / no_overlap

Canonical frame (+z up, +x front, +y left), scene units.
"""

from pvfx_mcp.layout.checks import PlacementContext
from pvfx_mcp.layout.entities import Entity, NamedSelection, build_entities, covered_parts, find_entity, resolve_entity
from pvfx_mcp.layout.facts import layout_facts
from pvfx_mcp.layout.placement import DIRECTION_WORDS, RELATIONS, Placement, normalise_relation, place
from pvfx_mcp.layout.scene_layout import Part, SceneLayout, build_layout

__all__ = [
    "DIRECTION_WORDS", "RELATIONS", "Entity", "NamedSelection", "Part", "Placement", "PlacementContext",
    "SceneLayout", "build_entities", "build_layout", "covered_parts", "find_entity", "layout_facts",
    "normalise_relation", "place", "resolve_entity",
]
