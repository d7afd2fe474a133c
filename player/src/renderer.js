// A small WebGL2 Gaussian-splat renderer that follows the server's rasterizer (renderer/ in Python):
// EWA projection with the same clamped Jacobian, 0.3 px^2 low-pass dilation, the opacity-aware footprint
// (o * exp(-q/2) >= 1/255), alpha capped at 0.99, splats depth-sorted by their centre's camera z and
// composited over the background. It draws one instanced quad per splat, back to front, into a half-float
// target (so 50 layers of blending do not round to 8 bits each time), then copies that to the canvas.
//
// Data lives in textures, one texel per Gaussian: centre + opacity, the covariance's six entries, colour.
// The static scene fills the first rows once; the moving Gaussians of the shown frame are written after
// it (any count) whenever the frame changes.

import { sortBackToFront } from "./sort.js";

const TEX_WIDTH = 2048;

const SPLAT_VS = `#version 300 es
precision highp float;
precision highp int;
uniform highp sampler2D uPos;
uniform highp sampler2D uCovA;
uniform highp sampler2D uCovB;
uniform highp sampler2D uCol;
uniform mat4 uView;
uniform vec4 uIntr;
uniform vec2 uSize;
in uint aIndex;
out vec3 vConic;
out vec2 vOffset;
out vec4 vColor;

void cull() { gl_Position = vec4(0.0, 0.0, 2.0, 1.0); }

void main() {
  ivec2 tc = ivec2(int(aIndex) % ${TEX_WIDTH}, int(aIndex) / ${TEX_WIDTH});
  vec4 p = texelFetch(uPos, tc, 0);
  vec3 mc = (uView * vec4(p.xyz, 1.0)).xyz;
  if (mc.z <= 0.01 || p.w < 1.0 / 255.0) { cull(); return; }
  vec4 ca = texelFetch(uCovA, tc, 0);
  vec4 cb = texelFetch(uCovB, tc, 0);
  mat3 S = mat3(ca.x, ca.y, ca.z, ca.y, ca.w, cb.x, ca.z, cb.x, cb.y);
  mat3 R = mat3(uView);
  mat3 Sc = R * S * transpose(R);
  float fx = uIntr.x, fy = uIntr.y, cx = uIntr.z, cy = uIntr.w;
  float tanx = 0.5 * uSize.x / fx, tany = 0.5 * uSize.y / fy;
  float iz = 1.0 / mc.z;
  float jx = clamp(mc.x * iz, -(cx / fx + 0.3 * tanx), (uSize.x - cx) / fx + 0.3 * tanx);
  float jy = clamp(mc.y * iz, -(cy / fy + 0.3 * tany), (uSize.y - cy) / fy + 0.3 * tany);
  vec3 j0 = vec3(fx * iz, 0.0, -fx * jx * iz);
  vec3 j1 = vec3(0.0, fy * iz, -fy * jy * iz);
  vec3 t0 = Sc * j0;
  vec3 t1 = Sc * j1;
  float sxx = dot(j0, t0) + 0.3;
  float sxy = dot(j0, t1);
  float syy = dot(j1, t1) + 0.3;
  float det = sxx * syy - sxy * sxy;
  float qmax = 2.0 * log(p.w * 255.0);
  if (det <= 1e-10 || qmax <= 0.0) { cull(); return; }
  vec2 mean2d = vec2(fx * mc.x * iz + cx, fy * mc.y * iz + cy);
  // The quad covers the footprint's ellipse along its own axes (far fewer fragments than its bounding box
  // for a thin splat): half-axes sqrt(qmax * lambda) along the covariance's eigenvectors.
  float mid = 0.5 * (sxx + syy);
  float rad = sqrt(max(mid * mid - det, 0.0));
  vec2 v1 = abs(sxy) > 1e-9 ? normalize(vec2(sxy, mid + rad - sxx)) : (sxx >= syy ? vec2(1.0, 0.0) : vec2(0.0, 1.0));
  vec2 v2 = vec2(-v1.y, v1.x);
  vec2 corner = vec2(float(gl_VertexID & 1), float(gl_VertexID >> 1)) * 2.0 - 1.0;
  vec2 offset = corner.x * sqrt(qmax * (mid + rad)) * v1 + corner.y * sqrt(qmax * max(mid - rad, 1e-6)) * v2;
  vec2 pix = mean2d + offset;
  vOffset = offset;
  vConic = vec3(syy, -sxy, sxx) / det;
  vColor = vec4(texelFetch(uCol, tc, 0).rgb, p.w);
  gl_Position = vec4(pix.x / uSize.x * 2.0 - 1.0, 1.0 - pix.y / uSize.y * 2.0, 0.0, 1.0);
}`;

const SPLAT_FS = `#version 300 es
precision highp float;
in vec3 vConic;
in vec2 vOffset;
in vec4 vColor;
out vec4 outColor;
void main() {
  vec2 d = vOffset;
  float q = vConic.x * d.x * d.x + 2.0 * vConic.y * d.x * d.y + vConic.z * d.y * d.y;
  float a = min(0.99, vColor.a * exp(-0.5 * q));
  if (a < 1.0 / 255.0) discard;
  outColor = vec4(vColor.rgb * a, a);
}`;

const COPY_VS = `#version 300 es
out vec2 vUv;
void main() {
  vec2 c = vec2(float(gl_VertexID & 1), float(gl_VertexID >> 1));
  vUv = c;
  gl_Position = vec4(c * 2.0 - 1.0, 0.0, 1.0);
}`;

const COPY_FS = `#version 300 es
precision highp float;
uniform sampler2D uImage;
in vec2 vUv;
out vec4 outColor;
void main() { outColor = vec4(clamp(texture(uImage, vUv).rgb, 0.0, 1.0), 1.0); }`;

function compile(gl, type, source) {
  const shader = gl.createShader(type);
  gl.shaderSource(shader, source);
  gl.compileShader(shader);
  if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) {
    throw new Error("shader: " + gl.getShaderInfoLog(shader));
  }
  return shader;
}

function program(gl, vs, fs) {
  const p = gl.createProgram();
  gl.attachShader(p, compile(gl, gl.VERTEX_SHADER, vs));
  gl.attachShader(p, compile(gl, gl.FRAGMENT_SHADER, fs));
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error("program: " + gl.getProgramInfoLog(p));
  return p;
}

/** Covariance entries (xx, xy, xz, yy, yz, zz) of R(q) diag(s)^2 R(q)^T for n Gaussians. */
export function covariances(quat, scale, n, out = new Float32Array(6 * n)) {
  for (let i = 0; i < n; i++) {
    let w = quat[4 * i], x = quat[4 * i + 1], y = quat[4 * i + 2], z = quat[4 * i + 3];
    const len = Math.hypot(w, x, y, z) || 1;
    w /= len; x /= len; y /= len; z /= len;
    const r00 = 1 - 2 * (y * y + z * z), r01 = 2 * (x * y - w * z), r02 = 2 * (x * z + w * y);
    const r10 = 2 * (x * y + w * z), r11 = 1 - 2 * (x * x + z * z), r12 = 2 * (y * z - w * x);
    const r20 = 2 * (x * z - w * y), r21 = 2 * (y * z + w * x), r22 = 1 - 2 * (x * x + y * y);
    const sx = scale[3 * i], sy = scale[3 * i + 1], sz = scale[3 * i + 2];
    const a0 = r00 * sx, a1 = r01 * sy, a2 = r02 * sz;
    const b0 = r10 * sx, b1 = r11 * sy, b2 = r12 * sz;
    const c0 = r20 * sx, c1 = r21 * sy, c2 = r22 * sz;
    const o = 6 * i;
    out[o] = a0 * a0 + a1 * a1 + a2 * a2;
    out[o + 1] = a0 * b0 + a1 * b1 + a2 * b2;
    out[o + 2] = a0 * c0 + a1 * c1 + a2 * c2;
    out[o + 3] = b0 * b0 + b1 * b1 + b2 * b2;
    out[o + 4] = b0 * c0 + b1 * c1 + b2 * c2;
    out[o + 5] = c0 * c0 + c1 * c1 + c2 * c2;
  }
  return out;
}

/** Gaussians as the renderer's texel arrays. `g`: {n, pos (3n), quat (4n), scale (3n), rgb (3n, 0..1), opacity (n)}. */
export function texelsOf(g) {
  const n = g.n;
  const pos = new Float32Array(4 * n), covA = new Float32Array(4 * n), covB = new Float32Array(4 * n);
  const col = new Uint8Array(4 * n);
  const cov = covariances(g.quat, g.scale, n);
  for (let i = 0; i < n; i++) {
    pos[4 * i] = g.pos[3 * i]; pos[4 * i + 1] = g.pos[3 * i + 1]; pos[4 * i + 2] = g.pos[3 * i + 2];
    pos[4 * i + 3] = g.opacity[i];
    covA[4 * i] = cov[6 * i]; covA[4 * i + 1] = cov[6 * i + 1]; covA[4 * i + 2] = cov[6 * i + 2];
    covA[4 * i + 3] = cov[6 * i + 3];
    covB[4 * i] = cov[6 * i + 4]; covB[4 * i + 1] = cov[6 * i + 5];
    col[4 * i] = g.rgb8[3 * i]; col[4 * i + 1] = g.rgb8[3 * i + 1]; col[4 * i + 2] = g.rgb8[3 * i + 2];
    col[4 * i + 3] = 255;
  }
  return { n, pos, covA, covB, col };
}

export class SplatRenderer {
  constructor(canvas, background = [1, 1, 1]) {
    const gl = canvas.getContext("webgl2", { antialias: false, premultipliedAlpha: false,
                                             preserveDrawingBuffer: true });
    if (!gl) throw new Error("this browser has no WebGL2: the player cannot draw splats here");
    this.gl = gl;
    this.canvas = canvas;
    this.background = background;
    this.halfFloat = !!gl.getExtension("EXT_color_buffer_float");
    this.splat = program(gl, SPLAT_VS, SPLAT_FS);
    this.copy = program(gl, COPY_VS, COPY_FS);
    this.u = {};
    for (const name of ["uPos", "uCovA", "uCovB", "uCol", "uView", "uIntr", "uSize"]) {
      this.u[name] = gl.getUniformLocation(this.splat, name);
    }
    this.vao = gl.createVertexArray();
    this.indexBuffer = gl.createBuffer();
    gl.bindVertexArray(this.vao);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.indexBuffer);
    const loc = gl.getAttribLocation(this.splat, "aIndex");
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribIPointer(loc, 1, gl.UNSIGNED_INT, 0, 0);
    gl.vertexAttribDivisor(loc, 1);
    gl.bindVertexArray(null);
    this.staticCount = 0;
    this.dynamicBase = 0;
    this.dynamicCount = 0;
    this.capacity = 0;
    this.positions = new Float32Array(0); // x, y, z, opacity per Gaussian (kept for sorting)
    this.textures = null;
    this.target = null;
  }

  _allocate(capacity) {
    const gl = this.gl;
    const rows = Math.max(1, Math.ceil(capacity / TEX_WIDTH));
    const old = this.textures;
    const make = (internal, format, type) => {
      const t = gl.createTexture();
      gl.bindTexture(gl.TEXTURE_2D, t);
      gl.texStorage2D(gl.TEXTURE_2D, 1, internal, TEX_WIDTH, rows);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
      return { t, format, type };
    };
    this.textures = {
      pos: make(gl.RGBA32F, gl.RGBA, gl.FLOAT),
      covA: make(gl.RGBA32F, gl.RGBA, gl.FLOAT),
      covB: make(gl.RGBA32F, gl.RGBA, gl.FLOAT),
      col: make(gl.RGBA8, gl.RGBA, gl.UNSIGNED_BYTE),
    };
    if (old) for (const k of Object.keys(old)) gl.deleteTexture(old[k].t);
    const positions = new Float32Array(4 * rows * TEX_WIDTH);
    positions.set(this.positions.subarray(0, Math.min(this.positions.length, positions.length)));
    this.positions = positions;
    this.capacity = rows * TEX_WIDTH;
  }

  _upload(first, texels) {
    // `first` is always the start of a row (static at 0, moving Gaussians at dynamicBase).
    const gl = this.gl;
    const row0 = first / TEX_WIDTH;
    const rows = Math.max(1, Math.ceil(texels.n / TEX_WIDTH));
    for (const key of ["pos", "covA", "covB", "col"]) {
      const tex = this.textures[key], src = texels[key];
      const buf = new src.constructor(4 * rows * TEX_WIDTH);
      buf.set(src.subarray(0, 4 * texels.n));
      gl.bindTexture(gl.TEXTURE_2D, tex.t);
      gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, row0, TEX_WIDTH, rows, tex.format, tex.type, buf);
    }
    this.positions.set(texels.pos.subarray(0, 4 * texels.n), 4 * first);
  }

  /** The scene part that never moves (uploaded once). */
  setStatic(texels) {
    this.staticCount = texels.n;
    this.dynamicBase = Math.ceil(texels.n / TEX_WIDTH) * TEX_WIDTH;
    this._allocate(this.dynamicBase + TEX_WIDTH);
    this._static = texels;
    if (texels.n) this._upload(0, texels);
    this.dynamicCount = 0;
  }

  /** The moving Gaussians of the frame to show (any count). */
  setDynamic(texels) {
    const need = this.dynamicBase + texels.n;
    if (need > this.capacity) {
      this._allocate(need + TEX_WIDTH);
      if (this.staticCount) this._upload(0, this._static);
    }
    if (texels.n) this._upload(this.dynamicBase, texels);
    this.dynamicCount = texels.n;
  }

  _ensureTarget(w, h) {
    const gl = this.gl;
    if (this.target && this.target.w === w && this.target.h === h) return this.target;
    if (this.target) { gl.deleteFramebuffer(this.target.fb); gl.deleteTexture(this.target.tex); }
    const tex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, tex);
    gl.texStorage2D(gl.TEXTURE_2D, 1, this.halfFloat ? gl.RGBA16F : gl.RGBA8, w, h);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    const fb = gl.createFramebuffer();
    gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
    gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, tex, 0);
    this.target = { w, h, tex, fb };
    return this.target;
  }

  /** Draw through `camera`: the server's Camera JSON ({fx, fy, cx, cy, width, height, viewmat: 4 rows}). */
  draw(camera) {
    const gl = this.gl;
    camera = { ...camera, viewmat: camera.viewmat.flat() };
    const w = camera.width, h = camera.height;
    const order = this._order(camera);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.indexBuffer);
    gl.bufferData(gl.ARRAY_BUFFER, order, gl.DYNAMIC_DRAW);
    const target = this._ensureTarget(w, h);
    gl.bindFramebuffer(gl.FRAMEBUFFER, target.fb);
    gl.viewport(0, 0, w, h);
    const bg = this.background;
    gl.clearColor(bg[0], bg[1], bg[2], 1);
    gl.clear(gl.COLOR_BUFFER_BIT);
    gl.enable(gl.BLEND);
    gl.blendFunc(gl.ONE, gl.ONE_MINUS_SRC_ALPHA);
    gl.useProgram(this.splat);
    const units = [["uPos", "pos"], ["uCovA", "covA"], ["uCovB", "covB"], ["uCol", "col"]];
    units.forEach(([u, key], i) => {
      gl.activeTexture(gl.TEXTURE0 + i);
      gl.bindTexture(gl.TEXTURE_2D, this.textures[key].t);
      gl.uniform1i(this.u[u], i);
    });
    // Row-major viewmat to GL's column-major mat4.
    const v = camera.viewmat, colMajor = new Float32Array(16);
    for (let r = 0; r < 4; r++) for (let c = 0; c < 4; c++) colMajor[c * 4 + r] = v[r * 4 + c];
    gl.uniformMatrix4fv(this.u.uView, false, colMajor);
    gl.uniform4f(this.u.uIntr, camera.fx, camera.fy, camera.cx, camera.cy);
    gl.uniform2f(this.u.uSize, w, h);
    gl.bindVertexArray(this.vao);
    gl.drawArraysInstanced(gl.TRIANGLE_STRIP, 0, 4, order.length);
    gl.bindVertexArray(null);
    gl.disable(gl.BLEND);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.useProgram(this.copy);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, target.tex);
    gl.uniform1i(gl.getUniformLocation(this.copy, "uImage"), 0);
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
    return order.length;
  }

  /** Wait until the GPU has finished what was drawn (one pixel read back). */
  finish() {
    const px = new Uint8Array(4);
    this.gl.readPixels(0, 0, 1, 1, this.gl.RGBA, this.gl.UNSIGNED_BYTE, px);
  }

  _order(camera) {
    const n = this.staticCount, d = this.dynamicCount, base = this.dynamicBase;
    const ids = this._ids && this._ids.length === n + d ? this._ids : (this._ids = new Uint32Array(n + d));
    for (let i = 0; i < n; i++) ids[i] = i;
    for (let i = 0; i < d; i++) ids[n + i] = base + i;
    return sortBackToFront(this.positions, ids, camera.viewmat);
  }
}
