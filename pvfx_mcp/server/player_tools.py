"""The player as an MCP App (the `io.modelcontextprotocol/ui` extension): one model-visible tool, two
app-only data tools, and the `ui://` page.

- ``play_animation`` (model-visible, bound to ``ui://pvfx/player.html``): in a client that shows MCP Apps,
  opens a frame stream and returns its manifest (the page plays it); elsewhere it returns what
  ``render_snapshots`` returns (JSON text + a contact sheet), so nothing is lost without Apps.
- ``player_open`` / ``player_chunk`` (``_meta.ui.visibility = ["app"]``: hidden from the model): the page
  switches hypothesis/version and pulls the stream in chunks under 1 MB.

Thin like the rest of the server: the work is in ``pvfx_mcp.player``.
"""

from __future__ import annotations

import inspect

import base64
from typing import Annotated, Literal

from mcp.server.apps import Apps, ResourceCsp, client_supports_apps
from mcp.server.mcpserver import Context
from mcp.types import CallToolResult, TextContent, ToolAnnotations
from pydantic import Field

from pvfx_mcp.player import assets
from pvfx_mcp.player.lod import DEFAULT_MAX_GAUSSIANS
from pvfx_mcp.player.session import DEFAULT_FPS, StreamRegistry, open_animation
from pvfx_mcp.server.results import content_blocks, owner_of, run_blocking, to_json_text, tool_errors

PLAYER_URI = "ui://pvfx/player.html"
CHUNK_WAIT_S = 45.0  # under the ~60 s many clients allow a call; the page asks again if it is not ready
READ = ToolAnnotations(read_only_hint=True, idempotent_hint=True, open_world_hint=False)
ViewName = Literal["front", "front-left", "left", "back-left", "back", "back-right", "right", "front-right", "top"]


def _studio(ctx: Context):
    return ctx.request_context.lifespan_context["studio"]


def _summary(manifest: dict) -> dict:
    """What the model reads about an opened player (the page gets the whole manifest)."""
    keys = ("animation_id", "hypothesis", "version", "duration", "fps", "frames", "detail", "notes")
    out = {k: manifest[k] for k in keys}
    out["shown_in"] = "the pvfx player (MCP App) beside the conversation: the user can play, scrub, orbit, " \
                      "compare versions and send feedback, which arrives as their next message"
    return out


def player_extension() -> Apps:
    """The Apps extension with the player's tools and page, for ``MCPServer(extensions=[...])``."""
    apps = Apps()
    streams = StreamRegistry()

    def app_tool(name: str, title: str, visibility: list[str] | None = None):
        """A player tool: readable errors, a title, and its docstring without the source's indentation."""

        def register(fn):
            extra = {"visibility": visibility} if visibility else {}
            apps.tool(resource_uri=PLAYER_URI, name=name, title=title, description=inspect.cleandoc(fn.__doc__ or ""),
                      annotations=READ.model_copy(update={"title": title}), **extra)(tool_errors(fn))
            return fn

        return register

    def open_stream(ctx, animation_id, hypothesis, version, fps=DEFAULT_FPS, max_gaussians=DEFAULT_MAX_GAUSSIANS,
                    view="front"):
        ps = open_animation(_studio(ctx), animation_id, hypothesis, version, owner=owner_of(ctx), fps=fps,
                            max_gaussians=max_gaussians, view=view)
        streams.add(ps)
        return ps.manifest

    @app_tool("play_animation", "Play an animation")
    async def play_animation(
        ctx: Context, animation_id: str,
        hypothesis: Annotated[str | None, Field(description="default: the best-scored")] = None,
        version: Annotated[int | None, Field(ge=1, description="default: the hypothesis' current version")] = None,
        fps: Annotated[int, Field(ge=1, le=30, description="frames per second streamed")] = DEFAULT_FPS,
        max_gaussians: Annotated[int, Field(ge=10_000, le=2_000_000, description=
            "level of detail in the player: a larger scene streams its most visible Gaussians up to this "
            "count (a contact sheet, in clients without the player, has its own)")] =
            DEFAULT_MAX_GAUSSIANS,
        view: ViewName = "front",
    ) -> CallToolResult:
        """Show the user the animation playing, in an interactive 3D player beside the conversation (clients
        with MCP Apps): play/pause, scrub, loop, orbit/zoom, compare hypotheses and versions side by side, and
        send feedback that arrives as the user's next message. In other clients it returns the frames as a
        contact sheet, like render_snapshots."""
        studio = _studio(ctx)
        if client_supports_apps(ctx):
            manifest = await run_blocking(ctx, open_stream, ctx, animation_id, hypothesis, version, fps,
                                          max_gaussians, view)
            return CallToolResult(content=[TextContent(type="text", text=to_json_text(_summary(manifest)))],
                                  structured_content=manifest)
        # As in the player: the best-scored hypothesis unless one is named (all of them while none is scored).
        shown = hypothesis or (await run_blocking(ctx, studio.ranking, animation_id, owner=owner_of(ctx)))["best"]
        info, images = await run_blocking(
            ctx, studio.render_snapshots, animation_id=animation_id, hypotheses=[shown] if shown else None,
            version=version, views=[view], size=256, owner=owner_of(ctx), progress=None)
        info["player"] = "this client does not show MCP Apps: here are the frames as a contact sheet"
        return CallToolResult(content=content_blocks(info, images))

    @app_tool("player_open", "Open a player stream", visibility=["app"])
    async def player_open(
        ctx: Context, animation_id: str,
        hypothesis: Annotated[str, Field(max_length=32)],
        version: Annotated[int | None, Field(ge=1)] = None,
        fps: Annotated[int, Field(ge=1, le=30)] = DEFAULT_FPS,
        max_gaussians: Annotated[int, Field(ge=10_000, le=2_000_000)] = DEFAULT_MAX_GAUSSIANS,
    ) -> CallToolResult:
        """(Player page only) Open another hypothesis or version of an animation for the player."""
        manifest = await run_blocking(ctx, open_stream, ctx, animation_id, hypothesis, version, fps, max_gaussians)
        return CallToolResult(content=[TextContent(type="text", text=f"stream {manifest['stream_id']} opened")],
                              structured_content=manifest)

    @app_tool("player_chunk", "Player stream chunk", visibility=["app"])
    async def player_chunk(
        ctx: Context, stream_id: Annotated[str, Field(max_length=64)],
        index: Annotated[int, Field(ge=0, le=100_000)],
    ) -> CallToolResult:
        """(Player page only) One chunk (under 1 MB) of a player stream: quantised Gaussians, base64."""
        ps = streams.get(stream_id, owner_of(ctx))
        data, last = await run_blocking(ctx, ps.stream.chunk, index, CHUNK_WAIT_S)
        body = {"stream_id": stream_id, "index": index, "last": last, "bytes": len(data),
                "data": base64.b64encode(data).decode("ascii")}
        return CallToolResult(content=[TextContent(type="text", text=f"chunk {index} of {stream_id}: "
                                                                      f"{len(data)} bytes{' (last)' if last else ''}")],
                              structured_content=body)

    apps.add_html_resource(PLAYER_URI, assets.player_html(), name="pvfx player", title="pvfx animation player",
                           description="Plays a pvfx animation with WebGL splat rendering", csp=ResourceCsp(),
                           prefers_border=True)
    return apps
