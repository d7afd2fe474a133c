"""Dirty data: what a trainer leaves behind is dropped or clamped, and counted; only nothing usable is refused.

One policy for every format, applied after decoding (on the file-frame cloud):

- **dropped**: a non-finite position or one beyond +-1e8 (3e38 is no place),
  a NaN opacity or one whose logit is -inf (invisible anyway), a NaN or
  infinite scale or one above 1e8, a non-finite rotation or base colour;
- **clamped**: a logit of +inf to the largest finite one trainers store
  (+-9.21, opacity 0.9999), a log-scale of -inf (scale 0, a flat splat) to
  log(1e-12), non-finite higher SH coefficients to 0 (the base colour stays).

Where a stored (PLY) array is kept for bit-exact writes, the clamp is made in
it and the activated value recomputed from it, so every untouched Gaussian
still writes back bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pvfx_mcp.errors import SceneFormatError
from pvfx_mcp.scene import stored
from pvfx_mcp.scene.model import GaussianCloud

COORD_LIMIT = 1e8
SCALE_LIMIT = 1e8
SCALE_FLOOR = 1e-12


def clean(cloud: GaussianCloud, path: Path | str) -> tuple[GaussianCloud, list[str]]:
    n = cloud.n
    raw_op = cloud.extra.get(stored.RAW_OPACITY)
    raw_s = cloud.extra.get(stored.RAW_SCALES)
    raw_q = cloud.extra.get(stored.RAW_QUATS)
    drops: list[tuple[str, np.ndarray]] = []
    clamps: list[str] = []
    with np.errstate(all="ignore"):
        means = cloud.means
        drops.append(("a non-finite position", ~np.isfinite(means).all(axis=1)))
        drops.append((f"a coordinate beyond +-{COORD_LIMIT:.0e}",
                      np.isfinite(means).all(axis=1) & (np.abs(means) > COORD_LIMIT).any(axis=1)))
        op_nan = np.isnan(cloud.opacities) if raw_op is None else np.isnan(raw_op)
        drops.append(("a NaN opacity", op_nan))
        if raw_op is not None:
            drops.append(("an opacity logit of -inf (invisible)", raw_op == -np.inf))
        scales = cloud.scales
        s_bad = np.isnan(scales).any(axis=1) | ~(scales <= SCALE_LIMIT).all(axis=1) | (scales < 0).any(axis=1)
        if raw_s is not None:
            s_bad |= np.isnan(raw_s).any(axis=1) | (raw_s == np.inf).any(axis=1)
        drops.append(("a NaN, negative, infinite or huge scale", s_bad))
        q_bad = ~np.isfinite(cloud.quats).all(axis=1)
        if raw_q is not None:
            q_bad |= ~np.isfinite(raw_q).all(axis=1)
        drops.append(("a non-finite rotation", q_bad))
        drops.append(("a non-finite colour", ~np.isfinite(cloud.sh[:, 0, :]).all(axis=1)))

    drop = np.zeros(n, bool)
    for _, mask in drops:
        drop |= mask
    kept = int(n - drop.sum())
    if kept == 0:
        reasons = "; ".join(f"{int(m.sum()):,} with {what}" for what, m in drops if m.any())
        raise SceneFormatError(f"{path}: none of its {n:,} Gaussians is usable ({reasons}); this is not a scene")
    # subset() and copy() give arrays of our own: the clamps below never edit a caller's arrays.
    if drop.any():
        out = cloud.subset(~drop)
    elif _needs_clamp(cloud):
        out = cloud.copy()
    else:
        out = cloud

    raw_op = out.extra.get(stored.RAW_OPACITY)
    raw_s = out.extra.get(stored.RAW_SCALES)
    with np.errstate(all="ignore"):
        if raw_op is not None:
            hot = raw_op == np.inf
            if hot.any():
                raw_op[hot] = stored.LOGIT_CLAMP
                out.opacities[hot] = stored.sigmoid(raw_op[hot])
                clamps.append(f"{int(hot.sum()):,} opacity logits of +inf to {stored.LOGIT_CLAMP}")
        flat = out.scales <= 0
        if raw_s is not None:
            flat |= raw_s == -np.inf
        if flat.any():
            rows = flat.any(axis=1)
            if raw_s is not None:
                raw_s[flat] = np.float32(np.log(SCALE_FLOOR))
                out.scales[rows] = stored.exp_scales(raw_s[rows])
            else:
                out.scales[flat] = np.float32(SCALE_FLOOR)
            clamps.append(f"{int(rows.sum()):,} zero scales (log-scale -inf) to {SCALE_FLOOR:g}")
        rest = out.sh[:, 1:, :]
        bad_rest = ~np.isfinite(rest)
        if bad_rest.any():
            rows = int(bad_rest.any(axis=(1, 2)).sum())
            rest[bad_rest] = 0.0
            clamps.append(f"non-finite higher SH coefficients of {rows:,} Gaussians to 0")

    notes = []
    if drop.any():
        reasons = ", ".join(f"{int(m.sum()):,} with {what}" for what, m in drops if m.any())
        notes.append(f"dropped {int(drop.sum()):,} of {n:,} Gaussians ({reasons}); {kept:,} kept")
    if clamps:
        notes.append("clamped " + "; ".join(clamps))
    return out, notes


def _needs_clamp(cloud: GaussianCloud) -> bool:
    raw_op = cloud.extra.get(stored.RAW_OPACITY)
    raw_s = cloud.extra.get(stored.RAW_SCALES)
    with np.errstate(all="ignore"):
        return bool(
            (raw_op is not None and (raw_op == np.inf).any())
            or (cloud.scales <= 0).any()
            or (raw_s is not None and (raw_s == -np.inf).any())
            or not np.isfinite(cloud.sh[:, 1:, :]).all()
        )
