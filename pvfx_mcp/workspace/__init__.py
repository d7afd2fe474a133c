"""On-disk persistence (atomic writes) and the path policy (allowed roots)."""

from pvfx_mcp.workspace.atomic import atomic_write_bytes, atomic_write_text, commit_temp, temp_path_for
from pvfx_mcp.workspace.paths import (
    ENV_ALLOWED_ROOTS,
    AllowedRoots,
    PathNotAllowed,
    check_output_name,
    safe_output_path,
)
from pvfx_mcp.workspace.store import (
    ENV_WORKSPACE,
    SelectionRecord,
    Workspace,
    WorkspaceState,
    WorkspaceWriteError,
    check_id,
    default_workspace_root,
)

__all__ = [
    "AllowedRoots",
    "ENV_ALLOWED_ROOTS",
    "ENV_WORKSPACE",
    "PathNotAllowed",
    "SelectionRecord",
    "Workspace",
    "WorkspaceState",
    "WorkspaceWriteError",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_id",
    "check_output_name",
    "commit_temp",
    "default_workspace_root",
    "safe_output_path",
    "temp_path_for",
]
