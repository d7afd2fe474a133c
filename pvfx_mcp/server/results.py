"""Turning core results and errors into what an MCP client shows a model."""

from __future__ import annotations

import base64
import hashlib
import functools
import inspect
import json
import logging
import math
import threading
from typing import Any, Awaitable, Callable

import anyio
from mcp.server.mcpserver import Context
from mcp.server.mcpserver.exceptions import ToolError
from mcp.types import ImageContent, TextContent
from pydantic import ValidationError

from pvfx_mcp.errors import PvfxError
from pvfx_mcp.studio.entries import LOCAL_OWNER

log = logging.getLogger("pvfx_mcp.server")
SESSION_HEADER = "x-pvfx-session"


def owner_of(ctx: Context | None) -> str:
    """The namespace a request works in: one per HTTP session, one for stdio.

    Handshake-era HTTP clients carry a transport session id (``Mcp-Session-Id``);
    stateless (2026-07-28) HTTP clients may send ``X-Pvfx-Session`` to keep
    their objects apart (else they share one namespace per bearer token).
    stdio and in-memory connections are one local user.
    """
    headers = None
    if ctx is not None:
        try:
            headers = ctx.headers
        except Exception:  # no transport headers (stdio, in-memory)
            headers = None
    if not headers:
        return LOCAL_OWNER
    for name, prefix in ((SESSION_HEADER, "hdr"), ("mcp-session-id", "http")):
        value = headers.get(name)
        if value:
            return f"{prefix}:{value[:128]}"
    auth = headers.get("authorization")
    if auth:
        return "token:" + hashlib.sha256(auth.encode()).hexdigest()[:16]
    return "http:anonymous"


def _plain(o: Any) -> Any:
    """numpy scalars/arrays and other odd values as JSON-ready Python."""
    if hasattr(o, "tolist"):
        return o.tolist()
    return str(o)


def to_json_text(data: Any) -> str:
    return json.dumps(data, default=_plain, ensure_ascii=False)


def jsonable(data: Any) -> Any:
    """The same data as plain JSON types (structured content must serialise); NaN/Inf -> None."""
    if isinstance(data, dict):
        return {str(k): jsonable(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [jsonable(v) for v in data]
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if data is None or isinstance(data, (str, bool, int)):
        return data
    if hasattr(data, "tolist"):
        return jsonable(data.tolist())
    return str(data)


def content_blocks(info: dict, images) -> list[TextContent | ImageContent]:
    """JSON summary first, then each image after a one-line caption (portable across clients)."""
    blocks: list[TextContent | ImageContent] = [TextContent(type="text", text=to_json_text(info))]
    for img in images:
        blocks.append(TextContent(type="text", text=f"[image: {img.caption} ({img.width}x{img.height})]"))
        blocks.append(ImageContent(type="image", data=base64.b64encode(img.data).decode("ascii"),
                                   mime_type=img.mime))
    return blocks


def format_validation(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors()[:8]:
        loc = ".".join(str(p) for p in err.get("loc", ()) if p != "__root__")
        parts.append(f"{loc}: {err.get('msg')}" if loc else str(err.get("msg")))
    return "; ".join(parts)


def tool_errors(fn: Callable[..., Awaitable[Any]]) -> Callable[..., Awaitable[Any]]:
    """Errors a model can fix become readable tool errors; crashes become a clean message."""

    @functools.wraps(fn)
    async def wrapper(*args, **kwargs):
        try:
            result = await fn(*args, **kwargs)
            return jsonable(result) if isinstance(result, dict) else result
        except ToolError:
            raise
        except PvfxError as exc:
            raise ToolError(str(exc)) from None
        except ValidationError as exc:
            raise ToolError(f"invalid arguments: {format_validation(exc)}") from None
        except anyio.get_cancelled_exc_class():
            raise
        except Exception as exc:  # a bug: log it, tell the model the state did not change
            log.exception("tool %s crashed", fn.__name__)
            raise ToolError(f"internal error in {fn.__name__} ({type(exc).__name__}); nothing was changed. "
                            "Try different arguments; if it persists, report it.") from None

    return wrapper


async def run_blocking(ctx: Context | None, work: Callable[..., Any], *args, **kwargs) -> Any:
    """Run CPU-heavy core work off the event loop, forwarding progress to the client and honouring
    cancellation.

    ``progress`` (when the work takes it) reports to the client; ``should_stop`` (when the work takes
    it) turns true once the client cancels (``notifications/cancelled``, a timeout, a dropped
    connection): the thread cannot be interrupted, so the work checks it between steps and stops,
    instead of running to completion for nobody.
    """
    cancelled = threading.Event()

    def progress(done: float, total: float, message: str) -> None:
        if ctx is None or cancelled.is_set():
            return
        try:
            anyio.from_thread.run(ctx.report_progress, float(done), float(total), message)
        except Exception:  # progress is best effort (no token, closed stream)
            pass

    if "progress" in kwargs:
        kwargs["progress"] = progress
    if _takes(work, "should_stop"):
        kwargs["should_stop"] = cancelled.is_set
    try:
        return await anyio.to_thread.run_sync(functools.partial(work, *args, **kwargs), abandon_on_cancel=True)
    except anyio.get_cancelled_exc_class():
        cancelled.set()
        raise


def _takes(fn: Callable[..., Any], name: str) -> bool:
    try:
        return name in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
