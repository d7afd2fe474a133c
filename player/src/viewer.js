// One animation stream in one canvas: its FrameStore, a SplatRenderer, and which frame is shown.

import { FrameStore, base64ToBytes } from "./decode.js";
import { SplatRenderer, texelsOf } from "./renderer.js";

export class Viewer {
  constructor(container, label) {
    this.root = document.createElement("div");
    this.root.className = "viewer";
    this.canvas = document.createElement("canvas");
    this.caption = document.createElement("div");
    this.caption.className = "caption";
    this.caption.textContent = label || "";
    this.root.append(this.canvas, this.caption);
    container.append(this.root);
    this.renderer = new SplatRenderer(this.canvas);
    this.store = null;
    this.shown = -1;
    this.loading = null;
  }

  get frameCount() { return this.store ? this.store.frames.length : 0; }

  /** Load a stream: `fetchChunk(i)` resolves to {data: base64, last: bool}. Calls onProgress after each chunk. */
  async load(manifest, fetchChunk, onProgress) {
    const token = {};
    const store = new FrameStore(manifest);
    this.loading = token;
    this.store = store;
    this.manifest = manifest;
    this.shown = -1;
    this.staticUploaded = false;
    this.caption.textContent = `${manifest.hypothesis} v${manifest.version}`;
    for (let i = 0; ; i++) {
      const chunk = await fetchChunk(i);
      if (this.loading !== token) return false; // another stream replaced this one
      await store.addChunk(base64ToBytes(chunk.data));
      if (this.loading !== token) return false;
      if (store.staticReady && !this.staticUploaded) {
        this.renderer.setStatic(texelsOf(this.store.staticGaussians()));
        this.staticUploaded = true;
      }
      onProgress && onProgress(this);
      if (chunk.last) break;
    }
    this.loading = null;
    return true;
  }

  /** Show frame i (or the latest decoded one before it). Returns the frame shown, -1 if none yet. */
  showFrame(i) {
    if (!this.store || !this.staticUploaded || this.frameCount === 0) return -1;
    const f = Math.min(i, this.frameCount - 1);
    if (f !== this.shown) {
      this.renderer.setDynamic(texelsOf(this.store.frameGaussians(f)));
      this.shown = f;
    }
    return f;
  }

  resize(width, height) {
    if (this.canvas.width !== width || this.canvas.height !== height) {
      this.canvas.width = width;
      this.canvas.height = height;
    }
  }

  draw(camera) {
    if (this.shown < 0) return 0;
    return this.renderer.draw(camera.toJSON(this.canvas.width, this.canvas.height));
  }
}
