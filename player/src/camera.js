// The orbit camera, in the server's conventions (renderer/camera.py): canonical frame +z up, +x forward,
// +y left; azimuth 0 looks from +x, 90 from +y; elevation above the target; OpenCV camera axes (x right,
// y down, z forward); vertical field of view; principal point at the centre. `toJSON()` is the server's
// camera JSON, so the server can render exactly what the page shows.

const RAD = Math.PI / 180;

function normalize(v) {
  const l = Math.hypot(v[0], v[1], v[2]);
  return [v[0] / l, v[1] / l, v[2] / l];
}
function cross(a, b) {
  return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
}
function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

export class OrbitCamera {
  constructor({ target, distance, azimuth, elevation, fov = 40 }) {
    this.target = target.slice();
    this.distance = distance;
    this.azimuth = azimuth;
    this.elevation = elevation;
    this.fov = fov;
    this.home = { target: target.slice(), distance, azimuth, elevation };
    this.listeners = new Set();
  }

  changed() { for (const fn of this.listeners) fn(this); }

  orbit(dAzimuth, dElevation) {
    this.azimuth = ((this.azimuth + dAzimuth) % 360 + 360) % 360;
    this.elevation = Math.max(-89, Math.min(89, this.elevation + dElevation));
    this.changed();
  }

  zoom(factor) {
    this.distance = Math.max(1e-4, this.distance * factor);
    this.changed();
  }

  set({ azimuth, elevation, distance }) {
    if (azimuth !== undefined) this.azimuth = azimuth;
    if (elevation !== undefined) this.elevation = elevation;
    if (distance !== undefined) this.distance = distance;
    this.changed();
  }

  reset() {
    Object.assign(this, { target: this.home.target.slice(), distance: this.home.distance,
                          azimuth: this.home.azimuth, elevation: this.home.elevation });
    this.changed();
  }

  /** The camera for a width x height image, as the server's Camera JSON (viewmat: 4 rows of 4). */
  toJSON(width, height) {
    const az = this.azimuth * RAD, el = this.elevation * RAD;
    const up = [0, 0, 1];
    const d = [Math.cos(el) * Math.cos(az), Math.cos(el) * Math.sin(az), Math.sin(el)];
    const t = this.target;
    const eye = [t[0] + this.distance * d[0], t[1] + this.distance * d[1], t[2] + this.distance * d[2]];
    const forward = normalize([t[0] - eye[0], t[1] - eye[1], t[2] - eye[2]]);
    let right = cross(forward, up);
    if (Math.hypot(...right) < 1e-9) right = cross(forward, Math.abs(forward[0]) < 0.9 ? [1, 0, 0] : [0, 1, 0]);
    right = normalize(right);
    const down = cross(forward, right);
    const rows = [right, down, forward];
    const viewmat = rows.map((r) => [r[0], r[1], r[2], -dot(r, eye)]);
    viewmat.push([0, 0, 0, 1]);
    const f = 0.5 * height / Math.tan(this.fov * RAD / 2);
    return { fx: f, fy: f, cx: width / 2, cy: height / 2, width, height, viewmat };
  }
}
