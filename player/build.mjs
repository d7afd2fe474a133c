// Builds the player into one HTML file (the page, its styles and one script, no external references):
//   node build.mjs [--out FILE]             the player (default: ../pvfx_mcp/player/static/player.html)
//   node build.mjs --host DIR               also a test host page for the browser tests (AppBridge + client)
// Run by pip's build step (setup.py) and by the tests; needs `npm install` in this folder first.
import { build } from "esbuild";
import { mkdirSync, readFileSync, writeFileSync } from "node:fs";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const args = process.argv.slice(2);
const opt = (name, fallback) => { const i = args.indexOf(name); return i >= 0 ? args[i + 1] : fallback; };

async function bundle(entry) {
  const out = await build({ entryPoints: [entry], bundle: true, minify: true, format: "iife", write: false,
                            nodePaths: [join(here, "node_modules")],
                            target: ["chrome111", "firefox113", "safari16.4"], legalComments: "none",
                            logLevel: "warning" });
  return out.outputFiles[0].text;
}

function inline(template, script) {
  // A literal "</script" inside the bundle would end the element early.
  const safe = script.replace(/<\/script/gi, "<\\/script");
  return template.replace("/*PVFX_SCRIPT*/", () => safe);
}

const out = resolve(opt("--out", join(here, "..", "pvfx_mcp", "player", "static", "player.html")));
const template = readFileSync(join(here, "src", "index.html"), "utf8");
const html = inline(template, await bundle(join(here, "src", "main.js")));
mkdirSync(dirname(out), { recursive: true });
writeFileSync(out, html);
console.log(`pvfx player: ${out} (${(html.length / 1024).toFixed(0)} KiB)`);

const hostDir = opt("--host", null);
if (hostDir) {
  const entry = resolve(opt("--host-entry", join(here, "..", "tests", "player", "host", "host.js")));
  mkdirSync(hostDir, { recursive: true });
  writeFileSync(join(hostDir, "host.js"), await bundle(entry));
  console.log(`pvfx test host: ${join(hostDir, "host.js")}`);
}
