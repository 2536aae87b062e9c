// The page: the controls, dropped or picked files, messages, and window.prtViewer, the
// scripting surface the tests drive.
import { loadKernel } from "./relight.js";
import { PrtViewer, SupersededError } from "./viewer.js";

const $ = (id) => document.getElementById(id);
const degrees = (radians) => (radians * 180) / Math.PI;

function say(text, error = false) {
  $("message").textContent = text;
  $("message").classList.toggle("error", error);
}

let viewer = null;

function showState() {
  const info = viewer.info();
  const turn = ((((degrees(info.rotation) + 180) % 360) + 360) % 360) - 180; // in [-180, 180)
  $("rotation").value = turn;
  $("rotation-value").textContent = `${turn.toFixed(1)}°`;
  $("exposure").value = info.exposure;
  $("exposure-value").textContent = info.exposure.toFixed(2);
  const choice = info.exposureChoice; // which exposure is shown, and why (firstlook.js)
  $("exposure-note").textContent = !choice ? ""
    : info.exposure === choice.stops ? choice.why
      : `Exposure ${info.exposure.toFixed(2)}: set here (the file opened at ${choice.stops.toFixed(2)}: ${choice.why})`;
  const hdri = info.backdrop.hdri; // the file's own HDRI, where the export carried it
  $("backdrop").querySelector('option[value="hdri"]').hidden = !hdri;
  $("backdrop").value = info.backdrop.mode;
  $("backdrop").disabled = !info.backdrop.window; // no SH sky without PRT data
  const prt = info.meshes.filter((m) => m.prt);
  const vertices = prt.reduce((n, m) => n + m.vertices, 0);
  $("status").textContent = prt.length
    ? `${prt.length} PRT mesh(es), ${vertices.toLocaleString("en")} vertices, order ${prt[0].order}; `
      + `${info.lights.length} light(s); relight ${info.relightMs.toFixed(1)} ms (${info.kernel})`
      + (info.morphs.some((m) => m.shapes) ? `, of which shapes ${info.shapeMs.toFixed(1)} ms` : "")
    : `${info.meshes.length} mesh(es), none with PRT data`;
  if (info.backdrop.shown === "hdri") $("status").textContent += `. Backdrop: the file's HDRI, ${hdri.width} x ${hdri.height}`;
}

/** A slider per morph target of every node with any (its weight; a mesh baked at every
 *  shape key relights on each change), and Play for the file's animations. */
function showMorphs() {
  const info = viewer.info(), box = $("morphs");
  box.replaceChildren();
  for (const node of info.morphs) {
    if (info.morphs.length > 1) { // whose sliders these are
      const title = document.createElement("div");
      title.className = "node";
      title.textContent = node.name;
      box.append(title);
    }
    node.targets.forEach((name, t) => {
      const label = document.createElement("label"), slider = document.createElement("input"), out = document.createElement("output");
      label.append(`${name}`, slider, out);
      label.title = `${node.name}: morph target ${t}${node.shapes ? " (relit from its baked shapes)" : ""}`;
      Object.assign(slider, { type: "range", min: "0", max: "1", step: "0.01", value: String(node.weights[t]) });
      slider.dataset.mesh = node.mesh;
      slider.dataset.target = t;
      out.textContent = node.weights[t].toFixed(2);
      slider.addEventListener("input", () => {
        viewer.setMorph(node.mesh, t, Number(slider.value));
        out.textContent = Number(slider.value).toFixed(2);
        $("play").checked = false;
        showState();
      });
      box.append(label);
    });
  }
  $("animations").hidden = !info.animations;
  $("play").checked = info.playing;
}

/** The sliders where the weights are now (the animations move them). */
function showWeights() {
  const info = viewer.info();
  for (const slider of $("morphs").querySelectorAll("input")) {
    const node = info.morphs.find((m) => m.mesh === Number(slider.dataset.mesh));
    const w = node ? node.weights[Number(slider.dataset.target)] : 0;
    slider.value = String(w);
    slider.nextElementSibling.textContent = w.toFixed(2);
  }
}

function load(source, label) {
  const loading = loadNow(source, label);
  window.prtViewer.loading = loading.catch((err) => ({ error: err.message })); // the last load, however started
  return loading;
}

async function loadNow(source, label) {
  say(`Loading ${label}...`);
  try {
    const summary = await viewer.load(source);
    say(summary.problems.join("\n"));
    showMorphs();
    showState();
    return summary;
  } catch (err) {
    if (!(err instanceof SupersededError)) say(`${label}: ${err.message}`, true);
    throw err;
  }
}

async function start() {
  const simd = await loadKernel();
  viewer = new PrtViewer($("view"));
  window.addEventListener("resize", () => viewer.resize());
  $("rotation").addEventListener("input", (e) => { viewer.setRotation((Number(e.target.value) * Math.PI) / 180); showState(); });
  $("exposure").addEventListener("input", (e) => { viewer.setExposure(Number(e.target.value)); showState(); });
  $("backdrop").addEventListener("change", (e) => { viewer.setBackdrop(e.target.value); showState(); });
  $("play").addEventListener("change", (e) => { viewer.playAnimations(e.target.checked); showState(); });
  setInterval(() => { if (viewer.playing) showWeights(); }, 250);
  $("file").addEventListener("change", (e) => {
    const file = e.target.files[0];
    if (file) file.arrayBuffer().then((data) => load(data, file.name)).catch(() => {});
  });
  // Drag with the left button turns the environment (right: orbit; wheel: zoom).
  let dragging = null;
  const canvas = $("view");
  canvas.addEventListener("pointerdown", (e) => { if (e.button === 0) { dragging = { x: e.clientX, r: viewer.rotation }; canvas.setPointerCapture(e.pointerId); } });
  canvas.addEventListener("pointermove", (e) => {
    if (!dragging) return;
    viewer.setRotation(dragging.r + ((e.clientX - dragging.x) / canvas.clientWidth) * 2 * Math.PI);
    showState();
  });
  canvas.addEventListener("pointerup", () => { dragging = null; });
  document.addEventListener("dragover", (e) => { e.preventDefault(); document.body.classList.add("dragging"); });
  document.addEventListener("dragleave", () => document.body.classList.remove("dragging"));
  document.addEventListener("drop", (e) => {
    e.preventDefault();
    document.body.classList.remove("dragging");
    const file = e.dataTransfer.files[0];
    if (file) file.arrayBuffer().then((data) => load(data, file.name)).catch(() => {});
  });
  window.prtViewer.load = (source) => load(source, typeof source === "string" ? source : "the file");
  window.prtViewer.setRotation = (radians) => { viewer.setRotation(radians); showState(); return viewer.info(); };
  window.prtViewer.setExposure = (stops) => { viewer.setExposure(stops); showState(); return viewer.info(); };
  window.prtViewer.setBackdrop = (mode) => { viewer.setBackdrop(mode); showState(); return viewer.info(); };
  window.prtViewer.setMorph = (mesh, target, weight) => {
    viewer.setMorph(mesh, target, weight);
    showWeights();
    $("play").checked = false;
    showState();
    return viewer.info();
  };
  window.prtViewer.playAnimations = (on) => { viewer.playAnimations(on); $("play").checked = viewer.playing; return viewer.info(); };
  window.prtViewer.vertexColors = (index) => viewer.vertexColors(index);
  window.prtViewer.vertexPositions = (index) => viewer.vertexPositions(index);
  window.prtViewer.worldPositions = (index) => viewer.worldPositions(index);
  window.prtViewer.lightmap = (index) => {
    const map = viewer.lightmap(index);
    return map && { width: map.width, height: map.height, data: Array.from(map.data) };
  };
  window.prtViewer.info = () => ({ ...viewer.info(), simd });
  window.prtViewer.message = () => $("message").textContent;
  window.prtViewer.benchmark = (updates) => viewer.benchmark(updates);
  window.prtViewer.benchmarkMorphs = (updates) => viewer.benchmarkMorphs(updates);
  window.prtViewer.setCamera = (view) => { viewer.setCamera(view); return viewer.info(); };
  const file = new URLSearchParams(location.search).get("file");
  if (file) await load(file, file).catch(() => {});
  else say("Drop a .glb exported by PRT Bake (with Include Transfer), or pick one above");
}

let ready;
window.prtViewer = { ready: new Promise((resolve, reject) => { ready = { resolve, reject }; }) };
start().then(() => ready.resolve(true), (err) => { say(`The viewer could not start: ${err.message}`, true); ready.reject(err); });
