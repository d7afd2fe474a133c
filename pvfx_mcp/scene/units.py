"""Real scale: how many metres one scene unit is, when someone says so.

Captures come in arbitrary units (COLMAP's, or normalised so the longest
side is 1). A user or model states the scale once, either as the height of
the scene in metres ("the plant is 40 cm tall" -> ``height_m=0.4``) or as
metres per unit; pvfx keeps it with the scene and prints lengths in both.
"""

from __future__ import annotations

import math

from pvfx_mcp.errors import InvalidArgument

MIN_UNIT_M = 1e-6  # a micrometre per unit
MAX_UNIT_M = 1e6  # a thousand kilometres per unit


def check_length(value: float | None, what: str) -> float | None:
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidArgument(f"{what} must be a number of metres, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise InvalidArgument(f"{what} must be a positive number of metres, got {value!r}")
    return v


def unit_from(height_units: float, height_m: float | None = None, unit_m: float | None = None) -> float | None:
    """Metres per scene unit from a stated height (of something ``height_units`` tall) or stated directly."""
    height_m = check_length(height_m, "height_m")
    unit_m = check_length(unit_m, "unit_m")
    if height_m is not None and unit_m is not None:
        raise InvalidArgument("give height_m (the scene's height in metres) or unit_m (metres per scene unit), "
                              "not both")
    if height_m is not None:
        if not height_units > 0:
            raise InvalidArgument("the scene has no height to scale (it is flat or empty): give unit_m instead")
        unit_m = height_m / height_units
    if unit_m is not None and not MIN_UNIT_M <= unit_m <= MAX_UNIT_M:
        raise InvalidArgument(f"that makes one scene unit {unit_m:.3g} m, outside {MIN_UNIT_M:g}..{MAX_UNIT_M:g} m; "
                              "check the number (height_m is in metres: 40 cm is 0.4)")
    return unit_m


def format_metres(metres: float) -> str:
    """A length in the unit a person would say: '4 mm', '10.9 cm', '1.25 m', '3.2 km'."""
    m = abs(float(metres))
    if m < 0.01:
        return f"{metres * 1000:.3g} mm"
    if m < 1.0:
        return f"{metres * 100:.3g} cm"
    if m < 1000.0:
        return f"{metres:.3g} m"
    return f"{metres / 1000:.3g} km"
