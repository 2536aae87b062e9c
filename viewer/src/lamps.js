// Point and Spot lamps (extras.prt.lamps, schema 3): each a three.js light with a shadow
// map, set so that three.js's own light is Cycles' direct light from a lamp of radius 0:
// albedo / pi * intensity * cos / d^2 (decay 2, no cut-off distance), a spot times
// smoothstep between the cosines where Cycles' blend starts and ends. Their bounced light,
// where the file has bounce attributes, is made here per vertex as Blender makes it
// (prt.relight.lamps_radiance): max(incident * sum_j B_j y_j(w), 0), w the vertex's own
// direction to the lamp in the mesh's frame. Area lamps have no three.js light with
// shadows: the page does not show their light (docs/lamps_gltf.md).
import * as THREE from "three";
import * as sh from "./sh.js";

export const DRAWN = ["POINT", "SPOT"];

/** three.js's penumbra for Cycles' spot blend: three.js ramps between cos(angle) and
 *  cos(angle (1 - penumbra)), Cycles between cos(h) and cos(h) + (1 - cos(h)) blend. A
 *  penumbra of at least 1e-4: GLSL's smoothstep is undefined for equal edges. */
export function spotPenumbra(size, blend) {
  const half = Math.min(size, Math.PI) / 2;
  if (!(half > 0)) return 1e-4;
  const inner = Math.acos(Math.min(Math.cos(half) + (1 - Math.cos(half)) * Math.min(blend, 1), 1));
  return Math.max(1 - inner / half, 1e-4);
}

/** The three.js light of a Point or Spot lamp, its shadow camera around ``sphere``
 *  (the PRT meshes' bounds, glTF axes). */
export function makeLamp(lamp, sphere) {
  const peak = Math.max(...lamp.intensity);
  const color = new THREE.Color(...lamp.intensity.map((e) => (peak > 0 ? e / peak : 1)));
  const three = lamp.kind === "SPOT" ? new THREE.SpotLight(color, peak, 0, Math.min(lamp.spotSize / 2, Math.PI / 2),
    spotPenumbra(lamp.spotSize, lamp.spotBlend), 2) : new THREE.PointLight(color, peak, 0, 2);
  three.name = lamp.node || lamp.name || "PRT lamp";
  three.position.set(...sh.blenderToGltf(lamp.position));
  const reach = three.position.distanceTo(sphere.center) + 1.2 * sphere.radius;
  three.castShadow = lamp.castShadow;
  three.shadow.mapSize.set(lamp.kind === "SPOT" ? 1024 : 512, lamp.kind === "SPOT" ? 1024 : 512);
  Object.assign(three.shadow.camera, { near: Math.max(1e-3 * reach, 1e-4), far: 2 * reach });
  three.shadow.bias = -0.0005;
  three.shadow.normalBias = 0.02 * sphere.radius;
  if (lamp.kind === "SPOT") {
    three.shadow.focus = Math.min(1, (0.47 * Math.PI) / three.angle); // a field of view under 170 degrees
    three.target.position.copy(three.position).add(new THREE.Vector3(...sh.blenderToGltf(lamp.direction)));
  }
  return three;
}

/** What the page reports of a lamp's three.js light (glTF axes), to check it against Blender. */
export function lampInfo(lamp, three) {
  const info = {
    name: lamp.name, kind: lamp.kind, node: lamp.node, type: three.type, position: three.position.toArray(),
    color: three.color.toArray(), intensity: three.intensity, decay: three.decay, distance: three.distance,
    castShadow: three.castShadow, shadowMap: three.shadow.mapSize.toArray(),
  };
  if (three.isSpotLight) {
    Object.assign(info, { angle: three.angle, penumbra: three.penumbra,
      toward: three.target.position.clone().sub(three.position).normalize().toArray() });
  }
  return info;
}

/** Cycles' spot mask for the unit direction ``from`` the lamp toward a point (its own
 *  cone, circular: the file's axes_world would make a scaled spot's elliptic). */
function spotMask(lamp, from) {
  const half = Math.min(lamp.spotSize, Math.PI) / 2, cosHalf = Math.cos(half);
  const z = from[0] * lamp.direction[0] + from[1] * lamp.direction[1] + from[2] * lamp.direction[2];
  const width = (1 - cosHalf) * lamp.spotBlend;
  if (!(width > 0)) return z > cosHalf ? 1 : 0;
  const x = Math.min(Math.max((z - cosHalf) / width, 0), 1);
  return x * x * (3 - 2 * x);
}

/** What a surface facing the lamp gets per unit intensity at distance squared ``d2``:
 *  1 / d^2 at radius 0, a soft-falloff disk's 1 / (d^2 + r^2), a sphere's 1 / max(d, r)^2. */
function falloff(lamp, d2) {
  const r2 = lamp.radius * lamp.radius;
  if (!(lamp.radius > 0)) return 1 / Math.max(d2, 1e-300);
  return 1 / (lamp.softFalloff ? d2 + r2 : Math.max(d2, r2));
}

/** (V * 3) the Point and Spot lamps' bounced light per vertex: ``bounce`` the packed
 *  bounce part ({packed, count}, format.packTransfer), ``worldPositions`` (V * 3,
 *  Blender's world axes), ``frame`` the mesh's rotation (rows: local = frame^T world). */
export function lampBounce(record, bounce, worldPositions, frame) {
  const { n2, order, channels } = record, count = bounce.count;
  const out = new Float32Array(count * 3);
  const frameT = sh.transpose(frame);
  for (const lamp of record.lamps.filter((l) => DRAWN.includes(l.kind))) {
    for (let v = 0; v < count; v++) {
      const w = [0, 1, 2].map((k) => lamp.position[k] - worldPositions[3 * v + k]);
      const d2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2], d = Math.sqrt(d2);
      if (!(d > 0)) continue;
      const toward = w.map((x) => x / d);
      const scale = falloff(lamp, d2) * (lamp.kind === "SPOT" ? spotMask(lamp, toward.map((x) => -x)) : 1);
      if (scale === 0) continue;
      const y = sh.basis(sh.times(frameT, toward), order);
      for (let c = 0; c < 3; c++) {
        let b = 0;
        const at = v * n2 * channels + (channels === 1 ? 0 : c);
        for (let j = 0; j < n2; j++) b += bounce.packed[at + j * channels] * y[j];
        out[3 * v + c] += Math.max(lamp.intensity[c] * scale * b, 0);
      }
    }
  }
  return out;
}
