"""pvfx: animate 3D Gaussian Splatting scenes from text, served over MCP.

The core (scene I/O, selection, executor, animation, exports) works without MCP;
``pvfx_mcp.server`` is a thin layer over it.
"""

__version__ = "0.1.0"
