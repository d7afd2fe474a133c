"""The user's length units for layout results (a hook for the per-scene scale).

Layout numbers are computed in scene units (field code works in them too).
When a scene carries a scale (``user_units(scene_entry)`` finds it), results
also give the key lengths in the user's units. Until scenes carry one, it is
"scene units" and nothing is converted.

The hook reads ``scene_entry.scale`` when present: an object or mapping with
``unit`` (e.g. "m", "cm") and ``per_scene_unit`` (user units in one scene unit).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Units:
    name: str = "scene units"
    per_scene_unit: float = 1.0
    known: bool = False

    def length(self, value: float) -> float:
        return float(value) * self.per_scene_unit

    def describe(self) -> dict:
        if not self.known:
            return {"unit": self.name, "scale_known": False,
                    "note": "no scale set for this scene: lengths are in the scene's own units"}
        return {"unit": self.name, "scale_known": True, "per_scene_unit": self.per_scene_unit}


SCENE_UNITS = Units()


def user_units(scene_entry) -> Units:
    scale = getattr(scene_entry, "scale", None)
    if scale is None:
        return SCENE_UNITS
    get = scale.get if isinstance(scale, dict) else (lambda k, d=None: getattr(scale, k, d))
    unit, factor = get("unit"), get("per_scene_unit")
    try:
        factor = float(factor)
    except (TypeError, ValueError):
        return SCENE_UNITS
    if not unit or not factor > 0:
        return SCENE_UNITS
    return Units(str(unit), factor, True)
