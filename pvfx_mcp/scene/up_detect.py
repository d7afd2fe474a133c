"""Up detection lives in ``pvfx_mcp.scene.orientation``; this module keeps the old import path."""

from pvfx_mcp.scene.orientation import LOW_CONFIDENCE, UpCandidate, UpDetection, detect_up, thin_axes

__all__ = ["LOW_CONFIDENCE", "UpCandidate", "UpDetection", "detect_up", "thin_axes"]
