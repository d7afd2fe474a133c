"""A third-party agent framework drives pvfx: Pydantic AI's MCP client (MCPToolset, on FastMCP's client,
which runs on the same `mcp` 2.x SDK) over stdio, with a scripted model in place of an LLM (FunctionModel:
offline, deterministic). The agent sees pvfx's tools and runs a short session: load, select, plan, field,
render, score.
"""

from __future__ import annotations

import json
import os
import sys

import pytest

pytest.importorskip("pydantic_ai", reason="pydantic-ai-slim[mcp] is a test extra: pip install -e '.[test]'")

from fastmcp.client.transports import StdioTransport  # noqa: E402
from pydantic_ai import Agent  # noqa: E402
from pydantic_ai.mcp import MCPToolset  # noqa: E402
from pydantic_ai.messages import BinaryContent, ModelResponse, TextPart, ToolCallPart, ToolReturnPart  # noqa: E402
from pydantic_ai.models.function import AgentInfo, FunctionModel  # noqa: E402

from tests.server.common import PHASES, RISE_AND_FADE, serve_args  # noqa: E402


def last_return(messages) -> tuple[str, dict, list]:
    """The latest tool result: its tool, its JSON summary and everything else it carried (images)."""
    parts = [p for m in messages for p in getattr(m, "parts", []) if isinstance(p, ToolReturnPart)]
    part = parts[-1]
    content = part.content if isinstance(part.content, list) else [part.content]
    summary = next(c for c in content if isinstance(c, dict) or (isinstance(c, str) and c.startswith("{")))
    return part.tool_name, summary if isinstance(summary, dict) else json.loads(summary), content


class ScriptedModel:
    """Plays the model's part: each turn reads the last tool result and makes the next call."""

    def __init__(self):
        self.calls: list[str] = []
        self.tools_seen: list[str] = []
        self.ids: dict[str, str] = {}
        self.images = 0

    def __call__(self, messages, info: AgentInfo) -> ModelResponse:
        self.tools_seen = [t.name for t in info.function_tools]
        if not any(isinstance(p, ToolReturnPart) for m in messages for p in getattr(m, "parts", [])):
            return self.call("load_scene", {"path": "tabletop"})
        tool, out, content = last_return(messages)
        self.images += sum(isinstance(c, BinaryContent) and c.media_type == "image/jpeg" for c in content)
        if tool == "load_scene":
            self.ids["scene"] = out["scene_id"]
            return self.call("select_gaussians", {"scene_id": out["scene_id"], "label": "vase", "preview": False})
        if tool == "select_gaussians":
            return self.call("propose_phases", {"scene_id": self.ids["scene"], "selection_id": out["selection_id"],
                                                "description": "the vase rises, then fades", "phases": PHASES})
        if tool == "propose_phases":
            self.ids["animation"] = out["animation_id"]
            return self.call("set_field", {"animation_id": out["animation_id"], "code": RISE_AND_FADE})
        if tool == "set_field":
            assert out["version"] == 1 and out["checks"]["ok"] is not None
            return self.call("render_snapshots", {"animation_id": self.ids["animation"], "times": [0, 2],
                                                  "size": 128})
        if tool == "render_snapshots":
            return self.call("score", {"animation_id": self.ids["animation"], "hypothesis": "A", "score": 81,
                                       "critique": "rises and fades cleanly"})
        assert tool == "score"
        return ModelResponse(parts=[TextPart(f"best hypothesis {out['best']} scored {out['ranking'][0]['score']}")])

    def call(self, name: str, args: dict) -> ModelResponse:
        self.calls.append(name)
        return ModelResponse(parts=[ToolCallPart(name, args)])


@pytest.mark.anyio
async def test_pydantic_ai_agent_drives_a_session(tmp_path):
    args = serve_args(tmp_path / "workspace", None)
    transport = StdioTransport(command=sys.executable, args=args, env=dict(os.environ))
    pvfx = MCPToolset(transport, tool_error_behavior="error", init_timeout=180, read_timeout=300)
    model = ScriptedModel()
    agent = Agent(FunctionModel(model), toolsets=[pvfx])
    async with agent:
        result = await agent.run("Make the vase on the table rise, then fade out.")
    assert result.output == "best hypothesis A scored 81"
    assert model.calls == ["load_scene", "select_gaussians", "propose_phases", "set_field", "render_snapshots",
                           "score"]
    assert model.images >= 1  # the contact sheet reached the agent as an image
    assert {"load_scene", "set_field", "render_snapshots", "export_animation"} <= set(model.tools_seen)
    assert len(model.tools_seen) <= 25
