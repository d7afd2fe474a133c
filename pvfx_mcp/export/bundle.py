"""Animation bundles: one zip that holds an animation and what it refers to.

``bundle.json``: {"format": "pvfx-bundle", "version": 1, "animation": the
``Animation`` model dump (plan revisions, every version's code, scores,
diagnostics), "scene": the scene reference (source path or builtin name, up
axis, centring), "selection": {"count", "n_total", "meta"}, "extras": {...}};
``selection.npy``: the selected Gaussian indices (int64). Loading validates
the animation back into the pydantic model.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pvfx_mcp.errors import InvalidArgument, PvfxError
from pvfx_mcp.workspace.atomic import atomic_write_bytes

FORMAT = "pvfx-bundle"
VERSION = 1


@dataclass
class Bundle:
    animation: Any  # an Animation (or the model class passed to load_bundle)
    scene: dict[str, Any]
    selection: np.ndarray | None  # int64 indices
    selection_meta: dict[str, Any] = field(default_factory=dict)
    extras: dict[str, Any] = field(default_factory=dict)


def bundle_bytes(
    animation,
    scene: dict[str, Any],
    selection: np.ndarray | None = None,
    selection_meta: dict[str, Any] | None = None,
    extras: dict[str, Any] | None = None,
) -> bytes:
    anim = animation.model_dump(mode="json") if hasattr(animation, "model_dump") else dict(animation)
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION, "animation": anim, "scene": dict(scene),
                           "extras": dict(extras or {})}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        if selection is not None:
            idx = np.asarray(selection)
            idx = np.flatnonzero(idx) if idx.dtype == bool else idx.astype(np.int64).ravel()
            doc["selection"] = {"count": int(idx.size), "meta": dict(selection_meta or {})}
            npy = io.BytesIO()
            np.save(npy, idx, allow_pickle=False)
            zf.writestr("selection.npy", npy.getvalue())
        zf.writestr("bundle.json", json.dumps(doc, indent=1, sort_keys=True))
    return buf.getvalue()


def write_bundle(path: str | os.PathLike, animation, scene: dict[str, Any], selection: np.ndarray | None = None,
                 selection_meta: dict[str, Any] | None = None, extras: dict[str, Any] | None = None) -> Path:
    """Write the bundle zip atomically; returns the path."""
    return atomic_write_bytes(path, bundle_bytes(animation, scene, selection, selection_meta, extras))


def load_bundle(path: str | os.PathLike, model=None) -> Bundle:
    """Read a bundle; ``model`` defaults to ``pvfx_mcp.animation.model.Animation``."""
    if model is None:
        from pvfx_mcp.animation.model import Animation as model
    p = Path(path)
    try:
        with zipfile.ZipFile(p) as zf:
            doc = json.loads(zf.read("bundle.json"))
            sel = None
            if "selection.npy" in zf.namelist():
                sel = np.load(io.BytesIO(zf.read("selection.npy")), allow_pickle=False)
    except FileNotFoundError:
        raise PvfxError(f"{p}: no such bundle") from None
    except (zipfile.BadZipFile, KeyError, ValueError) as exc:
        raise InvalidArgument(f"{p} is not a pvfx animation bundle ({exc})") from None
    if doc.get("format") != FORMAT:
        raise InvalidArgument(f"{p} is not a pvfx animation bundle (format {doc.get('format')!r})")
    if int(doc.get("version", 0)) > VERSION:
        raise InvalidArgument(f"{p} was written by a newer pvfx (bundle version {doc['version']}); upgrade pvfx")
    from pydantic import ValidationError

    try:
        anim = model.model_validate(doc["animation"])
    except ValidationError as exc:
        raise InvalidArgument(f"{p}: the animation in the bundle is invalid: {exc.errors()[0].get('msg')}") from None
    meta = (doc.get("selection") or {}).get("meta", {})
    return Bundle(anim, doc.get("scene", {}), sel, meta, doc.get("extras", {}))
