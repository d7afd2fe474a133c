"""Level of detail for previews (placeholder until the plan is built)."""

from __future__ import annotations


def plan_for(scene_view, rest, cameras, size):
    return None
