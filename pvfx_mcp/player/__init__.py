"""The animation player: frame streams for the in-chat MCP App and the self-contained HTML export."""
