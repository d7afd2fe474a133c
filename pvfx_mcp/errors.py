"""User-facing errors shared by the core, the CLI and the MCP layer.

Anything a user or a model can fix is a ``PvfxError`` whose message says what
went wrong and what to do; the CLI prints it without a traceback and the MCP
layer turns it into a tool error the model can read.
"""


class PvfxError(Exception):
    """A failure the caller can act on; the message is shown as is."""


class SceneFormatError(PvfxError):
    """A scene file is missing, unreadable, or not a 3DGS scene."""


class NotFoundError(PvfxError):
    """An id (scene, selection, animation, hypothesis, job) does not exist."""


class InvalidArgument(PvfxError):
    """An argument is out of range or inconsistent."""


class RenderCancelled(PvfxError):
    """The client cancelled the call; the work stopped between two steps (cells, views)."""
