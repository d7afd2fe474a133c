"""The workspace: everything a session acknowledged, kept on disk.

Location: ``Workspace(root)``; ``default_workspace_root()`` is
``$PVFX_WORKSPACE`` if set, else ``$XDG_DATA_HOME/pvfx/workspace``, else
``~/.local/share/pvfx/workspace``.

Layout (one small file per record, each written atomically, so a server
killed at any instant restarts with every acknowledged record and never a
half-written file)::

    workspace.json                      format marker
    scenes/<scene_id>.json              how to reload a scene: source path, up axis,
                                        centring (not a copy of the data); the
                                        built-in default by name
    selections/<scene_id>/<sel_id>.npz  indices (or packed bits) + meta JSON (name, recipe)
    animations/<anim_id>.json           {"owner": ..., "animation": Animation.model_dump(mode="json")}
    jobs/<job_id>.json                  export job records (state, progress, owner, output folder)
    exports/                            videos, PLY frames, bundles
    renders/                            latest renders

A record counts as acknowledged once its ``save_*`` call returned. A save that
fails (a full disk, a read-only folder) raises ``WorkspaceWriteError`` and
leaves the previous record in place.
"""

from __future__ import annotations

import functools
import io
import json
import os
import re
import secrets
import threading
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pvfx_mcp.errors import InvalidArgument, NotFoundError, PvfxError
from pvfx_mcp.workspace.atomic import (
    atomic_unlink,
    atomic_write_bytes,
    atomic_write_text,
    is_temp_name,
    remove_stale_temps,
)
from pvfx_mcp.workspace.paths import safe_output_path

ENV_WORKSPACE = "PVFX_WORKSPACE"
FORMAT = "pvfx-workspace"
FORMAT_VERSION = 1

_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


class WorkspaceWriteError(PvfxError):
    """The workspace could not store a record (disk full, permissions): nothing was changed."""


def _saves(what: str):
    """Turn an OSError of a save into a WorkspaceWriteError that says what to do."""

    def wrap(fn):
        @functools.wraps(fn)
        def save(self, *args, **kwargs):
            try:
                return fn(self, *args, **kwargs)
            except OSError as exc:
                reason = exc.strerror or type(exc).__name__
                raise WorkspaceWriteError(
                    f"could not save the {what} in the workspace {self.root} ({reason}); nothing was changed. "
                    f"Free some disk space (or set {ENV_WORKSPACE} to another folder) and call again") from None
        return save

    return wrap


def default_workspace_root(environ: dict[str, str] | None = None) -> Path:
    env = os.environ if environ is None else environ
    if env.get(ENV_WORKSPACE):
        return Path(os.path.expanduser(env[ENV_WORKSPACE]))
    data_home = env.get("XDG_DATA_HOME") or os.path.join(os.path.expanduser("~"), ".local", "share")
    return Path(data_home) / "pvfx" / "workspace"


def check_id(value: str, what: str = "id") -> str:
    """Ids become file names: letters, digits, '_' and '-' only."""
    if not isinstance(value, str) or not _ID.match(value):
        raise InvalidArgument(
            f"{what} {value!r} is not valid: use 1-64 letters, digits, '_' or '-', starting with a letter or digit"
        )
    return value


class SelectionRecord(NamedTuple):
    indices: np.ndarray  # (M,) int64, sorted unique indices into the scene's Gaussians
    meta: dict[str, Any]  # name, recipe, ... as saved


class WorkspaceState(NamedTuple):
    scenes: dict[str, dict[str, Any]]
    selections: dict[tuple[str, str], SelectionRecord]  # (scene_id, sel_id) -> record
    animations: dict[str, str]  # anim_id -> JSON text (Animation.model_validate_json)


class Workspace:
    def __init__(self, root: str | os.PathLike | None = None):
        self.root = Path(root) if root is not None else default_workspace_root()
        self._lock = threading.Lock()
        self._issued: set[str] = set()
        try:
            for sub in ("scenes", "selections", "animations", "jobs", "exports", "renders"):
                (self.root / sub).mkdir(parents=True, exist_ok=True)
            marker = self.root / "workspace.json"
            if not marker.exists():
                atomic_write_text(marker, json.dumps({"format": FORMAT, "version": FORMAT_VERSION}))
        except OSError as exc:
            raise PvfxError(
                f"cannot use workspace {self.root}: {exc.strerror or exc}; "
                f"set {ENV_WORKSPACE} to a writable directory"
            ) from None
        remove_stale_temps(self.root)

    # --- folders -------------------------------------------------------
    def export_dir(self) -> Path:
        return self.root / "exports"

    def render_dir(self) -> Path:
        return self.root / "renders"

    def export_path(self, name: str, suffixes: tuple[str, ...] | None = None) -> Path:
        """Where an export called ``name`` goes (checked by the path policy)."""
        return safe_output_path(self.export_dir(), name, suffixes)

    @_saves("render")
    def save_render(self, name: str, data: bytes) -> Path:
        """Keep a render's encoded bytes (PNG/JPEG) under ``renders/``, atomically."""
        return atomic_write_bytes(safe_output_path(self.render_dir(), name, (".png", ".jpg", ".jpeg")), data)

    def _scene_path(self, scene_id: str) -> Path:
        return self.root / "scenes" / f"{check_id(scene_id, 'scene id')}.json"

    def _selection_path(self, scene_id: str, sel_id: str) -> Path:
        return self.root / "selections" / check_id(scene_id, "scene id") / f"{check_id(sel_id, 'selection id')}.npz"

    def _animation_path(self, anim_id: str) -> Path:
        return self.root / "animations" / f"{check_id(anim_id, 'animation id')}.json"

    # --- ids -----------------------------------------------------------
    def new_id(self, prefix: str) -> str:
        """A short id such as ``scn_1a2b3c``, unique in this workspace."""
        check_id(prefix, "id prefix")
        with self._lock:
            for _ in range(1000):
                candidate = f"{prefix}_{secrets.token_hex(3)}"
                if candidate not in self._issued and not self._id_on_disk(candidate):
                    self._issued.add(candidate)
                    return candidate
        raise PvfxError(f"could not find a free id with prefix {prefix!r}")

    def _id_on_disk(self, ident: str) -> bool:
        if (self.root / "scenes" / f"{ident}.json").exists():
            return True
        if (self.root / "animations" / f"{ident}.json").exists():
            return True
        if (self.root / "selections" / ident).exists():
            return True
        return any((d / f"{ident}.npz").exists() for d in (self.root / "selections").iterdir() if d.is_dir())

    # --- scenes --------------------------------------------------------
    @_saves("scene record")
    def save_scene_record(self, scene_id: str, record: dict[str, Any]) -> None:
        """``record``: e.g. {"source": "/abs/plant.ply" or "builtin:NAME", "up": "-y", "center": false}."""
        atomic_write_text(self._scene_path(scene_id), json.dumps(record, sort_keys=True))

    def delete_scene(self, scene_id: str) -> None:
        """Forget a scene and its selections."""
        atomic_unlink(self._scene_path(scene_id))
        sel_dir = self.root / "selections" / scene_id
        if sel_dir.is_dir():
            for p in sel_dir.glob("*.npz"):
                atomic_unlink(p)

    # --- selections ----------------------------------------------------
    @_saves("selection")
    def save_selection(
        self,
        scene_id: str,
        sel_id: str,
        indices: np.ndarray,
        meta: dict[str, Any] | None = None,
        n_total: int | None = None,
    ) -> None:
        """Store a selection: integer indices or a boolean mask.

        With ``n_total`` (the scene's Gaussian count, implied by a mask) the
        smaller of uint32 indices and a packed bit mask is stored.
        """
        arr = np.asarray(indices)
        if arr.dtype == bool:
            n_total = int(arr.shape[0])
            idx = np.flatnonzero(arr)
        else:
            if arr.size and not np.issubdtype(arr.dtype, np.integer):
                raise InvalidArgument("selection indices must be integers or a boolean mask")
            idx = arr.astype(np.int64).ravel()
            if idx.size > 1 and not bool(np.all(idx[1:] > idx[:-1])):  # selections come sorted: O(n), not a sort
                idx = np.unique(idx)
            if idx.size and idx[0] < 0:
                raise InvalidArgument("selection indices must be >= 0")
            if n_total is not None and idx.size and idx[-1] >= n_total:
                raise InvalidArgument(f"selection index {int(idx[-1])} >= scene size {n_total}")
        meta = dict(meta or {})
        buf = io.BytesIO()
        meta_json = np.frombuffer(json.dumps(meta, sort_keys=True).encode("utf-8"), dtype=np.uint8)
        if n_total is not None and (n_total + 7) // 8 < 4 * idx.size:
            mask = np.zeros(n_total, dtype=bool)
            mask[idx] = True
            np.savez(buf, bits=np.packbits(mask), n_total=np.int64(n_total), meta=meta_json)
        else:
            np.savez(buf, indices=idx.astype(np.uint32), meta=meta_json)
        atomic_write_bytes(self._selection_path(scene_id, sel_id), buf.getvalue())

    def delete_selection(self, scene_id: str, sel_id: str) -> None:
        atomic_unlink(self._selection_path(scene_id, sel_id))

    @staticmethod
    def _read_selection(path: Path) -> SelectionRecord:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(z["meta"].tobytes().decode("utf-8"))
            if "bits" in z:
                n = int(z["n_total"])
                mask = np.unpackbits(z["bits"], count=n).astype(bool)
                idx = np.flatnonzero(mask).astype(np.int64)
            else:
                idx = z["indices"].astype(np.int64)
        return SelectionRecord(idx, meta)

    def load_selection(self, scene_id: str, sel_id: str) -> SelectionRecord:
        path = self._selection_path(scene_id, sel_id)
        if not path.exists():
            raise NotFoundError(f"selection {sel_id!r} of scene {scene_id!r} is not in the workspace")
        return self._read_selection(path)

    # --- animations ----------------------------------------------------
    @_saves("animation")
    def save_animation(self, anim_id: str, json_text: str) -> None:
        """``json_text`` is ``Animation.model_dump_json()``; checked to be JSON."""
        try:
            json.loads(json_text)
        except (TypeError, ValueError) as exc:
            raise InvalidArgument(f"animation {anim_id!r}: not valid JSON ({exc})") from None
        atomic_write_text(self._animation_path(anim_id), json_text)

    def delete_animation(self, anim_id: str) -> None:
        atomic_unlink(self._animation_path(anim_id))

    # --- jobs ----------------------------------------------------------
    def _job_path(self, job_id: str) -> Path:
        return self.root / "jobs" / f"{check_id(job_id, 'job id')}.json"

    @_saves("job record")
    def save_job(self, job_id: str, record: dict[str, Any] | None) -> None:
        """Store a job's record (``None`` forgets it)."""
        if record is None:
            atomic_unlink(self._job_path(job_id))
        else:
            atomic_write_text(self._job_path(job_id), json.dumps(record, sort_keys=True, default=str))

    def load_jobs(self) -> list[dict[str, Any]]:
        out = []
        folder = self.root / "jobs"
        for p in sorted(folder.glob("*.json")) if folder.is_dir() else ():
            if is_temp_name(p.name):
                continue
            try:
                rec = json.loads(p.read_text("utf-8"))
                if isinstance(rec, dict) and rec.get("job_id") == p.stem:
                    out.append(rec)
            except (OSError, ValueError):
                continue
        return out

    # --- reload --------------------------------------------------------
    def load_all(self) -> WorkspaceState:
        """Every record on disk. Unreadable records (written by another
        program, a foreign version) are skipped and listed in ``self.skipped``."""
        self.skipped: list[tuple[Path, str]] = []
        scenes: dict[str, dict[str, Any]] = {}
        for p in sorted((self.root / "scenes").glob("*.json")):
            if is_temp_name(p.name):
                continue
            try:
                scenes[p.stem] = json.loads(p.read_text("utf-8"))
            except (OSError, ValueError) as exc:
                self.skipped.append((p, str(exc)))
        selections: dict[tuple[str, str], SelectionRecord] = {}
        for d in sorted((self.root / "selections").iterdir()):
            if not d.is_dir():
                continue
            for p in sorted(d.glob("*.npz")):
                if is_temp_name(p.name):
                    continue
                try:
                    selections[(d.name, p.stem)] = self._read_selection(p)
                except (OSError, ValueError, KeyError) as exc:
                    self.skipped.append((p, str(exc)))
        animations: dict[str, str] = {}
        for p in sorted((self.root / "animations").glob("*.json")):
            if is_temp_name(p.name):
                continue
            try:
                text = p.read_text("utf-8")
                json.loads(text)
                animations[p.stem] = text
            except (OSError, ValueError) as exc:
                self.skipped.append((p, str(exc)))
        return WorkspaceState(scenes, selections, animations)
