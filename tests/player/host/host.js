// A minimal MCP Apps host for the browser tests, built on the SDK's own host side: an MCP client
// (@modelcontextprotocol/client) talks to the pvfx server over streamable HTTP; the ext-apps AppBridge
// connects that client to the player page in a sandboxed iframe (tool results, app-only tool calls,
// ui/message). This file only wires them together and records what happens for the test to read.
import { Client, StreamableHTTPClientTransport } from "@modelcontextprotocol/client";
import { AppBridge, PostMessageTransport, getToolUiResourceUri } from "@modelcontextprotocol/ext-apps/app-bridge";

const params = new URLSearchParams(location.search);
const log = (window.hostLog = { events: [], messages: [], contexts: [], error: null });
const note = (what, extra = {}) => log.events.push({ what, at: Date.now(), ...extra });

async function main() {
  const transport = new StreamableHTTPClientTransport(new URL("/mcp", location.href), {
    requestInit: { headers: { "X-Pvfx-Session": params.get("session") || "browser" } },
  });
  const client = new Client({ name: "pvfx-test-host", version: "1.0.0" }, {
    capabilities: { extensions: { "io.modelcontextprotocol/ui": { mimeTypes: ["text/html;profile=mcp-app"] } } },
  });
  await client.connect(transport);
  window.hostControl = { closeClient: () => client.close() };
  const toolName = params.get("tool") || "play_animation";
  const args = JSON.parse(params.get("args") || "{}");
  const { tools } = await client.listTools();
  const tool = tools.find((t) => t.name === toolName);
  const uri = getToolUiResourceUri(tool);
  const resource = await client.readResource({ uri });
  const html = resource.contents[0].text;
  note("resource", { uri, mimeType: resource.contents[0].mimeType, bytes: html.length });

  const iframe = document.createElement("iframe");
  iframe.setAttribute("sandbox", "allow-scripts");
  iframe.style.cssText = `width:${params.get("width") || 700}px;height:${params.get("height") || 640}px;border:0`;
  document.body.append(iframe);

  const bridge = new AppBridge(client, { name: "pvfx-test-host", version: "1.0.0" }, {
    openLinks: {}, serverTools: {}, logging: {}, message: { text: {} }, updateModelContext: { text: {} },
  });
  bridge.onmessage = async (message) => { log.messages.push(message); note("message"); return {}; };
  bridge.onupdatemodelcontext = async (context) => { log.contexts.push(context); return {}; };
  bridge.oninitialized = async () => {
    note("initialized");
    await bridge.sendToolInput({ arguments: args });
    note("call");
    const result = await client.callTool({ name: toolName, arguments: args });
    note("result", { isError: !!result.isError });
    await bridge.sendToolResult(result);
  };
  await bridge.connect(new PostMessageTransport(iframe.contentWindow, iframe.contentWindow));
  iframe.srcdoc = html;
  note("loaded");
}

main().catch((err) => { log.error = String(err && err.stack ? err.stack : err); });
