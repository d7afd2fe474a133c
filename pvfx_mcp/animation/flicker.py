"""Flicker: frame-to-frame change that no smooth motion explains.

At each probe time t the fields are evaluated at t - d, t, t + d (d = 0.01 s)
and at the next rendered frame t + F (F = 1/30 s). d is 10 ms, not smaller:
the executor returns float32, and the second difference divides its rounding
error by d^2 (an object 10 units from the origin would read as "flicker" with
d = 1 ms). A smooth field is predicted
to second order from the three close samples,
    f(t + F) ~ f(t) + F v + F^2 a / 2,  v = (f(t+d) - f(t-d)) / 2d,  a = (f(t+d) - 2 f(t) + f(t-d)) / d^2,
so its residual |f(t+F) - prediction| is tiny. Noise re-drawn per frame (or
anything time-hashed) is not: either the jump falls between t and t + F
(residual = the jump) or inside the close samples (the extrapolation explodes).
Fast smooth motion leaves a third-order residual (a ball rolling at 10 rad/s:
F^2 w^2 / 6, about 2% of its step per frame), so a Gaussian's threshold is also
at least ``STEP_SHARE`` of its predicted step |v| F; re-drawn noise leaves a
residual of the jump itself with no step (v ~ 0), or several times the step
(the extrapolation through a jump), and stays above it.

Per attribute and probe time we take the share of Gaussians whose residual is
above a threshold (centres: 0.2% of the selection's largest extent; colours and
opacities: 0.01 in [0, 1] units). The attribute is flagged when at least
``FLAG_SHARE_OF_TIMES`` of the probe times (and at least 2) have more than
``FLAG_POINT_SHARE`` of the Gaussians above it. Only *recurrent* outliers
count: a Gaussian above the threshold at fewer than ``RECURRENT_PROBES``
probe times is a kink (a piece of debris landing on the floor, a bounce
touching down), which smooth motion with a collision explains; re-drawn
noise hits the same Gaussians at probe after probe.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

DELTA_S = 0.01
FRAME_STEP_S = 1.0 / 30.0
CENTERS_THRESHOLD_REL = 0.002
VALUE_THRESHOLD = 0.01
FLAG_POINT_SHARE = 0.02
FLAG_SHARE_OF_TIMES = 0.2
N_PROBES = 16
RECURRENT_PROBES = 3
STEP_SHARE = 0.25  # a residual below this share of the predicted step per frame is smooth motion


@dataclass
class AttributeFlicker:
    attribute: str
    flagged: bool
    score: float  # mean over probe times of the share of Gaussians flickering
    threshold: float  # residual threshold used (scene units for centres)
    times: list[float] = field(default_factory=list)  # probe times where flicker was seen

    def to_dict(self) -> dict:
        return {
            "attribute": self.attribute,
            "flagged": self.flagged,
            "score": round(self.score, 4),
            "threshold": round(self.threshold, 6),
            "times": [round(t, 3) for t in self.times],
        }


def residual_norms(f_minus, f0, f_plus, f_frame, delta: float, frame_step: float) -> np.ndarray:
    """Per-Gaussian |f(t+F) - second-order prediction|; inputs (M, C) or (M,)."""
    f_minus, f0, f_plus, f_frame = (np.asarray(a, np.float64) for a in (f_minus, f0, f_plus, f_frame))
    v = (f_plus - f_minus) / (2 * delta)
    a = (f_plus - 2 * f0 + f_minus) / (delta * delta)
    r = f_frame - (f0 + frame_step * v + 0.5 * frame_step**2 * a)
    return np.abs(r) if r.ndim == 1 else np.linalg.norm(r, axis=-1)


def step_norms(f_minus, f_plus, delta: float, frame_step: float) -> np.ndarray:
    """Per-Gaussian |v| F: how far the smooth prediction moves it in one frame."""
    d = (np.asarray(f_plus, np.float64) - np.asarray(f_minus, np.float64)) * (frame_step / (2 * delta))
    return np.abs(d) if d.ndim == 1 else np.linalg.norm(d, axis=-1)


def attribute_flicker(attribute: str, probe_times, residuals: list[np.ndarray], threshold: float,
                      steps: list[np.ndarray] | None = None) -> AttributeFlicker:
    """``steps``: per probe, each Gaussian's predicted step (``step_norms``); its threshold is at least
    STEP_SHARE of it."""
    if steps is None:
        over = [r > threshold for r in residuals]
    else:
        over = [r > np.maximum(threshold, STEP_SHARE * st) for r, st in zip(residuals, steps)]
    if over and over[0].size and all(o.shape == over[0].shape for o in over):
        recurrent = np.sum(over, axis=0) >= RECURRENT_PROBES
        over = [o & recurrent for o in over]
    shares = np.array([float(o.mean()) if o.size else 0.0 for o in over])
    hot = shares > FLAG_POINT_SHARE
    n_hot = int(hot.sum())
    flagged = n_hot >= 2 and n_hot >= FLAG_SHARE_OF_TIMES * len(shares)
    times = [float(t) for t, h in zip(probe_times, hot) if h]
    return AttributeFlicker(attribute, flagged, float(shares.mean()) if len(shares) else 0.0, threshold, times)


def probe_times(duration: float, n: int = N_PROBES, delta: float = DELTA_S, frame_step: float = FRAME_STEP_S) -> np.ndarray:
    """Probe times whose four samples stay inside [0, duration] (an irrational-ish offset avoids frame grids)."""
    lo, hi = delta, duration - frame_step - delta
    if hi <= lo:
        return np.array([])
    return lo + (hi - lo) * (np.arange(n) + 0.5 + 0.0137) / n


def measure_flicker(
    program, executor, xyz: np.ndarray, rgb: np.ndarray, alpha: np.ndarray, duration: float, seed: int,
    times=None, delta: float = DELTA_S, frame_step: float = FRAME_STEP_S, batch: int = 16,
) -> dict[str, AttributeFlicker]:
    """Flicker per attribute the program defines (see module doc)."""
    probes = probe_times(duration, delta=delta, frame_step=frame_step) if times is None else np.asarray(times, float)
    attrs = [a for a in ("centers", "colors", "opacities") if a in program.functions]
    if not len(probes) or not attrs:
        return {a: AttributeFlicker(a, False, 0.0, 0.0) for a in attrs}
    all_times = np.stack([probes - delta, probes, probes + delta, probes + frame_step], axis=1).ravel().tolist()
    frames = []
    for i in range(0, len(all_times), batch):
        frames += executor.evaluate(program, xyz, rgb, alpha, all_times[i : i + batch], duration, seed,
                                     functions=program.functions)
    rest = {"centers": xyz, "colors": rgb, "opacities": alpha}
    extent = float(np.max(xyz.max(axis=0) - xyz.min(axis=0))) if len(xyz) else 1.0
    thresholds = {"centers": CENTERS_THRESHOLD_REL * (extent or 1.0), "colors": VALUE_THRESHOLD, "opacities": VALUE_THRESHOLD}
    out = {}
    for a in attrs:
        res, steps = [], []
        for p in range(len(probes)):
            quad = [frames[4 * p + k].get(a, rest[a]) for k in range(4)]
            res.append(residual_norms(*quad, delta=delta, frame_step=frame_step))
            steps.append(step_norms(quad[0], quad[2], delta, frame_step))
        out[a] = attribute_flicker(a, probes, res, thresholds[a], steps)
    return out
