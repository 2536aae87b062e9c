// Serve the viewer (this folder, three.js from its node_modules) on 127.0.0.1 and print
// the URL; with a .glb path, the URL opens it.
//   node serve.mjs [file.glb] [--port N]
// The given file is served at /model.glb (and, for the tests, each of ``files`` at its own
// URL path); nothing outside this folder and those files is reachable. No network beyond the loopback: the page works offline.
import { createServer } from "node:http";
import { readFile, stat } from "node:fs/promises";
import { extname, join, normalize, resolve, sep } from "node:path";
import { fileURLToPath } from "node:url";

const ROOT = fileURLToPath(new URL(".", import.meta.url));
const TYPES = {
  ".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8", ".mjs": "text/javascript; charset=utf-8",
  ".css": "text/css; charset=utf-8", ".json": "application/json", ".glb": "model/gltf-binary", ".png": "image/png",
  ".wasm": "application/wasm",
};

function parseArgs(argv) {
  const args = { file: "", port: 8765 };
  for (let i = 0; i < argv.length; i++) {
    if (argv[i] === "--port") args.port = Number(argv[++i]);
    else args.file = argv[i];
  }
  if (!Number.isInteger(args.port) || args.port < 0 || args.port > 65535) throw new Error("--port takes 0 to 65535");
  return args;
}

/** The file a request path names inside ROOT, or null (outside it, hidden below it, or
 *  not a valid URL path). */
function localPath(urlPath) {
  let decoded;
  try {
    decoded = decodeURIComponent(urlPath);
  } catch {
    return null;
  }
  const path = normalize(join(ROOT, decoded));
  if (!path.startsWith(ROOT)) return null;
  return path.slice(ROOT.length).split(sep).some((part) => part.startsWith(".")) ? null : path;
}

/** Serve the viewer; ``file`` at /model.glb, and ``files`` ({"/url/path.glb": local path})
 *  each at its URL path. Resolves to {server, url}; url opens ``file`` when given. */
export async function startServer({ file = "", files = {}, port = 0 } = {}) {
  const model = file ? resolve(file) : "";
  const served = new Map(Object.entries(files).map(([url, local]) => [url, resolve(local)]));
  if (model) served.set("/model.glb", model);
  for (const local of served.values()) await stat(local); // a missing file is an error now, not a 404 later
  const server = createServer(async (req, res) => {
    const urlPath = new URL(req.url, "http://localhost").pathname;
    const path = served.get(urlPath) || localPath(urlPath === "/" ? "/index.html" : urlPath);
    try {
      if (!path) throw Object.assign(new Error("outside the viewer"), { code: "ENOENT" });
      const body = await readFile(path);
      res.writeHead(200, { "Content-Type": TYPES[extname(path)] || "application/octet-stream", "Cache-Control": "no-store" });
      res.end(body);
    } catch (err) {
      res.writeHead(err.code === "ENOENT" || err.code === "EISDIR" ? 404 : 500, { "Content-Type": "text/plain" });
      res.end(`${urlPath}: ${err.code === "ENOENT" || err.code === "EISDIR" ? "not found" : err.message}`);
    }
  });
  await new Promise((ok, fail) => server.once("error", fail).listen(port, "127.0.0.1", ok));
  const url = `http://127.0.0.1:${server.address().port}/${model ? "?file=model.glb" : ""}`;
  return { server, url };
}

if (process.argv[1] && resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  try {
    const { url } = await startServer(parseArgs(process.argv.slice(2)));
    console.log(`PRT Bake viewer: ${url}  (Ctrl+C stops it)`);
  } catch (err) {
    console.error(`serve.mjs: ${err.message}`);
    process.exit(1);
  }
}
