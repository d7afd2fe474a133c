// Decoding the server's frame stream (pvfx_mcp/player/encoding.py and stream.py are the reference):
// chunk -> records -> inflate -> byte planes -> residuals + prediction -> quantised Gaussians -> floats.

const MAGIC = 0x31465650; // "PVF1" little-endian
const CHUNK_MAGIC = 0x43465650; // "PVFC"
const KIND_STATIC = 0;
const POS = 1, ROT = 2, SCALE = 4, RGB = 8, OPACITY = 16;
const ORDER = [POS, ROT, SCALE, RGB, OPACITY];
const WIDTH = { [POS]: 3, [ROT]: 4, [SCALE]: 3, [RGB]: 3, [OPACITY]: 1 };
const TYPE = { [POS]: Int32Array, [ROT]: Int8Array, [SCALE]: Uint16Array, [RGB]: Uint8Array, [OPACITY]: Uint8Array };
const KEY = { [POS]: "pos", [ROT]: "rot", [SCALE]: "scale", [RGB]: "rgb", [OPACITY]: "opacity" };
const VELOCITY = POS | ROT | RGB | OPACITY;
const LOG_SCALE_MIN = -18.0, LOG_SCALE_STEP = 24.0 / 65535.0;
const HEADER_BYTES = 48;

export function base64ToBytes(text) {
  if (Uint8Array.fromBase64) return Uint8Array.fromBase64(text);
  const bin = atob(text);
  const out = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
  return out;
}

export async function inflate(bytes) {
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}

export function unpackChunk(bytes) {
  const dv = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (dv.getUint32(0, true) !== CHUNK_MAGIC) throw new Error("the server sent data that is not a player chunk");
  const n = dv.getUint32(4, true);
  const out = [];
  let pos = 8;
  for (let i = 0; i < n; i++) {
    const size = dv.getUint32(pos, true);
    out.push(bytes.subarray(pos + 4, pos + 4 + size));
    pos += 4 + size;
  }
  return out;
}

function unplanes(raw, offset, Type, count) {
  const width = Type.BYTES_PER_ELEMENT;
  const bytes = new Uint8Array(count * width);
  for (let k = 0; k < width; k++) {
    const plane = raw.subarray(offset + k * count, offset + (k + 1) * count);
    for (let i = 0; i < count; i++) bytes[i * width + k] = plane[i];
  }
  return new Type(bytes.buffer); // the planes are little-endian, as are all current browsers
}

function parseRecord(raw) {
  const dv = new DataView(raw.buffer, raw.byteOffset, raw.byteLength);
  if (dv.getUint32(0, true) !== MAGIC) throw new Error("the server sent a record that is not a player record");
  const h = {
    kind: dv.getUint32(4, true), frame: dv.getUint32(8, true), total: dv.getUint32(12, true),
    offset: dv.getUint32(16, true), count: dv.getUint32(20, true), channels: dv.getUint32(24, true),
    prediction: dv.getUint32(28, true),
    origin: [dv.getFloat32(32, true), dv.getFloat32(36, true), dv.getFloat32(40, true)], step: dv.getFloat32(44, true),
  };
  return h;
}

function emptySet(n) {
  const s = { n };
  for (const bit of ORDER) s[KEY[bit]] = new TYPE[bit](n * WIDTH[bit]);
  return s;
}

/** Values of one record, given the prediction for its segment (or null). Typed arrays wrap like numpy. */
function decodeValues(raw, h, predicted) {
  const out = emptySet(h.count);
  let pos = HEADER_BYTES;
  for (const bit of ORDER) {
    const key = KEY[bit], count = h.count * WIDTH[bit], Type = TYPE[bit];
    const ref = predicted ? predicted[key] : null;
    if (h.channels & bit) {
      const values = unplanes(raw, pos, Type, count);
      pos += count * Type.BYTES_PER_ELEMENT;
      if (ref) for (let i = 0; i < count; i++) out[key][i] = values[i] + ref[i];
      else out[key].set(values);
    } else if (ref) {
      out[key].set(ref);
    } else {
      throw new Error("a key record lacks a channel");
    }
  }
  return out;
}

function predict(prev, prev2) {
  if (!prev) return null;
  if (!prev2 || prev2.n !== prev.n) return prev;
  const out = emptySet(prev.n);
  for (const bit of ORDER) {
    const key = KEY[bit], a = prev[key], b = prev2[key], o = out[key];
    if (bit & VELOCITY) for (let i = 0; i < a.length; i++) o[i] = 2 * a[i] - b[i];
    else o.set(a);
  }
  return out;
}

function segment(set, offset, count) {
  const s = { n: count };
  for (const bit of ORDER) {
    const w = WIDTH[bit];
    s[KEY[bit]] = set[KEY[bit]].subarray(offset * w, (offset + count) * w);
  }
  return s;
}

function concat(parts, n) {
  const out = emptySet(n);
  for (const bit of ORDER) {
    let pos = 0;
    for (const p of parts) { out[KEY[bit]].set(p[KEY[bit]], pos); pos += p[KEY[bit]].length; }
  }
  return out;
}

/** Quantised Gaussians -> floats: {n, pos, quat, scale, rgb8, opacity}. */
export function dequantise(q, grid) {
  const n = q.n;
  const pos = new Float32Array(3 * n), quat = new Float32Array(4 * n), scale = new Float32Array(3 * n);
  const opacity = new Float32Array(n);
  const [ox, oy, oz] = grid.origin, step = grid.step;
  for (let i = 0; i < n; i++) {
    pos[3 * i] = ox + q.pos[3 * i] * step;
    pos[3 * i + 1] = oy + q.pos[3 * i + 1] * step;
    pos[3 * i + 2] = oz + q.pos[3 * i + 2] * step;
    opacity[i] = q.opacity[i] / 255;
  }
  for (let i = 0; i < 4 * n; i++) quat[i] = q.rot[i] / 127;
  for (let i = 0; i < 3 * n; i++) scale[i] = Math.exp(LOG_SCALE_MIN + q.scale[i] * LOG_SCALE_STEP);
  return { n, pos, quat, scale, rgb8: q.rgb, opacity };
}

/** A stream's decoded state: the static scene and the frames so far (quantised, for the predictions). */
export class FrameStore {
  constructor(manifest) {
    this.manifest = manifest;
    this.staticParts = [];
    this.staticCount = 0;
    this.staticGrid = null;
    this.static = null;
    this.frames = []; // {q, grid}
    this.pending = [];
    this.prev = null;
    this.prev2 = null;
    this.bytes = 0;
  }

  get staticReady() { return this.static !== null; }

  /** Add one chunk (raw bytes); returns the number of complete frames. */
  async addChunk(bytes) {
    this.bytes += bytes.length;
    for (const record of unpackChunk(bytes)) {
      const raw = await inflate(record);
      const h = parseRecord(raw);
      if (h.kind === KIND_STATIC) {
        this.staticParts.push(decodeValues(raw, h, null));
        this.staticCount += h.count;
        this.staticGrid = { origin: h.origin, step: h.step };
        if (this.staticCount >= h.total) {
          this.static = concat(this.staticParts, this.staticCount);
          this.staticParts = [];
        }
        continue;
      }
      if (this.prev && this.prev.n !== h.total) { this.prev = null; this.prev2 = null; }
      const pred = predict(this.prev, this.prev2);
      this.pending.push(decodeValues(raw, h, pred ? segment(pred, h.offset, h.count) : null));
      if (h.offset + h.count >= h.total) {
        const q = concat(this.pending, h.total);
        this.pending = [];
        this.frames.push({ q, grid: { origin: h.origin, step: h.step } });
        this.prev2 = this.prev;
        this.prev = q;
      }
    }
    if (this.static === null && this.staticCount === 0 && this.frames.length) this.static = emptySet(0);
    return this.frames.length;
  }

  staticGaussians() { return dequantise(this.static, this.staticGrid || { origin: [0, 0, 0], step: 1 }); }

  frameGaussians(i) {
    const f = this.frames[i];
    return dequantise(f.q, f.grid);
  }
}
