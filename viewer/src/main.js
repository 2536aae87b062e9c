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
  $("exposure-value").textContent = info.exposure.toFixed(1);
  const prt = info.meshes.filter((m) => m.prt);
  const vertices = prt.reduce((n, m) => n + m.vertices, 0);
  $("status").textContent = prt.length
    ? `${prt.length} PRT mesh(es), ${vertices.toLocaleString("en")} vertices, order ${prt[0].order}; `
      + `${info.lights.length} light(s); relight ${info.relightMs.toFixed(1)} ms (${info.kernel})`
    : `${info.meshes.length} mesh(es), none with PRT data`;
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
  window.prtViewer.vertexColors = (index) => viewer.vertexColors(index);
  window.prtViewer.vertexPositions = (index) => viewer.vertexPositions(index);
  window.prtViewer.lightmap = (index) => {
    const map = viewer.lightmap(index);
    return map && { width: map.width, height: map.height, data: Array.from(map.data) };
  };
  window.prtViewer.info = () => ({ ...viewer.info(), simd });
  window.prtViewer.message = () => $("message").textContent;
  window.prtViewer.benchmark = (updates) => viewer.benchmark(updates);
  window.prtViewer.setCamera = (view) => { viewer.setCamera(view); return viewer.info(); };
  const file = new URLSearchParams(location.search).get("file");
  if (file) await load(file, file).catch(() => {});
  else say("Drop a .glb exported by PRT Bake (with Include Transfer), or pick one above");
}

let ready;
window.prtViewer = { ready: new Promise((resolve, reject) => { ready = { resolve, reject }; }) };
start().then(() => ready.resolve(true), (err) => { say(`The viewer could not start: ${err.message}`, true); ready.reject(err); });
