"""Field code, plans and result readers shared by the server tests."""

from __future__ import annotations

import json
import socket
from pathlib import Path

RISE_AND_FADE = """\
def centers(t, xyz, ctx):
    out = xyz.copy()
    out[:, 2] += 0.5 * ctx.extent[2] * ease_in_out(t / 2.0)
    return out

def opacities(t, alpha, ctx):
    return alpha * (1.0 - smoothstep(2.0, 3.0, t))
"""

SPIN = """\
def centers(t, xyz, ctx):
    a = 2.0 * np.pi * ease_in_out(t / ctx.duration)
    d = xyz - ctx.center
    out = xyz.copy()
    out[:, 0] = ctx.center[0] + np.cos(a) * d[:, 0] - np.sin(a) * d[:, 1]
    out[:, 1] = ctx.center[1] + np.sin(a) * d[:, 0] + np.cos(a) * d[:, 1]
    return out
"""

PHASES = [
    {"start": 0.0, "end": 2.0, "title": "rise", "centers": "rise by half its height, ease in-out"},
    {"start": 2.0, "end": 3.0, "title": "fade", "opacities": "fade out"},
]


def result_json(result) -> dict:
    """The JSON a model reads: the first text block of a tool result."""
    assert result.content, "tool result has no content"
    return json.loads(result.content[0].text)


def error_text(result) -> str:
    assert result.is_error, f"expected a tool error, got: {result.content[0].text[:300]}"
    return result.content[0].text




def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def serve_args(workspace_dir: Path, scenes_dir: Path | None, *extra: str) -> list[str]:
    """`python -m pvfx_mcp serve` arguments; scenes_dir None: only the workspace (and the built-in scene)."""
    roots = ["--allow-root", str(scenes_dir)] if scenes_dir is not None else ["--allow-root", str(workspace_dir)]
    return ["-m", "pvfx_mcp", "serve", "--workspace", str(workspace_dir), *roots, *extra]


async def start_animation(client, label: str) -> tuple[str, str, str]:
    """Load the built-in tabletop, select one labelled object, store the rise-and-fade plan.

    Returns (scene_id, selection_id, animation_id).
    """
    scene = result_json(await client.call_tool("load_scene", {"path": "tabletop"}))["scene_id"]
    sel = result_json(await client.call_tool("select_gaussians", {"scene_id": scene, "label": label,
                                                                  "preview": False}))["selection_id"]
    anim = result_json(await client.call_tool("propose_phases", {"scene_id": scene, "selection_id": sel,
                                                                 "description": "rise", "phases": PHASES}))
    return scene, sel, anim["animation_id"]
