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
    """The cloud with dirty Gaussians dropped and clamps made, and notes saying so.

    ``cloud`` is a reader's fresh result: clamps are made in place (a dropped Gaussian means a copy).
    """
    n = cloud.n
    drops = _drop_masks(cloud)
    drop = np.zeros(n, bool)
    for _, mask in drops:
        drop |= mask
    kept = int(n - drop.sum())
    if kept == 0:
        reasons = "; ".join(f"{int(m.sum()):,} with {what}" for what, m in drops if m.any())
        raise SceneFormatError(f"{path}: none of its {n:,} Gaussians is usable ({reasons}); this is not a scene")
    out = cloud.subset(~drop) if drop.any() else cloud
    notes = []
    if drop.any():
        reasons = ", ".join(f"{int(m.sum()):,} with {what}" for what, m in drops if m.any())
        notes.append(f"dropped {int(drop.sum()):,} of {n:,} Gaussians ({reasons}); {kept:,} kept")
    clamps = _clamp(out)
    if clamps:
        notes.append("clamped " + "; ".join(clamps))
    return out, notes


def _drop_masks(cloud: GaussianCloud) -> list[tuple[str, np.ndarray]]:
    """(reason, mask) of Gaussians to drop; one cheap reduction per array, the details only where it fires."""
    raw_op = cloud.extra.get(stored.RAW_OPACITY)
    raw_s = cloud.extra.get(stored.RAW_SCALES)
    raw_q = cloud.extra.get(stored.RAW_QUATS)
    out = []
    with np.errstate(all="ignore"):
        reach = np.abs(cloud.means).max(axis=1)  # NaN where any coordinate is NaN
        if not (reach <= COORD_LIMIT).all():
            finite = np.isfinite(cloud.means).all(axis=1)
            out.append(("a non-finite position", ~finite))
            out.append((f"a coordinate beyond +-{COORD_LIMIT:.0e}", finite & ~(reach <= COORD_LIMIT)))
        out.append(("a NaN opacity", np.isnan(cloud.opacities if raw_op is None else raw_op)))
        if raw_op is not None:
            out.append(("an opacity logit of -inf (invisible)", raw_op == -np.inf))
        s_hi, s_lo = cloud.scales.max(axis=1), cloud.scales.min(axis=1)
        s_bad = ~(s_hi <= SCALE_LIMIT) | ~(s_lo >= 0)
        if raw_s is not None:
            raw_hi = raw_s.max(axis=1)
            s_bad |= np.isnan(raw_hi) | (raw_hi == np.inf) | np.isnan(raw_s.min(axis=1))
        out.append(("a NaN, negative, infinite or huge scale", s_bad))
        q_bad = ~np.isfinite(cloud.quats.sum(axis=1))
        if raw_q is not None:
            q_bad |= ~np.isfinite(raw_q.sum(axis=1, dtype=np.float64))
        out.append(("a non-finite rotation", q_bad))
        out.append(("a non-finite colour", ~np.isfinite(cloud.sh[:, 0, :].sum(axis=1, dtype=np.float64))))
    return out


def _clamp(cloud: GaussianCloud) -> list[str]:
    """Clamp in place what can be kept; the stored arrays first, the activated values recomputed from them."""
    clamps = []
    raw_op = cloud.extra.get(stored.RAW_OPACITY)
    raw_s = cloud.extra.get(stored.RAW_SCALES)
    with np.errstate(all="ignore"):
        if raw_op is not None and raw_op.max() == np.inf:
            hot = raw_op == np.inf
            raw_op[hot] = stored.LOGIT_CLAMP
            cloud.opacities[hot] = stored.sigmoid(raw_op[hot])
            clamps.append(f"{int(hot.sum()):,} opacity logits of +inf to {stored.LOGIT_CLAMP}")
        if cloud.scales.min() <= 0 or (raw_s is not None and raw_s.min() == -np.inf):
            flat = cloud.scales <= 0
            if raw_s is not None:
                flat |= raw_s == -np.inf
            rows = flat.any(axis=1)
            if raw_s is not None:
                raw_s[flat] = np.float32(np.log(SCALE_FLOOR))
                cloud.scales[rows] = stored.exp_scales(raw_s[rows])
            else:
                cloud.scales[flat] = np.float32(SCALE_FLOOR)
            clamps.append(f"{int(rows.sum()):,} zero scales (log-scale -inf) to {SCALE_FLOOR:g}")
        rest = cloud.sh[:, 1:, :]
        if rest.size and not np.isfinite(rest.sum(dtype=np.float64)):
            bad_rest = ~np.isfinite(rest)
            if bad_rest.any():
                rows = int(bad_rest.any(axis=(1, 2)).sum())
                rest[bad_rest] = 0.0
                clamps.append(f"non-finite higher SH coefficients of {rows:,} Gaussians to 0")
    return clamps


