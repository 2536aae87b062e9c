// The first look at a file (issue 21): the exposure it opens at, and the backdrop behind it.
//
// Exposure. A file says its own (extras.prt.exposure, the bake's); the page keeps it when
// the relit colours fit under it, and otherwise chooses one: the stops that put the 99th
// percentile of the vertices' largest channel at 0.9 (the rule of tests/scripts/demo.py's
// choose_exposure, which `make demo` bakes with). "Fit" means the same brightest 1 % stays
// at or below 1, so at most 1 % of the vertices clip.
//
// Backdrop. A soft grey gradient by default, drawn in display values (no exposure, no
// tone mapping), so it never competes with the mesh; or the SH sky itself, either as the
// transfer sees it (it rings: at order 5 a bright sun's projection swings below zero into
// red and black blotches) or windowed per band by the add-on's Hanning window
// (prt/sh.py window(order, "hanning"): (1 + cos(pi l / order)) / 2), with, where the
// windowed sky still dips below zero (a low-order lobe that no window of the high bands
// removes), every band above 0 scaled by one more factor just enough to lift its minimum
// to zero. Or, where the export carried it (Include HDRI Backdrop: extras.prt.backdrop, a
// Radiance .hdr in a buffer view), the HDRI itself: decoded by three.js's HDRLoader and
// shown as the scene's equirect background, turned as the light turns and, being linear
// light, tone-mapped with the mesh (the renderer's 2^exposure), so it matches the mesh.
import * as THREE from "three";
import { HDRLoader } from "three/addons/loaders/HDRLoader.js";
import * as sh from "./sh.js";

export const EXPOSURE_RULE = { percentile: 99, at: 0.9 };
export const EXPOSURE_RULE_TEXT = "the brightest 1 % of the relit vertices at 0.9";
export const BACKDROPS = ["neutral", "sky", "sky-unwindowed", "hdri"];

/** numpy's percentile (linear interpolation) of ``values`` at ``p`` (0 to 100). */
export function percentile(values, p) {
  const sorted = Float64Array.from(values).sort();
  if (!sorted.length) return NaN;
  const at = ((sorted.length - 1) * p) / 100, low = Math.floor(at), high = Math.min(low + 1, sorted.length - 1);
  return sorted[low] + (at - low) * (sorted[high] - sorted[low]);
}

/** The exposure to open at, from each vertex's largest linear channel (``peaks``) and the
 *  file's exposure (``file``: stops, or null where the file says none):
 *  {stops, source: "file" | "chosen", file, top (the 99th percentile), clipped (the share
 *  of vertices above 1 at the file's exposure), why (a sentence for the page)}. */
export function chooseExposure(peaks, file) {
  const top = percentile(peaks, EXPOSURE_RULE.percentile);
  const at = (stops) => (Number.isFinite(top) ? top * 2 ** stops : 0);
  const clipped = file === null || !peaks.length ? null : peaks.filter((x) => x * 2 ** file > 1).length / peaks.length;
  const stops1 = (s) => `${s >= 0 ? "+" : "\u2212"}${Math.abs(s).toFixed(2)}`;
  if (file !== null && (!Number.isFinite(top) || at(file) <= 1)) {
    const where = Number.isFinite(top) ? `; its brightest 1 % of the vertices at ${at(file).toFixed(2)}` : "";
    return { stops: file, source: "file", file, top, clipped, why: `Exposure ${stops1(file)}: the file's${where}` };
  }
  if (!(top > 0)) return { stops: file ?? 0, source: "file", file, top, clipped, why: "Exposure: nothing lit to choose from" };
  const stops = Math.round(Math.log2(EXPOSURE_RULE.at / top) * 100) / 100;
  const because = file === null ? "the file gives none"
    : `the file's ${stops1(file)} would clip ${(100 * clipped).toFixed(1)} % of the vertices`;
  return { stops, source: "chosen", file, top, clipped, why: `Exposure ${stops1(stops)}, chosen: ${EXPOSURE_RULE_TEXT} (${because})` };
}

/** prt/sh.py window(order, "hanning", width): per band l, (1 + cos(pi l / width)) / 2 for
 *  l < width, else 0. */
export function hanning(order, width = order) {
  return Array.from({ length: order }, (_, l) => (l / width < 1 ? 0.5 * (1 + Math.cos((Math.PI * l) / width)) : 0));
}

/** ``count`` directions spread evenly over the sphere (a Fibonacci lattice). */
export function sphereDirections(count) {
  const golden = Math.PI * (3 - Math.sqrt(5));
  return Array.from({ length: count }, (_, i) => {
    const z = 1 - (2 * i + 1) / count, r = Math.sqrt(1 - z * z);
    return [r * Math.cos(golden * i), r * Math.sin(golden * i), z];
  });
}

/** The SH radiance (rows of [R, G, B], ``order`` bands) at each of ``directions``, each band l times ``bands[l]``. */
export function evaluate(rows, order, bands, directions) {
  return directions.map((d) => {
    const y = sh.basis(d, order), out = [0, 0, 0];
    for (let l = 0; l < order; l++) {
      for (let j = l * l; j < (l + 1) * (l + 1); j++) for (let c = 0; c < 3; c++) out[c] += bands[l] * y[j] * rows[j][c];
    }
    return out;
  });
}

const channelMinima = (values) => [0, 1, 2].map((c) => Math.min(...values.map((v) => v[c])));

/** The backdrop's window for the SH sky ``rows`` of ``order`` bands (its minimum over the
 *  sphere does not change as it turns, so once a file): {bands (the factor of each band),
 *  hanning, lift (the extra factor of the bands above 0), minimum (per channel, on
 *  ``samples`` directions: unwindowed, Hanning-windowed, and with the lift)}. */
export function skyWindow(rows, order, samples = 4096) {
  const directions = sphereDirections(samples);
  const dc = rows[0].map((x) => x * 0.28209479177387814); // band 0's radiance, the same everywhere
  const hann = hanning(order);
  const windowed = evaluate(rows, order, hann, directions);
  const low = channelMinima(windowed);
  // radiance = dc + t (windowed - dc): the least t over the channels that lifts each minimum to 0.
  const lift = Math.min(1, ...low.map((m, c) => (m < 0 ? Math.max(0, dc[c]) / (dc[c] - m) : 1)));
  const bands = hann.map((w, l) => (l === 0 ? w : w * lift));
  return {
    bands, hanning: hann, lift, directions: samples,
    minimum: {
      unwindowed: channelMinima(evaluate(rows, order, hann.map(() => 1), directions)),
      hanning: low,
      windowed: channelMinima(evaluate(rows, order, bands, directions)),
    },
  };
}

/** The neutral backdrop: a soft grey gradient over the whole view (lighter at the top), in
 *  display values: drawn first, under everything, unchanged by the exposure. */
export function neutralBackdrop() {
  const mesh = new THREE.Mesh(new THREE.PlaneGeometry(2, 2), new THREE.ShaderMaterial({
    depthTest: false, depthWrite: false, toneMapped: false,
    vertexShader: "varying float vHeight; void main() { vHeight = position.y * 0.5 + 0.5; gl_Position = vec4(position.xy, 0.0, 1.0); }",
    fragmentShader: `varying float vHeight;
      void main() { gl_FragColor = vec4(vec3(mix(0.13, 0.34, smoothstep(0.0, 1.0, vHeight))), 1.0); }`,
  }));
  mesh.frustumCulled = false;
  mesh.renderOrder = -2;
  mesh.name = "PRT backdrop";
  return mesh;
}

/** The first node's extras.prt.backdrop of a glTF (its parser) and its buffer view's
 *  bytes: {block, buffer}, or null when the file carries none. */
export async function backdropView(parser) {
  for (const node of parser.json.nodes || []) {
    const block = node.extras && node.extras.prt && node.extras.prt.format === "prt-bake" && node.extras.prt.backdrop;
    if (block && Number.isInteger(block.bufferView)) return { block, buffer: await parser.getDependency("bufferView", block.bufferView) };
  }
  return null;
}

/** The HDRI backdrop: the .hdr bytes decoded by three.js's own HDRLoader, an equirect
 *  texture (linear, half float, the file's top row up). */
export function hdriTexture(buffer) {
  const data = new HDRLoader().parse(buffer);
  const texture = new THREE.DataTexture(data.data, data.width, data.height, THREE.RGBAFormat, data.type);
  Object.assign(texture, { mapping: THREE.EquirectangularReflectionMapping, colorSpace: THREE.LinearSRGBColorSpace,
    minFilter: THREE.LinearFilter, magFilter: THREE.LinearFilter, generateMipmaps: false, flipY: true, needsUpdate: true });
  texture.name = "PRT backdrop";
  return texture;
}

// Blender (x, y, z) -> glTF (x, z, -y), as a matrix acting on Blender column vectors.
const C = [[1, 0, 0], [0, 0, 1], [0, -1, 0]];

/** scene.backgroundRotation for the light turned by ``R`` (Blender's axes, the relight's
 *  own Euler) through the World Mapping's ``mapping`` (rows): a world direction w shows
 *  the backdrop at mapping R w (Blender's axes; prt.gltf.BACKDROP_NOTE), which in glTF
 *  axes is three.js's equirect lookup. three.js samples at transpose(Euler's matrix) w. */
export function backdropRotation(R, mapping) {
  const M = sh.multiply(C, sh.multiply(sh.multiply(mapping, R), sh.transpose(C))); // the lookup, glTF axes
  const T = sh.transpose(M);
  const m = new THREE.Matrix4().set(...T[0], 0, ...T[1], 0, ...T[2], 0, 0, 0, 0, 1);
  return new THREE.Euler().setFromRotationMatrix(m, "XYZ");
}
