"""The scripted demo session (`pvfx-mcp demo`)."""
