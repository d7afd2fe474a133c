// The pvfx player page: an MCP App inside a chat client, or (with data inlined) a self-contained file.
// Play/pause, a time scrubber, loop, a hypothesis/version switcher (two side by side), orbit and zoom with
// the mouse, and a feedback box whose text goes to the model as the user's next message.

import { OrbitCamera } from "./camera.js";
import { EmbeddedSource, HostSource, PlayerError } from "./source.js";
import { Viewer } from "./viewer.js";

const $ = (id) => document.getElementById(id);
const ASPECT = 400 / 640;
const MAX_DPR = 2;

class Player {
  constructor(source) {
    this.source = source;
    this.viewers = [];
    this.playing = true;
    this.time = 0;
    this.frame = 0;
    this.dirty = true;
    this.lastTick = null;
    this.drawCount = 0;
    this.firstFrameAt = null; // Date.now() when the first frame was on screen (the benchmark reads it)
    this.orbitStep = 0; // degrees per displayed frame while the benchmark orbits
    this.fixedSize = null;
  }

  async start() {
    this.showStatus("connecting...");
    await this.source.connect();
    this.showStatus("waiting for the animation...");
    const manifest = await this.source.manifest();
    this.manifest = manifest;
    this.camera = new OrbitCamera(manifest.camera);
    this.camera.listeners.add(() => { this.dirty = true; });
    this.buildControls(manifest);
    this.bindMouse();
    this.viewers.push(new Viewer($("stage")));
    this.layout();
    window.addEventListener("resize", () => this.layout());
    requestAnimationFrame((t) => this.tick(t));
    await this.loadInto(0, manifest);
  }

  // ------------------------------------------------------------------ streams
  async loadInto(slot, manifest) {
    const viewer = this.viewers[slot];
    const fetch = (i) => this.source.chunk(manifest.stream_id, i);
    const retry = () => this.loadInto(slot, manifest);
    try {
      this.hideMessage();
      // Redraw as frames arrive only when the shown frame can change (the first one, or playback caught up
      // with the download): a software-GL draw of a large scene takes long enough to slow the download.
      await viewer.load(manifest, fetch, (v) => {
        if (v.shown < 0 || v.shown < Math.min(this.frame, v.frameCount - 1)) this.dirty = true;
        this.updateStatus();
      });
      this.updateStatus();
    } catch (err) {
      this.fail(err, retry);
    }
  }

  async openVersion(slot, value) {
    const [hypothesis, version] = value.split("@");
    try {
      this.hideMessage();
      this.showStatus(`opening ${hypothesis} v${version}...`);
      const manifest = await this.source.open(this.manifest.animation_id, hypothesis, Number(version),
                                              this.manifest);
      await this.loadInto(slot, manifest);
    } catch (err) {
      this.fail(err, () => this.openVersion(slot, value));
    }
  }

  async setCompare(on) {
    $("version2").disabled = !on;
    if (on && this.viewers.length === 1) {
      const second = $("version2");
      if (second.value === $("version").value) {  // compare with something else than what is shown
        const other = [...second.options].find((o) => o.value !== $("version").value);
        if (other) second.value = other.value;
      }
      this.viewers.push(new Viewer($("stage")));
      this.layout();
      await this.openVersion(1, $("version2").value);
    } else if (!on && this.viewers.length === 2) {
      const v = this.viewers.pop();
      v.loading = null;
      v.root.remove();
      this.layout();
    }
  }

  // ------------------------------------------------------------------ UI
  buildControls(m) {
    $("title").textContent = m.description;
    const scrub = $("scrub");
    scrub.max = String(m.frames - 1);
    scrub.addEventListener("input", () => { this.pause(); this.seekFrame(Number(scrub.value)); });
    $("play").addEventListener("click", () => (this.playing ? this.pause() : this.play()));
    $("reset").addEventListener("click", () => this.camera.reset());
    const options = this.versionOptions(m);
    for (const id of ["version", "version2"]) {
      const sel = $(id);
      sel.innerHTML = "";
      for (const o of options) sel.add(new Option(o.label, o.value));
    }
    const current = `${m.hypothesis}@${m.version}`;
    $("version").value = current;
    $("version2").value = (options.find((o) => o.value !== current) || options[0]).value;
    $("version").addEventListener("change", () => this.openVersion(0, $("version").value));
    $("version2").addEventListener("change", () => this.openVersion(1, $("version2").value));
    $("compare").addEventListener("change", () => this.setCompare($("compare").checked));
    $("compare").disabled = options.length < 2;
    $("send").addEventListener("click", () => this.sendFeedback());
    if (!this.source.canMessage()) {
      $("feedback-text").placeholder = this.source.kind === "embedded"
        ? "Exported file: tell the model in the chat what to change"
        : "This client does not take messages from apps: tell the model in the chat";
    }
    const notes = (m.notes || []).slice();
    if (!m.detail.full_detail) {
      notes.push(`level of detail: ${m.detail.kept.toLocaleString()} of ${m.detail.total.toLocaleString()} Gaussians`);
    }
    $("notes").textContent = notes.join(" · ");
  }

  versionOptions(m) {
    const out = [];
    if (this.source.kind === "embedded") {
      for (const s of this.source.data.streams) {
        out.push({ value: `${s.manifest.hypothesis}@${s.manifest.version}`,
                   label: `${s.manifest.hypothesis} v${s.manifest.version}` });
      }
      return out;
    }
    for (const h of m.hypotheses) {
      for (const v of h.versions) {
        const tags = [v === h.current ? "current" : "", h.score !== null && v === h.current ? `score ${h.score}` : ""];
        const extra = tags.filter(Boolean).join(", ");
        out.push({ value: `${h.name}@${v}`, label: `${h.name} v${v}${extra ? ` (${extra})` : ""}` });
      }
    }
    return out;
  }

  bindMouse() {
    const stage = $("stage");
    let drag = null;
    stage.addEventListener("pointerdown", (e) => {
      drag = { x: e.clientX, y: e.clientY };
      stage.setPointerCapture(e.pointerId);
    });
    stage.addEventListener("pointermove", (e) => {
      if (!drag) return;
      this.camera.orbit(-(e.clientX - drag.x) * 0.4, (e.clientY - drag.y) * 0.4);
      drag = { x: e.clientX, y: e.clientY };
    });
    const end = () => { drag = null; };
    stage.addEventListener("pointerup", end);
    stage.addEventListener("pointercancel", end);
    stage.addEventListener("wheel", (e) => {
      e.preventDefault();
      this.camera.zoom(Math.exp(e.deltaY * 0.001));
    }, { passive: false });
  }

  layout() {
    const stage = $("stage");
    const width = this.fixedSize ? this.fixedSize[0] : Math.max(160, stage.clientWidth || 640);
    const each = this.viewers.length === 2 ? Math.floor((width - 8) / 2) : width;
    const dpr = Math.min(MAX_DPR, window.devicePixelRatio || 1);
    for (const v of this.viewers) {
      const h = this.fixedSize ? this.fixedSize[1] : Math.round(each * ASPECT);
      v.canvas.style.width = `${each}px`;
      v.canvas.style.height = `${h}px`;
      v.resize(Math.round(each * dpr), Math.round(h * dpr));
    }
    this.dirty = true;
  }

  play() {
    if (this.frame >= this.manifest.frames - 1 && !$("loop").checked) this.time = 0;
    this.playing = true;
    $("play").textContent = "Pause";
  }

  pause() {
    this.playing = false;
    $("play").textContent = "Play";
  }

  seekFrame(i) {
    this.frame = Math.max(0, Math.min(this.manifest.frames - 1, i));
    this.time = this.manifest.times[this.frame];
    this.dirty = true;
  }

  tick(now) {
    const m = this.manifest;
    const dt = this.lastTick === null ? 0 : (now - this.lastTick) / 1000;
    this.lastTick = now;
    if (this.playing && this.viewers[0].frameCount > 0) {
      this.time += dt;
      if (this.time > m.duration) {
        if ($("loop").checked) this.time %= m.duration;
        else { this.time = m.duration; this.pause(); }
      }
      const f = Math.min(m.frames - 1, Math.floor(this.time * m.fps + 1e-6));
      if (f !== this.frame) { this.frame = f; this.dirty = true; }
    }
    if (this.orbitStep) this.camera.orbit(this.orbitStep, 0);
    if (this.dirty) {
      this.dirty = false;
      let drawn = 0;
      for (const v of this.viewers) {
        v.showFrame(this.frame);
        drawn += v.draw(this.camera) ? 1 : 0;
      }
      this.drawCount++;
      if (this.firstFrameAt === null && drawn) {
        this.viewers[0].renderer.finish();
        this.firstFrameAt = Date.now();
      }
      $("scrub").value = String(this.frame);
      $("time").textContent = `${m.times[this.frame].toFixed(2)} / ${m.duration.toFixed(2)} s`;
    }
    requestAnimationFrame((t) => this.tick(t));
  }

  updateStatus() {
    const v = this.viewers[0];
    if (!v.store) return;
    const m = this.manifest;
    const mb = (v.store.bytes / 1e6).toFixed(2);
    const loaded = v.frameCount;
    this.showStatus(loaded < m.frames ? `loading frames ${loaded}/${m.frames} · ${mb} MB`
                                      : `${m.frames} frames · ${mb} MB · drag to orbit, wheel to zoom`);
  }

  showStatus(text) { $("status").textContent = text; }

  // ------------------------------------------------------------------ feedback
  async sendFeedback() {
    const text = $("feedback-text").value.trim();
    if (!text) { $("feedback-status").textContent = "write what should change first"; return; }
    const m = this.viewers[0].manifest || this.manifest;
    const t = this.manifest.times[this.frame];
    const view = `azimuth ${this.camera.azimuth.toFixed(0)}°, elevation ${this.camera.elevation.toFixed(0)}°`;
    const compared = this.viewers[1] && this.viewers[1].manifest
      ? ` (compared side by side with ${this.viewers[1].manifest.hypothesis} v${this.viewers[1].manifest.version})` : "";
    const message = `Feedback on animation ${m.animation_id}, hypothesis ${m.hypothesis} v${m.version}${compared}, ` +
      `watched in the player at t=${t.toFixed(2)} s (${view}): "${text}"\n` +
      `Refine it with refine(animation_id="${m.animation_id}", hypothesis="${m.hypothesis}", feedback=<the words ` +
      `above>), then set_field(..., parent_version=${m.version}, feedback=<the words above>).`;
    const context = `The user is watching animation ${m.animation_id} (${m.hypothesis} v${m.version}) in the pvfx ` +
      `player at t=${t.toFixed(2)} s, ${view}.`;
    $("send").disabled = true;
    $("feedback-status").textContent = "sending...";
    try {
      await this.source.sendFeedback(message, context);
      $("feedback-status").textContent = "sent to the model";
      $("feedback-text").value = "";
    } catch (err) {
      $("feedback-status").textContent = err instanceof PlayerError ? `${err.title}: ${err.detail}` : String(err);
    } finally {
      $("send").disabled = false;
    }
  }

  // ------------------------------------------------------------------ errors
  fail(err, retry) {
    showMessage(err, retry);
    this.showStatus("");
  }

  hideMessage() { $("message").hidden = true; }

  state() {
    const v = this.viewers[0];
    const w = v ? v.canvas.width : 0, h = v ? v.canvas.height : 0;
    return {
      frame: this.frame, time: this.manifest ? this.manifest.times[this.frame] : 0,
      frames: this.manifest ? this.manifest.frames : 0, playing: this.playing,
      loaded: this.viewers.map((x) => x.frameCount), shown: this.viewers.map((x) => x.shown),
      streams: this.viewers.map((x) => (x.manifest ? `${x.manifest.hypothesis}@${x.manifest.version}` : null)),
      camera: this.camera ? this.camera.toJSON(w, h) : null,
      orbit: this.camera ? { azimuth: this.camera.azimuth, elevation: this.camera.elevation,
                             distance: this.camera.distance } : null,
      drawCount: this.drawCount, dirty: this.dirty, firstFrameAt: this.firstFrameAt,
      message: $("message").hidden ? null : $("message").textContent,
    };
  }
}

function showMessage(err, retry) {
  const box = $("message");
  const title = err instanceof PlayerError ? err.title : "The player stopped";
  const detail = err instanceof PlayerError ? err.detail : (err && err.message) || String(err);
  box.querySelector("strong").textContent = title;
  box.querySelector("p").textContent = detail;
  const button = box.querySelector("button");
  button.hidden = !(retry && (!(err instanceof PlayerError) || err.retry));
  button.onclick = () => { box.hidden = true; retry(); };
  box.hidden = false;
}

function boot() {
  const inline = document.getElementById("pvfx-data");
  let source;
  if (inline) {
    source = new EmbeddedSource(JSON.parse(inline.textContent));
  } else {
    source = new HostSource();
  }
  const player = new Player(source);
  window.pvfxPlayer = {
    state: () => player.state(),
    seek: (i) => { player.pause(); player.seekFrame(i); },
    pause: () => player.pause(),
    play: () => player.play(),
    orbit: (az, el) => player.camera.orbit(az, el),
    // for the benchmark: a fixed canvas size, and orbiting by `step` degrees per displayed frame
    setSize: (w, h) => { player.fixedSize = [w, h]; player.layout(); },
    autoOrbit: (step) => { player.orbitStep = step; },
    bytes: () => player.viewers.reduce((sum, v) => sum + (v.store ? v.store.bytes : 0), 0),
    manifest: () => player.manifest,
  };
  player.start().catch((err) => {
    showMessage(err, null);
    $("status").textContent = "";
  });
}

window.addEventListener("error", (e) => showMessage(new PlayerError("The player stopped", e.message), null));
boot();
