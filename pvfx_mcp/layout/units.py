"""The user's length units for layout results.

Layout numbers are computed in scene units (field code works in them too).
When the scene's real size was stated at load (``SceneEntry.unit_m``, metres
per scene unit), results also give the key lengths in metres.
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
    unit_m = getattr(scene_entry, "unit_m", None)
    if not unit_m or not unit_m > 0:
        return SCENE_UNITS
    return Units("m", float(unit_m), True)
