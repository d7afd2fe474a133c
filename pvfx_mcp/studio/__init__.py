"""The core session API (no MCP): see studio.Studio."""

from pvfx_mcp.studio.studio import ImageOut, Studio

__all__ = ["ImageOut", "Studio"]
