// Reading PRT Bake's node extras (extras.prt, schema versions 1 to 3; see the README's
// "glTF export" and prt/gltf.py): everything here is checked, so a bad file gets a
// message instead of a blank canvas.

import { DIAGONALS } from "./shapes.js";

export const FORMAT = "prt-bake";
export const VERSIONS = [1, 2, 3];

export class PrtFormatError extends Error {}

const isRows = (rows, count) => Array.isArray(rows) && rows.length >= count
  && rows.slice(0, count).every((r) => Array.isArray(r) && r.length === 3 && r.every(Number.isFinite));

/** The PRT record of a node's extras, or null when the node has none. ``name`` is for
 *  messages. Attribute names are lower-cased, as three.js's GLTFLoader names them. */
export function readPrt(extras, name) {
  const prt = extras && extras.prt;
  if (!prt || typeof prt !== "object" || prt.format !== FORMAT) return null;
  const fail = (why) => { throw new PrtFormatError(`${name}: ${why}`); };
  if (!Number.isInteger(prt.version)) fail("extras.prt has no version");
  if (prt.version > Math.max(...VERSIONS)) {
    fail(`made by a newer PRT Bake (format version ${prt.version}); this viewer reads versions ${VERSIONS.join(", ")}`);
  }
  if (!VERSIONS.includes(prt.version)) fail(`format version ${prt.version} is unknown`);
  const texels = prt.version >= 3 && prt.target === "texels";
  const order = prt.order, n2 = order * order;
  if (!Number.isInteger(order) || order < 1 || order > 30) fail(`SH order ${order} is not one this viewer relights (1 to 30)`);
  if (prt.channels !== 1 && prt.channels !== 3) fail(`channels must be 1 or 3, not ${prt.channels}`);
  if (texels) checkTexels(prt.texels, n2 * prt.channels, fail);
  else if (!Array.isArray(prt.attributes) || prt.attributes.length !== n2) fail(`it must name ${n2} transfer attributes`);
  const light = prt.light || {};
  if (!isRows(light.environment, n2)) fail(`light.environment must hold ${n2} rows of [R, G, B]`);
  const rotation = light.rotation_euler_xyz;
  if (!Array.isArray(rotation) || rotation.length !== 3 || !rotation.every(Number.isFinite)) fail("light.rotation_euler_xyz is not 3 angles");
  const lights = prt.version >= 2 && Array.isArray(prt.lights) ? prt.lights : [];
  lights.forEach((l, i) => {
    if (!l || typeof l !== "object") fail(`lights[${i}] is not a light`);
    if (!isRows([l.direction_world], 1) || !isRows([l.irradiance], 1)) fail(`lights[${i}] lacks its direction or irradiance`);
    if (l.turns_with_environment && !isRows([l.direction_environment], 1)) fail(`lights[${i}] lacks direction_environment`);
  });
  const lamps = prt.version >= 3 && Array.isArray(prt.lamps) ? prt.lamps : [];
  lamps.forEach((l, i) => {
    if (!l || typeof l !== "object" || !["POINT", "SPOT", "AREA"].includes(l.kind)) fail(`lamps[${i}] is not a lamp`);
    if (!isRows([l.position_world, l.direction_world, l.power], 3)) fail(`lamps[${i}] lacks its position, direction or power`);
    if (l.kind !== "AREA" && !isRows([l.intensity], 1)) fail(`lamps[${i}] lacks its intensity`);
  });
  const bounce = prt.version >= 2 && Array.isArray(prt.bounce_attributes) ? prt.bounce_attributes : [];
  if (bounce.length && bounce.length !== n2) fail(`bounce_attributes must name ${n2} attributes or none`);
  const shapes = prt.version >= 3 && prt.shapes && !texels ? readShapes(prt.shapes, n2, fail) : null;
  const backdrop = prt.backdrop ? readBackdrop(prt.backdrop, fail) : null;
  return {
    version: prt.version, order, n2, channels: prt.channels, target: texels ? "texels" : "vertices",
    texels: texels ? prt.texels : null,
    attributes: prt.attributes.map((a) => String(a).toLowerCase()),
    environment: light.environment.slice(0, n2).map((r) => r.map(Number)),
    rotation: rotation.map(Number),
    lights: lights.map((l) => ({
      directionWorld: l.direction_world, directionEnvironment: l.direction_environment,
      turns: Boolean(l.turns_with_environment), irradiance: l.irradiance, source: String(l.source || ""),
      node: String(l.node || ""),
    })),
    lamps: lamps.map((l) => ({
      kind: l.kind, name: String(l.name || ""), node: String(l.node || ""), position: l.position_world,
      direction: l.direction_world, power: l.power, intensity: l.intensity || null, radius: Number(l.radius) || 0,
      softFalloff: l.soft_falloff !== false, spotSize: Number(l.spot_size) || Math.PI,
      spotBlend: Number(l.spot_blend) || 0, castShadow: l.cast_shadow !== false,
    })),
    albedo: prt.version >= 2 && prt.albedo_attribute ? String(prt.albedo_attribute).toLowerCase() : "",
    bounce: bounce.map((a) => String(a).toLowerCase()),
    normal: prt.normal_attribute ? String(prt.normal_attribute).toLowerCase() : "",
    lampBounce: prt.lamp_bounce_attribute ? String(prt.lamp_bounce_attribute).toLowerCase() : "",
    shapes,
    backdrop,
    exposure: Number.isFinite(prt.exposure) ? prt.exposure : 0,
    exposureGiven: Number.isFinite(prt.exposure), // the page chooses one where the file says none
    source: String(light.source || ""),
  };
}

const lower = (names) => names.map((a) => String(a).toLowerCase());

/** A mesh baked at every shape key (extras.prt.shapes, version 3): its keys, the key of
 *  each morph target, and per baked shape j its key, value, target and attribute names
 *  (lower-cased, as three.js names them), or for a shape of two keys baked together
 *  ``together`` [[key a, value a], [key b, value b]] (key, value and target null); and
 *  ``diagonals`` {"a,b": "falling" | "rising"}, how each pair baked together splits its
 *  grid's cells. A key or target the file leaves out (a null dropped) is none. */
function readShapes(block, n2, fail) {
  if (typeof block !== "object" || block.kind !== "keys") fail("extras.prt.shapes is not a shape-key block");
  const keys = Array.isArray(block.keys) ? block.keys.map(String) : fail("shapes.keys is missing");
  const targets = Array.isArray(block.targets) ? block.targets : [];
  if (!targets.every((k) => Number.isInteger(k) && k > 0 && k < keys.length)) fail("shapes.targets names a key the mesh has not");
  const samples = Array.isArray(block.samples) ? block.samples : [];
  if (!samples.length || !samples[0] || samples[0].key !== 0) fail("shapes.samples must start with the basis");
  const keyed = (s) => s && Number.isInteger(s.key) && s.key >= 0 && s.key < keys.length && Number.isFinite(s.value);
  const twoKeys = (both) => both.length === 2 && both.every((k) => keyed(k) && k.key > 0) && both[0].key !== both[1].key;
  const diagonals = {}; // "a,b" -> how the cells of two keys baked together are split
  for (const pair of Array.isArray(block.together) ? block.together : []) {
    const [a, b] = pair && Array.isArray(pair.keys) ? pair.keys : [];
    if (!(Number.isInteger(a) && Number.isInteger(b) && a > 0 && a < b && b < keys.length) || !DIAGONALS.includes(pair.diagonal)) {
      fail("shapes.together must name two keys and a diagonal for each pair baked together");
    }
    diagonals[`${a},${b}`] = pair.diagonal;
  }
  return {
    keys, targets, diagonals,
    samples: samples.map((s, j) => {
      const together = s && Array.isArray(s.together) ? s.together : null;
      if (together ? !twoKeys(together) : !keyed(s)) fail(`shapes.samples[${j}] names no key and value, nor two keys together`);
      if (!Array.isArray(s.attributes) || s.attributes.length !== n2) fail(`shapes.samples[${j}] must name ${n2} transfer attributes`);
      const bounce = Array.isArray(s.bounce_attributes) ? s.bounce_attributes : [];
      if (bounce.length && bounce.length !== n2) fail(`shapes.samples[${j}] must name ${n2} bounce attributes or none`);
      if (!s.normal_attribute || !s.edge_attribute) fail(`shapes.samples[${j}] lacks its normal or edge attribute`);
      return {
        key: together ? null : s.key, value: together ? null : Number(s.value),
        target: !together && Number.isInteger(s.target) ? s.target : null,
        together: together ? together.map((k) => [k.key, Number(k.value)]) : null,
        attributes: lower(s.attributes), bounce: lower(bounce),
        normal: String(s.normal_attribute).toLowerCase(), edge: String(s.edge_attribute).toLowerCase(),
      };
    }),
  };
}

const isMatrix = (rows) => isRows(rows, 3) && rows.length === 3;

/** The HDRI backdrop (extras.prt.backdrop): its buffer view, size, the light's Euler and
 *  the World Mapping's rotation (identity where the file gives none). */
function readBackdrop(block, fail) {
  if (typeof block !== "object" || !Number.isInteger(block.bufferView)) fail("extras.prt.backdrop names no buffer view");
  if (block.mimeType !== "image/vnd.radiance") fail(`extras.prt.backdrop is ${block.mimeType}, not a Radiance .hdr`);
  if (!Number.isInteger(block.width) || !Number.isInteger(block.height)) fail("extras.prt.backdrop has no size");
  const rotation = block.rotation;
  if (!Array.isArray(rotation) || rotation.length !== 3 || !rotation.every(Number.isFinite)) fail("backdrop.rotation is not 3 angles");
  if (block.mapping_rotation && !isMatrix(block.mapping_rotation)) fail("backdrop.mapping_rotation is not 3 rows of 3");
  return { bufferView: block.bufferView, width: block.width, height: block.height, rotation: rotation.map(Number),
    mapping: block.mapping_rotation || [[1, 0, 0], [0, 1, 0], [0, 0, 1]] };
}

/** (V * 3) Float32Array of a VEC3 attribute (a baked normal or edge). */
export function readVectors(attributes, name, label) {
  const a = attributes[name];
  if (!a || a.itemSize !== 3) throw new PrtFormatError(`${label}: the attribute ${name.toUpperCase()} is missing or not VEC3`);
  return Float32Array.from({ length: a.count * 3 }, (_, i) => a.getComponent(Math.floor(i / 3), i % 3));
}

/** A texel bake's block: its resolution, TEXCOORD and the transfer's layers (enough for
 *  ``values`` values a texel), each a buffer view. */
function checkTexels(block, values, fail) {
  if (!block || typeof block !== "object") fail("extras.prt.texels is missing");
  if (!Number.isInteger(block.resolution) || block.resolution < 1) fail("texels.resolution is not a size");
  if (!Number.isInteger(block.texcoord) || block.texcoord < 0) fail("texels.texcoord is not a TEXCOORD index");
  const layers = Math.ceil(values / 4);
  for (const key of ["transfer", "bounced", "albedo_normal"]) {
    const entry = block[key];
    if (entry === undefined && key !== "transfer") continue;
    if (!entry || !Number.isInteger(entry.bufferView) || !Number.isInteger(entry.layers)) fail(`texels.${key} names no buffer view`);
    if (key !== "albedo_normal" && entry.layers !== layers) fail(`texels.${key} must have ${layers} layers, not ${entry.layers}`);
  }
}

/** The transfer of one primitive, packed per vertex as the relight reads it:
 *  grey [V * n2], RGB [V * n2 * 3], from its ``attributes`` (three.js BufferAttributes by
 *  lower-cased name). PrtFormatError naming what is missing or of the wrong width. */
export function packTransfer(record, attributes, name, names = record.attributes) {
  const width = record.channels;
  const columns = names.map((n) => {
    const a = attributes[n];
    if (!a) throw new PrtFormatError(`${name}: the transfer attribute ${n.toUpperCase()} is missing`);
    if (a.itemSize !== width) throw new PrtFormatError(`${name}: ${n.toUpperCase()} has ${a.itemSize} components, not ${width}`);
    return a;
  });
  const count = columns[0].count, n2 = record.n2;
  const packed = new Float32Array(count * n2 * width + 4); // + 4: the SIMD kernel reads one float past the end
  columns.forEach((a, j) => {
    if (a.count !== count) throw new PrtFormatError(`${name}: transfer attributes of different lengths`);
    if (a.normalized || a.isInterleavedBufferAttribute) { // getComponent maps integers to [-1, 1] and strides
      for (let v = 0; v < count; v++) for (let c = 0; c < width; c++) packed[(v * n2 + j) * width + c] = a.getComponent(v, c);
      return;
    }
    const src = a.array; // float32, tightly packed: PRT Bake's own files, the fast way
    for (let v = 0; v < count; v++) for (let c = 0; c < width; c++) packed[(v * n2 + j) * width + c] = src[v * width + c];
  });
  return { packed, count };
}
