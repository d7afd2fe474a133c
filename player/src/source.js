// Where a player gets its animation: the MCP server through the host (the MCP App), or data inlined in the
// page (the HTML export). Both give the same three calls.

import { App, PostMessageTransport } from "@modelcontextprotocol/ext-apps";

const CONNECT_TIMEOUT_MS = 15000;
const CHUNK_TIMEOUT_MS = 120000;

export class PlayerError extends Error {
  constructor(title, detail, retry = null) {
    super(`${title}: ${detail}`);
    this.title = title;
    this.detail = detail;
    this.retry = retry;
  }
}

function resultText(result) {
  return (result.content || []).filter((b) => b.type === "text").map((b) => b.text).join("\n");
}

function errorText(result) {
  return resultText(result).replace(/^Error executing tool [\w-]+: /, "");
}

/** The MCP App side: the host forwards our app-only tool calls to the pvfx server. */
export class HostSource {
  constructor() {
    this.kind = "host";
    this.app = new App({ name: "pvfx player", version: "1.0.0" }, {}, { autoResize: true });
    this.initial = new Promise((resolve) => { this._resolveInitial = resolve; });
    this.app.ontoolinput = (params) => { this.toolInput = params.arguments || {}; };
    this.app.ontoolresult = (result) => this._resolveInitial(result);
    this.app.ontoolcancelled = () => this._resolveInitial({ isError: true,
      content: [{ type: "text", text: "the call was cancelled before it finished" }] });
  }

  async connect() {
    let timer;
    const timeout = new Promise((_, reject) => {
      timer = setTimeout(() => reject(new PlayerError("No MCP Apps host answered",
        "this page is the pvfx player; it runs inside an MCP client that shows MCP Apps. " +
        "Use export_animation(format='html') for a player that opens on its own.")), CONNECT_TIMEOUT_MS);
    });
    try {
      await Promise.race([this.app.connect(new PostMessageTransport(window.parent, window.parent)), timeout]);
    } finally {
      clearTimeout(timer);
    }
  }

  /** The manifest from the play_animation result the host delivers. */
  async manifest() {
    const result = await this.initial;
    if (result.isError) throw new PlayerError("The animation could not be opened", errorText(result));
    const m = result.structuredContent;
    if (!m || m.player !== 1) {
      throw new PlayerError("Nothing to play", resultText(result) || "the tool result carries no player data");
    }
    return m;
  }

  async call(name, args, what) {
    let result;
    try {
      result = await this.app.callServerTool({ name, arguments: args }, { timeout: CHUNK_TIMEOUT_MS });
    } catch (err) {
      throw new PlayerError("Lost the connection to the pvfx server",
        `${what} failed (${err && err.message ? err.message : err}). Check that the server is running, then retry.`,
        true);
    }
    if (result.isError) throw new PlayerError(`The server could not ${what}`, errorText(result));
    return result.structuredContent;
  }

  /** Another hypothesis/version, streamed like `like` (the same frame times and level of detail). */
  open(animationId, hypothesis, version, like) {
    const args = { animation_id: animationId, hypothesis, version, fps: like.fps,
                   max_gaussians: like.max_gaussians };
    return this.call("player_open", args, "open that version");
  }

  chunk(streamId, index) {
    return this.call("player_chunk", { stream_id: streamId, index }, `send frames (chunk ${index})`);
  }

  canMessage() { return !!(this.app.getHostCapabilities() || {}).message; }

  async sendFeedback(text, context) {
    if (!this.canMessage()) {
      throw new PlayerError("This client does not take messages from apps",
        "copy your feedback into the chat instead");
    }
    const caps = this.app.getHostCapabilities() || {};
    if (caps.updateModelContext) {
      await this.app.updateModelContext({ content: [{ type: "text", text: context }] }).catch(() => {});
    }
    const result = await this.app.sendMessage({ role: "user", content: [{ type: "text", text }] });
    if (result && result.isError) throw new PlayerError("The client refused the message", "try again");
  }
}

/** The HTML export: every stream's chunks are in the page. */
export class EmbeddedSource {
  constructor(data) {
    this.kind = "embedded";
    this.data = data;
  }

  async connect() {}

  async manifest() { return this.data.manifest; }

  async open(animationId, hypothesis, version) {
    const m = (this.data.streams || []).find((s) => s.manifest.hypothesis === hypothesis &&
                                              s.manifest.version === version);
    if (!m) throw new PlayerError("Not in this file", `${hypothesis} v${version} was not exported with it`);
    return m.manifest;
  }

  async chunk(streamId, index) {
    const s = (this.data.streams || []).find((x) => x.manifest.stream_id === streamId);
    if (!s || index >= s.chunks.length) throw new PlayerError("This file is incomplete", `chunk ${index} is missing`);
    return { data: s.chunks[index], last: index === s.chunks.length - 1 };
  }

  canMessage() { return false; }

  async sendFeedback() {
    throw new PlayerError("This is an exported file", "send your feedback in the chat with the model");
  }
}
