"""Stage instructions for the PromptVFX loop, as markdown files.

The MCP server serves each as a prompt and quotes them in tool results where
the model needs them. ``render(name, **values)`` fills ``{placeholders}``
(for example ``{contract}`` with the field-function contract).
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

_DIR = Path(__file__).resolve().parent

STAGES = {
    "design": "Break the user's description into timed phases.",
    "behaviour": "For each phase, say what centres, colours and opacities do.",
    "field_code": "Write the field functions (centers/colors/opacities) for the plan.",
    "scoring": "Score rendered frames of a hypothesis 0-100 against the description.",
    "refine_auto": "Compare frames with the description and rewrite the fields.",
    "refine_feedback": "Rewrite the fields to follow the user's feedback.",
    "particles": "Emitters (smoke, fire, sparks, snow) and debris that lands: worked field programs.",
}


@cache
def load(name: str) -> str:
    if name not in STAGES:
        raise KeyError(f"unknown prompt {name!r}; known: {', '.join(STAGES)}")
    return (_DIR / f"{name}.md").read_text(encoding="utf-8")


def render(name: str, **values: str) -> str:
    """The stage text with ``{key}`` placeholders filled; unknown keys stay as they are."""
    text = load(name)
    for key, value in values.items():
        text = text.replace("{" + key + "}", value)
    return text
