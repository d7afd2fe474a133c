"""Quantised, predicted, deflated records of Gaussians: the player's wire format.

One *record* carries one segment (a run of at most ``SEGMENT`` Gaussians) of
either the static scene (``KIND_STATIC``: everything that never moves, plus
the dynamic set's rest pose) or one frame of the dynamic set
(``KIND_FRAME``). The page (``player/src/stream.js``) decodes it exactly as
``decode_record`` here does: the two are kept in step by the tests.

Quantisation (per stream, in the header of every record):
- centres: int32 on a grid of ``step`` scene units from ``origin`` (the scene's
  longest side / 65535: 15 microns on a 1 m object);
- rotations: unit quaternions (w, x, y, z), int8 x 127, sign chosen to stay
  close to the previous frame's;
- scales: ln(scale) as uint16 over [LOG_SCALE_MIN, LOG_SCALE_MAX];
- base colours (the degree-0 band) and opacities: uint8.

What is sent: a frame carries only the channels whose quantised values differ
from the prediction, and for those the residual from a prediction the decoder
can make too (closed loop, so no drift): frame 0 predicts the rest pose, frame
1 the previous frame, later frames extrapolate at constant velocity
(2 p[f-1] - p[f-2]) for centres and rotations and repeat the previous frame
for the rest. A smoothly moving object then costs about a byte per value
after deflate. A frame whose Gaussian count differs from the previous frame's
(generated Gaussians) is sent whole (``PRED_NONE``).

Bytes: every array is split into byte planes (all first bytes, then all
second bytes, ...) before zlib, so the constant high bytes of small residuals
compress to almost nothing. The browser inflates with DecompressionStream.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

import numpy as np

MAGIC = b"PVF1"
KIND_STATIC, KIND_FRAME = 0, 1
POS, ROT, SCALE, RGB, OPACITY = 1, 2, 4, 8, 16
ALL_CHANNELS = POS | ROT | SCALE | RGB | OPACITY
PRED_NONE, PRED_PREV, PRED_VELOCITY = 0, 2, 3
SEGMENT = 32768  # Gaussians per record: a record stays well under a chunk
LOG_SCALE_MIN, LOG_SCALE_MAX = -18.0, 6.0
LOG_SCALE_STEP = (LOG_SCALE_MAX - LOG_SCALE_MIN) / 65535.0
ZLIB_LEVEL = 6
# magic, kind, frame, total, offset, count, channels, prediction, origin xyz, step
HEADER = struct.Struct("<4sIIIIIII3ff")


@dataclass(frozen=True)
class Grid:
    """Where quantised centres live: value = round((p - origin) / step)."""

    origin: tuple[float, float, float]
    step: float

    @classmethod
    def around(cls, lo: np.ndarray, hi: np.ndarray, levels: int = 65535) -> "Grid":
        """``levels`` steps over the longest side of the box [lo, hi]."""
        extent = float(np.max(np.asarray(hi, np.float64) - np.asarray(lo, np.float64)))
        step = max(extent, 1e-6) / float(levels)
        return cls(tuple(float(v) for v in lo), float(step))


@dataclass
class Quantised:
    """Gaussians on the wire grid (what the decoder reconstructs bit for bit)."""

    pos: np.ndarray  # (n, 3) int32
    rot: np.ndarray  # (n, 4) int8
    scale: np.ndarray  # (n, 3) uint16
    rgb: np.ndarray  # (n, 3) uint8
    opacity: np.ndarray  # (n,) uint8

    @property
    def n(self) -> int:
        return int(self.pos.shape[0])

    def channel(self, bit: int) -> np.ndarray:
        return {POS: self.pos, ROT: self.rot, SCALE: self.scale, RGB: self.rgb, OPACITY: self.opacity}[bit]

    def segment(self, start: int, stop: int) -> "Quantised":
        return Quantised(self.pos[start:stop], self.rot[start:stop], self.scale[start:stop], self.rgb[start:stop],
                         self.opacity[start:stop])


CHANNEL_ORDER = (POS, ROT, SCALE, RGB, OPACITY)
CHANNEL_DTYPE = {POS: np.int32, ROT: np.int8, SCALE: np.uint16, RGB: np.uint8, OPACITY: np.uint8}
# Channels extrapolated at constant velocity from two frames (the rest repeat the last frame).
VELOCITY_CHANNELS = POS | ROT | RGB | OPACITY
# Frames: a Gaussian whose channel is within this many steps of the prediction keeps the prediction
# (closed loop, so the error never exceeds the band): rounding noise costs nothing. Centres 1 step of the
# frame grid, rotations 1/127 (0.9 degrees), scales 16/65535 of the log range (0.6 %), colours and
# opacities 1/255.
FRAME_DEADBAND = {POS: 1, ROT: 1, SCALE: 16, RGB: 1, OPACITY: 1}


def quantise(means, quats, scales, rgb, opacities, grid: Grid, previous_rot: np.ndarray | None = None) -> Quantised:
    """Float Gaussians -> wire values. ``previous_rot`` (n, 4) int8 picks each quaternion's sign (q ~ -q)."""
    origin = np.asarray(grid.origin, np.float64)
    pos = np.rint((np.asarray(means, np.float64) - origin) / grid.step)
    pos = np.clip(pos, -2**31 + 1, 2**31 - 1).astype(np.int32)
    q = np.asarray(quats, np.float64)
    q = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
    if previous_rot is not None and len(previous_rot) == len(q):
        flip = (q * previous_rot.astype(np.float64)).sum(axis=1) < 0
    else:
        flip = q[:, 0] < 0
    q[flip] *= -1.0
    rot = np.clip(np.rint(q * 127.0), -127, 127).astype(np.int8)
    log_s = np.log(np.maximum(np.asarray(scales, np.float64), 1e-30))
    scale = np.clip(np.rint((log_s - LOG_SCALE_MIN) / LOG_SCALE_STEP), 0, 65535).astype(np.uint16)
    col = np.clip(np.rint(np.asarray(rgb, np.float64) * 255.0), 0, 255).astype(np.uint8)
    op = np.clip(np.rint(np.asarray(opacities, np.float64).reshape(-1) * 255.0), 0, 255).astype(np.uint8)
    return Quantised(pos, rot, scale, col, op)


def dequantise(q: Quantised, grid: Grid) -> dict[str, np.ndarray]:
    """Wire values -> float32 arrays, as the page computes them."""
    rot = q.rot.astype(np.float32) / 127.0
    return {
        "means": (np.asarray(grid.origin, np.float32) + q.pos.astype(np.float32) * np.float32(grid.step)),
        "quats": rot / np.maximum(np.linalg.norm(rot, axis=1, keepdims=True), 1e-12),
        "scales": np.exp(LOG_SCALE_MIN + q.scale.astype(np.float32) * np.float32(LOG_SCALE_STEP)),
        "rgb": q.rgb.astype(np.float32) / 255.0,
        "opacities": q.opacity.astype(np.float32) / 255.0,
    }


def _planes(a: np.ndarray) -> bytes:
    """Little-endian bytes, split into byte planes."""
    raw = np.ascontiguousarray(a).astype(a.dtype.newbyteorder("<"), copy=False).reshape(-1).view(np.uint8)
    width = a.dtype.itemsize
    return raw.reshape(-1, width).T.tobytes() if width > 1 else raw.tobytes()


def _unplanes(buf: memoryview, dtype, shape) -> np.ndarray:
    dt = np.dtype(dtype).newbyteorder("<")
    count = int(np.prod(shape))
    planes = np.frombuffer(buf, np.uint8, count * dt.itemsize).reshape(dt.itemsize, count)
    return np.ascontiguousarray(planes.T).view(dt).reshape(shape).astype(np.dtype(dtype))


def _wrap(values: np.ndarray, dtype) -> np.ndarray:
    """Integer arithmetic in int64 brought back to ``dtype`` modulo its width (both ends wrap alike)."""
    dt = np.dtype(dtype)
    return values.astype(np.int64).astype(dt)  # numpy casts integers modulo 2**bits


def encode_record(kind: int, frame: int, total: int, offset: int, q: Quantised, grid: Grid, prediction: int,
                  predicted: Quantised | None) -> bytes:
    """One deflated record. Channels equal to their prediction are left out (the decoder keeps the prediction)."""
    channels, body = 0, []
    for bit in CHANNEL_ORDER:
        values = q.channel(bit)
        if predicted is not None:
            ref = predicted.channel(bit)
            if np.array_equal(values, ref):
                continue
            values = _wrap(values.astype(np.int64) - ref.astype(np.int64), CHANNEL_DTYPE[bit])
        channels |= bit
        body.append(_planes(values))
    header = HEADER.pack(MAGIC, kind, frame, total, offset, q.n, channels, prediction, *grid.origin, grid.step)
    return zlib.compress(header + b"".join(body), ZLIB_LEVEL)


CHANNEL_SHAPE = {POS: 3, ROT: 4, SCALE: 3, RGB: 3, OPACITY: 1}


def decode_record(data: bytes, predicted: Quantised | None = None) -> tuple[dict, Quantised]:
    """The inverse of ``encode_record`` (the reference for the page's decoder and the tests)."""
    raw = memoryview(zlib.decompress(data))
    magic, kind, frame, total, offset, n, channels, prediction, ox, oy, oz, step = HEADER.unpack_from(raw, 0)
    if magic != MAGIC:
        raise ValueError("not a pvfx player record")
    pos = HEADER.size
    out = {}
    for bit in CHANNEL_ORDER:
        shape = (n, CHANNEL_SHAPE[bit]) if CHANNEL_SHAPE[bit] > 1 else (n,)
        dtype = CHANNEL_DTYPE[bit]
        ref = predicted.channel(bit) if predicted is not None else None
        if channels & bit:
            size = n * CHANNEL_SHAPE[bit] * np.dtype(dtype).itemsize
            values = _unplanes(raw[pos:pos + size], dtype, shape)
            pos += size
            out[bit] = _wrap(values.astype(np.int64) + ref.astype(np.int64), dtype) if ref is not None else values
        elif ref is not None:
            out[bit] = ref.copy()
        else:
            raise ValueError(f"record without prediction lacks channel {bit}")
    header = {"kind": kind, "frame": frame, "total": total, "offset": offset, "count": n, "channels": channels,
              "prediction": prediction, "grid": Grid((ox, oy, oz), step)}
    return header, Quantised(out[POS], out[ROT], out[SCALE], out[RGB], out[OPACITY])


def apply_deadband(q: Quantised, pred: Quantised | None, bands: dict[int, int] = FRAME_DEADBAND) -> Quantised:
    """``q`` with each Gaussian's channel replaced by the prediction where it is within the band."""
    if pred is None or pred.n != q.n:
        return q
    parts = {}
    for bit in CHANNEL_ORDER:
        a, p = q.channel(bit), pred.channel(bit)
        diff = np.abs(a.astype(np.int64) - p.astype(np.int64))
        near = diff.max(axis=1) <= bands.get(bit, 0) if diff.ndim == 2 else diff <= bands.get(bit, 0)
        parts[bit] = np.where(near[:, None] if a.ndim == 2 else near, p, a).astype(a.dtype)
    return Quantised(parts[POS], parts[ROT], parts[SCALE], parts[RGB], parts[OPACITY])


def predicted_set(prev: Quantised | None, prev2: Quantised | None) -> tuple[int, Quantised | None]:
    """A frame's prediction from what the decoder already has: nothing (a key frame), the previous frame
    (the second frame), or constant-velocity extrapolation of the two previous frames (later frames)."""
    if prev is None:
        return PRED_NONE, None
    if prev2 is None or prev2.n != prev.n:
        return PRED_PREV, prev
    parts = {}
    for bit in CHANNEL_ORDER:
        a = prev.channel(bit)
        parts[bit] = _wrap(2 * a.astype(np.int64) - prev2.channel(bit).astype(np.int64), CHANNEL_DTYPE[bit]) \
            if bit & VELOCITY_CHANNELS else a
    return PRED_VELOCITY, Quantised(parts[POS], parts[ROT], parts[SCALE], parts[RGB], parts[OPACITY])
