"""The core session API (no MCP): see studio.Studio."""

from pvfx_mcp.studio.entries import ImageOut
from pvfx_mcp.studio.studio import Studio

__all__ = ["ImageOut", "Studio"]
