// Depth order for back-to-front compositing: the splats' centres by camera z, farthest first.
// An LSD radix sort (two 16-bit passes) of z mapped to 32-bit keys: exact up to 1/4e9 of the depth range,
// linear in the count, and no comparison sort's n log n on a 500k scene.

let scratch = null;

function buffers(n) {
  if (!scratch || scratch.n < n) {
    scratch = { n, keys: new Uint32Array(n), keys2: new Uint32Array(n), out: new Uint32Array(n),
                tmp: new Uint32Array(n), count: new Uint32Array(65536) };
  }
  return scratch;
}

/** `positions`: x, y, z, w per texel; `ids`: texel ids to order; `view`: row-major 4x4 world->camera. */
export function sortBackToFront(positions, ids, view) {
  const n = ids.length;
  const b = buffers(n);
  const r0 = view[8], r1 = view[9], r2 = view[10], t = view[11];
  let lo = Infinity, hi = -Infinity;
  const depth = b.tmp; // reused as float storage through a view
  const zf = new Float32Array(depth.buffer, 0, n);
  for (let i = 0; i < n; i++) {
    const o = 4 * ids[i];
    const z = r0 * positions[o] + r1 * positions[o + 1] + r2 * positions[o + 2] + t;
    zf[i] = z;
    if (z < lo) lo = z;
    if (z > hi) hi = z;
  }
  const scale = hi > lo ? 4294967295 / (hi - lo) : 0;
  const keys = b.keys;
  for (let i = 0; i < n; i++) keys[i] = Math.floor((hi - zf[i]) * scale); // farthest -> smallest key
  const out = b.out, count = b.count, keys2 = b.keys2;
  const order = new Uint32Array(n);
  // pass 1: low 16 bits
  count.fill(0);
  for (let i = 0; i < n; i++) count[keys[i] & 0xffff]++;
  for (let i = 0, sum = 0; i < 65536; i++) { const c = count[i]; count[i] = sum; sum += c; }
  for (let i = 0; i < n; i++) { const k = keys[i]; const p = count[k & 0xffff]++; out[p] = i; keys2[p] = k; }
  // pass 2: high 16 bits (stable)
  count.fill(0);
  for (let i = 0; i < n; i++) count[keys2[i] >>> 16]++;
  for (let i = 0, sum = 0; i < 65536; i++) { const c = count[i]; count[i] = sum; sum += c; }
  for (let i = 0; i < n; i++) { const p = count[keys2[i] >>> 16]++; order[p] = ids[out[i]]; }
  return order;
}
