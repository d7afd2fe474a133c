"""What a client shows about the server: tool titles and clean descriptions, resource names, the tool count."""

from __future__ import annotations

import pytest
from mcp import Client

from pvfx_mcp import __version__

MAX_TOOLS = 25  # the model-visible tool budget (more tools cost every prompt and blur the choice)


@pytest.mark.anyio
async def test_tools_have_titles_and_clean_descriptions(make_server):
    async with Client(make_server()) as c:
        tools = (await c.list_tools()).tools
        assert c.server_info.name == "pvfx" and c.server_info.version == __version__
    assert 15 <= len(tools) <= MAX_TOOLS
    for t in tools:
        assert t.title and t.title[0].isupper(), t.name
        assert t.annotations is not None and t.annotations.title == t.title
        text = t.description
        assert text and text == text.strip(), t.name
        # No line keeps the source's indentation (docstrings are dedented before they are sent).
        assert not [line for line in text.splitlines() if line.startswith("  ")], (t.name, text)


@pytest.mark.anyio
async def test_resources_have_readable_names(make_server):
    async with Client(make_server()) as c:
        templates = (await c.list_resource_templates()).resource_templates
    by_uri = {t.uri_template: t for t in templates}
    assert set(by_uri) == {"pvfx://scenes{?name}", "pvfx://scene/{scene_id}", "pvfx://animation/{animation_id}",
                           "pvfx://render/{object_id}/latest"}
    for t in templates:
        assert t.title and " " in t.title and "_" not in t.name and "resource" not in t.name, t
        assert t.description and t.mime_type
