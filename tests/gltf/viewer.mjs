// The browser viewer (viewer/) in a real browser: headless Chromium from the system's
// packages, driven by puppeteer-core (no browser download).
//   node viewer.mjs job.json out.json
// job.json: {"loads": [{"file": path, "angles": [radians...], "exposure": stops|null,
//                       "screenshots": [path|null per angle], "screenshot": path|null,
//                       "viewport": {width, height}, "camera": {position, target, fov} (glTF axes),
//                       "hidePanel": bool, "via": "url"|"pick"|"drop", "ui": bool,
//                       "overtaken": bool (first open it twice at once),
//                       "states": [[[mesh, target, weight], ...], ...] (setMorph calls, then every mesh's colours),
//                       "plain": [[weight per target], ...] (three.js's own morph of COLOR_0, per mesh),
//                       "wait": ms (before the angles: the file's animations play),
//                       "settle": ms (before each state: the last one drawn),
//                       "slider": [k, value] (the k-th morph slider moved, last),
//                       "world": bool (each mesh's worldPositions too, glTF world axes),
//                       "backdrop": mode (setBackdrop before the angles),
//                       "backdrops": [{"mode", "screenshot"}] (after everything: each backdrop set, pictured)}],
//            "benches": [{"file": path, "updates": N, "morphs": bool (weight changes, not turns)}]}
// Each load gets a fresh page: the file is served at its own URL and loaded through
// window.prtViewer.load; then, per angle, setRotation, every PRT mesh's vertexColors (a
// texel bake's lightmap too),
// the lights (info().lights) and a screenshot if asked; "screenshot" is taken last.
// out.json per load: the summary or the error, the page's message and status line, info(), each mesh's
// positions and colours per angle, and any page errors. Each bench turns the
// environment N times and reports the relight's milliseconds (performance.now() in the
// page) with the WebAssembly kernel and with the JavaScript loop, in the same page; a
// "morphs" bench changes the first shape-keyed mesh's weight N times instead.
// Chromium: $PRT_CHROMIUM, else chromium / chromium-browser / google-chrome on PATH.
import { readFile, writeFile } from "node:fs/promises";
import { existsSync } from "node:fs";
import { delimiter, join } from "node:path";
import puppeteer from "puppeteer-core";
import { startServer } from "../../viewer/serve.mjs";

const [jobPath, outPath] = process.argv.slice(2);
const job = JSON.parse(await readFile(jobPath, "utf8"));

function chromium() {
  if (process.env.PRT_CHROMIUM) return process.env.PRT_CHROMIUM;
  for (const dir of (process.env.PATH || "").split(delimiter)) {
    for (const name of ["chromium", "chromium-browser", "google-chrome"]) {
      if (existsSync(join(dir, name))) return join(dir, name);
    }
  }
  console.error("No Chromium: install it (Debian: apt-get install chromium) or set PRT_CHROMIUM to its path");
  process.exit(2);
}

// Software WebGL (SwiftShader through ANGLE): no GPU or display needed.
const ARGS = ["--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
  "--ignore-gpu-blocklist", "--disable-dev-shm-usage"];

const files = {};
(job.loads || []).forEach((l, i) => { files[`/files/${i}.glb`] = l.file; });
(job.benches || []).forEach((b, i) => { files[`/files/bench-${i}.glb`] = b.file; });
const { server, url } = await startServer({ files, port: 0 });
const browser = await puppeteer.launch({ executablePath: chromium(), headless: true, args: ARGS });

async function openPage(viewport = { width: 640, height: 480 }) {
  const page = await browser.newPage();
  const errors = [];
  page.on("pageerror", (e) => errors.push(e.message));
  page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
  await page.setViewport(viewport);
  await page.goto(url, { waitUntil: "load" });
  await page.evaluate("window.prtViewer.ready");
  return { page, errors };
}

// The file as a user gives it: "url" (prtViewer.load), "pick" (the file input) or "drop"
// (a drop event carrying it, as a file dragged from the desktop).
async function loadInto(page, load, url) {
  if (load.via === "pick") {
    await (await page.$("#file")).uploadFile(load.file);
  } else if (load.via === "drop") {
    await page.evaluate(async (u) => {
      const file = new File([await (await fetch(u)).blob()], "dropped.glb");
      const data = new DataTransfer();
      data.items.add(file);
      document.dispatchEvent(new DragEvent("drop", { dataTransfer: data, bubbles: true, cancelable: true }));
    }, url);
  } else {
    return page.evaluate((u) => window.prtViewer.load(u), url);
  }
  await page.waitForFunction(() => window.prtViewer.loading);
  const summary = await page.evaluate(() => window.prtViewer.loading);
  if (summary.error) throw new Error(summary.error);
  return summary;
}

// The controls, as a user moves them: a left-button drag over a quarter of the canvas's
// width, the Turn slider set to 90 degrees, the Exposure slider to -1.5.
async function driveControls(page) {
  const before = (await page.evaluate(() => window.prtViewer.info())).rotation;
  const box = await (await page.$("#view")).boundingBox();
  const y = box.y + box.height / 2, x = box.x + box.width / 2;
  await page.mouse.move(x, y);
  await page.mouse.down();
  await page.mouse.move(x + box.width / 4, y, { steps: 5 });
  await page.mouse.up();
  const dragged = (await page.evaluate(() => window.prtViewer.info())).rotation;
  const slide = (id, value) => page.$eval(id, (el, v) => { el.value = v; el.dispatchEvent(new Event("input")); }, value);
  await slide("#rotation", "90");
  const slid = (await page.evaluate(() => window.prtViewer.info())).rotation;
  await slide("#exposure", "-1.5");
  const exposure = (await page.evaluate(() => window.prtViewer.info())).exposure;
  const shown = await page.$eval("#rotation-value", (el) => el.textContent);
  return { before, dragged, slid, exposure, shown };
}

async function runLoad(load, i) {
  const { page, errors } = await openPage(load.viewport);
  const result = { file: load.file, errors };
  if (load.overtaken) { // the same file opened twice at once: the first is overtaken
    result.overtaken = await page.evaluate(async (u) => {
      const settled = await Promise.allSettled([window.prtViewer.load(u), window.prtViewer.load(u)]);
      return settled.map((r) => `${r.status}: ${r.reason ? r.reason.message : ""}`);
    }, `/files/${i}.glb`);
  }
  try {
    result.summary = await loadInto(page, load, `/files/${i}.glb`);
  } catch (err) {
    result.error = String(err.message || err);
  }
  if (result.summary && load.ui) result.ui = await driveControls(page);
  result.message = await page.evaluate(() => window.prtViewer.message());
  result.status = await page.$eval("#status", (el) => el.textContent);
  if (result.summary) {
    result.opened = await page.evaluate(() => window.prtViewer.info()); // as the file opened, before anything is set
    if (load.backdrop) await page.evaluate((m) => window.prtViewer.setBackdrop(m), load.backdrop);
    if (load.exposure !== null && load.exposure !== undefined) await page.evaluate((s) => window.prtViewer.setExposure(s), load.exposure);
    if (load.camera) await page.evaluate((c) => window.prtViewer.setCamera(c), load.camera);
    if (load.hidePanel) await page.evaluate(() => { document.getElementById("panel").style.display = "none"; });
    result.meshes = result.summary.meshes.map((m, index) => ({ ...m, index, colors: [], relightMs: [] }));
    for (const m of result.meshes) m.positions = await page.evaluate((k) => window.prtViewer.vertexPositions(k), m.index);
    if (load.world) for (const m of result.meshes) m.world = await page.evaluate((k) => window.prtViewer.worldPositions(k), m.index);
    result.lights = [];
    if (load.wait) await new Promise((done) => setTimeout(done, load.wait));
    for (const [k, angle] of (load.angles || []).entries()) {
      const info = await page.evaluate((a) => window.prtViewer.setRotation(a), angle);
      for (const m of result.meshes) {
        m.colors.push(m.prt ? await page.evaluate((j) => window.prtViewer.vertexColors(j), m.index) : null);
        if (m.target === "texels") {
          m.lightmaps = m.lightmaps || [];
          m.lightmaps.push(await page.evaluate((j) => window.prtViewer.lightmap(j), m.index));
        }
        m.relightMs.push(info.relightMs);
      }
      result.lights.push(info.lights);
      if (load.screenshots && load.screenshots[k]) await page.screenshot({ path: load.screenshots[k] });
    }
    result.states = [];
    for (const calls of load.states || []) {
      const state = { colors: [], infos: [] };
      // The software GPU draws the last change on the same cores: let it finish first.
      if (load.settle) await new Promise((done) => setTimeout(done, load.settle));
      for (const [mesh, target, weight] of calls) {
        state.infos.push(await page.evaluate((m, t, w) => window.prtViewer.setMorph(m, t, w), mesh, target, weight));
      }
      for (const m of result.meshes) state.colors.push(m.prt ? await page.evaluate((j) => window.prtViewer.vertexColors(j), m.index) : null);
      result.states.push(state);
    }
    if (load.plain) result.plain = await page.evaluate(plainMorphs, `/files/${i}.glb`, load.plain);
    if (load.slider) { // a morph slider moved as a user moves it: [which, value]
      result.slid = await page.evaluate(([k, v]) => {
        const el = document.querySelectorAll("#morphs input")[k];
        el.value = String(v);
        el.dispatchEvent(new Event("input"));
        return window.prtViewer.info().morphs;
      }, load.slider);
    }
    result.info = await page.evaluate(() => window.prtViewer.info());
  }
  if (load.screenshot) await page.screenshot({ path: load.screenshot });
  if (result.summary && load.backdrops) {
    result.backdrops = [];
    for (const { mode, screenshot } of load.backdrops) {
      result.backdrops.push(await page.evaluate((m) => window.prtViewer.setBackdrop(m).backdrop, mode));
      if (screenshot) await page.screenshot({ path: screenshot });
    }
  }
  await page.close();
  return result;
}

// In the page, with nothing of the viewer's: the file loaded by three.js's own GLTFLoader,
// and per mesh what its morphing gives the vertex colours at each set of weights, as
// three.js's shader does it for relative morph targets (morphcolor_vertex: the colour
// plus each weight times its target's colour): {positions, colors: [per weights]}.
async function plainMorphs(url, weightSets) {
  const { GLTFLoader } = await import("three/addons/loaders/GLTFLoader.js");
  const gltf = await new GLTFLoader().parseAsync(await (await fetch(url)).arrayBuffer(), "");
  const meshes = [];
  gltf.scene.traverse((o) => {
    if (!o.isMesh) return;
    const g = o.geometry, base = g.attributes.color, morphs = g.morphAttributes.color || [];
    const colors = weightSets.map((weights) => {
      const out = [];
      for (let v = 0; v < base.count; v++) {
        for (let c = 0; c < 4; c++) {
          let x = base.getComponent(v, c);
          morphs.forEach((m, t) => { x += (weights[t] || 0) * m.getComponent(v, c); });
          out.push(x);
        }
      }
      return out;
    });
    meshes.push({ name: o.name, relative: g.morphTargetsRelative, targets: morphs.length, itemSize: base.itemSize,
      dictionary: o.morphTargetDictionary, positions: Array.from(g.attributes.position.array), colors });
  });
  return meshes;
}

// In the page: the same relight timed with the kernel and with the JavaScript loop
// (Product.run = null), N turns each, after a few to warm up.
async function runBench({ updates = 60, morphs = false }, i) {
  const { page, errors } = await openPage();
  await page.evaluate((u) => window.prtViewer.load(u), `/files/bench-${i}.glb`);
  // Let the first frames finish drawing: the software GPU (SwiftShader) rasterises them
  // on the same two cores, and a relight timed beside it measures the two at once.
  await page.evaluate(() => new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done))));
  await new Promise((done) => setTimeout(done, 1500));
  const figures = await page.evaluate((n, m) => (m ? window.prtViewer.benchmarkMorphs(n) : window.prtViewer.benchmark(n)),
    updates, Boolean(morphs));
  await page.close();
  return { ...figures, errors, userAgent: await browser.userAgent() };
}

const out = { browser: await browser.version(), loads: [], benches: [] };
try {
  for (const [i, load] of (job.loads || []).entries()) out.loads.push(await runLoad(load, i));
  for (const [i, bench] of (job.benches || []).entries()) out.benches.push(await runBench(bench, i));
} finally {
  await browser.close();
  server.close();
}
await writeFile(outPath, JSON.stringify(out));
