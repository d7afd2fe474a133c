"""MCP face of pvfx (tools, prompts, resources, transports)."""

from pvfx_mcp.server.app import INSTRUCTIONS, build_server

__all__ = ["INSTRUCTIONS", "build_server"]
