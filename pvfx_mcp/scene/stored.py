"""Activations between the stored (PLY) parameters and the activated cloud.

A PLY stores opacity logits, log-scales and raw (not unit) quaternions; the
cloud holds sigmoid(opacity), exp(scale) and unit quaternions. Neither map is
bit-exactly invertible in float32, so a loaded cloud keeps the stored arrays in
``cloud.extra`` under the private keys below. ``save_ply`` writes a stored
array back only where activating it again reproduces the cloud's current
array bit for bit, i.e. where nobody changed that parameter since loading;
everything else goes through the inverse activation. ``subset`` and ``copy``
carry these keys along like any other per-Gaussian array.
"""

from __future__ import annotations

import numpy as np

RAW_OPACITY = "_raw_opacity"  # (N,) logit
RAW_SCALES = "_raw_scales"  # (N, 3) log-scale
RAW_QUATS = "_raw_quats"  # (N, 4) as stored (w, x, y, z), not normalised
RAW_KEYS = (RAW_OPACITY, RAW_SCALES, RAW_QUATS)

# Logit of an opacity of exactly 1 (or 0) is infinite; the Inria/antimatter15
# converters clamp it to +-9.21034 (= logit(1 - 1e-4)).
LOGIT_CLAMP = 9.21034


def is_private_key(name: str) -> bool:
    return name.startswith("_raw_")


def sigmoid(x: np.ndarray) -> np.ndarray:
    x64 = x.astype(np.float64)
    return (1.0 / (1.0 + np.exp(-x64))).astype(np.float32)


def logit(p: np.ndarray) -> np.ndarray:
    p64 = np.clip(p.astype(np.float64), 1e-12, 1.0 - 1e-12)
    out = np.log(p64) - np.log1p(-p64)
    return np.clip(out, -LOGIT_CLAMP, LOGIT_CLAMP).astype(np.float32)


def exp_scales(log_s: np.ndarray) -> np.ndarray:
    return np.exp(log_s.astype(np.float64)).astype(np.float32)


def log_scales(s: np.ndarray) -> np.ndarray:
    return np.log(np.maximum(s.astype(np.float64), 1e-30)).astype(np.float32)


def normalize_quats(q: np.ndarray) -> np.ndarray:
    """Unit quaternions; a zero-length one becomes the identity (1, 0, 0, 0)."""
    q64 = q.astype(np.float64)
    norm = np.linalg.norm(q64, axis=1, keepdims=True)
    zero = norm[:, 0] < 1e-12
    out = q64 / np.where(norm < 1e-12, 1.0, norm)
    out[zero] = (1.0, 0.0, 0.0, 0.0)
    return out.astype(np.float32)


def stored_or_inverse(current: np.ndarray, raw: np.ndarray | None, activate, inverse) -> np.ndarray:
    """The stored array if it still activates to ``current`` exactly, else inverse(current)."""
    if raw is not None and raw.shape == current.shape:
        if np.array_equal(activate(raw), current):
            return raw
    return inverse(current)
