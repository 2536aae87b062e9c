// PrtViewer: a PRT Bake .glb in three.js, relit from its transfer whenever the
// environment turns. Each mesh with extras.prt shows its per-vertex radiance (the
// environment through the transfer, and the bright lights' bounced light) as emitted
// light, and the bright lights (extras.prt.lights, the file's KHR_lights_punctual) as
// three.js directional lights with shadow maps on its albedo: albedo / pi * E * cos,
// as Blender adds them; the Point and Spot lamps (extras.prt.lamps) likewise as three.js
// point and spot lights with shadow maps (lamps.js), their bounced light added to the
// vertices' radiance. Behind it a neutral grey by default, or the SH environment itself,
// reconstructed per pixel, Hanning-windowed or as the transfer sees it, or the HDRI the
// file carries (extras.prt.backdrop: the page opens on it) turned with the light (firstlook.js); the
// exposure the file opens at is its own unless the relit colours would clip (firstlook.js).
// The loader reads meshopt (EXT_meshopt_compression, KHR_mesh_quantization) and Draco
// (KHR_draco_mesh_compression) files, with three.js's own decoders, served by serve.mjs.
// A mesh baked at every shape key (extras.prt.shapes) relights on every change of its
// morph weights (setMorph, the sliders, the file's animations) from its baked shapes
// blended (shapes.js); three.js morphs its positions and normals, never its colours
// (this page's colours are the relight: the file's COLOR_0 deltas are not used).
// Display: linear light times 2^exposure, clamped, sRGB-encoded: Blender's Standard view.
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { DRACOLoader } from "three/addons/loaders/DRACOLoader.js";
import { MeshoptDecoder } from "three/addons/libs/meshopt_decoder.module.js";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import * as sh from "./sh.js";
import { PrtFormatError, packTransfer, readPrt, readVectors } from "./format.js";
import { Relighter } from "./relight.js";
import { TexelRelight, texelViews } from "./texels.js";
import { DRAWN, lampBounce, lampInfo, makeLamp } from "./lamps.js";
import { ShapeBlend } from "./shapes.js";
import { BACKDROPS, backdropRotation, backdropView, chooseExposure, hdriTexture, neutralBackdrop, skyWindow } from "./firstlook.js";

// Draco's decoder (three.js's copy, from this page's own node_modules: never a CDN).
const DRACO_PATH = new URL("../node_modules/three/examples/jsm/libs/draco/", import.meta.url).href;

// Blender (x, y, z) -> glTF (x, z, -y), as a matrix acting on Blender column vectors.
const C = [[1, 0, 0], [0, 0, 1], [0, -1, 0]];

/** A mesh's world rotation in Blender's axes (rows): the orthogonal factor of its glTF
 *  world matrix's polar decomposition (a mirrored one's is minus it), as PRT Bake's
 *  frame (prt.frames.rotation_part). */
function blenderRotation(object) {
  const e = object.matrixWorld.elements; // column-major
  const G = [0, 1, 2].map((i) => [0, 1, 2].map((j) => e[4 * j + i]));
  const Q = sh.polarFactor(G);
  const B = sh.multiply(sh.transpose(C), sh.multiply(Q, C));
  return sh.det3(G) < 0 ? B.map((r) => r.map((x) => -x)) : B;
}

/** The glTF node a three.js mesh belongs to: the walk up from a primitive stops at its
 *  own node, so a child never takes its parent's. */
function nodeOf(object, isNode) {
  let node = object;
  while (node && !isNode(node)) node = node.parent;
  return node;
}

/** A mesh baked at every shape key: its baked shapes read and taken into their local
 *  frames (shapes.js), the basis's transfer given; ``bounce`` whether the relight adds
 *  the lights' bounced light (then every shape's bounce part is blended too). */
function prepareShapes(record, attrs, name, basis, bounce) {
  const shapes = record.shapes.samples.map((s, j) => ({
    transfer: j === 0 ? basis.packed : packTransfer(record, attrs, name, s.attributes).packed,
    bounce: bounce && s.bounce.length ? packTransfer(record, attrs, name, s.bounce).packed : null,
    normals: readVectors(attrs, s.normal, name),
    edges: readVectors(attrs, s.edge, name),
  }));
  const samples = record.shapes.samples.slice(1).map((s) => s.together || [s.key, s.value]); // keyCoefficients' form
  return new ShapeBlend(record, shapes, samples, basis.count, record.shapes.diagonals);
}

/** (V * 3) the mesh's vertex positions in the world, Blender's axes. */
function worldPositions(object) {
  const position = object.geometry.attributes.position, p = new THREE.Vector3();
  const out = new Float64Array(position.count * 3);
  for (let v = 0; v < position.count; v++) {
    p.fromBufferAttribute(position, v).applyMatrix4(object.matrixWorld);
    out.set(sh.gltfToBlender([p.x, p.y, p.z]), 3 * v);
  }
  return out;
}

/** A file whose NORMAL a pipeline pruned (gltf-transform's prune drops it under an unlit
 *  material): the bake's own normals (extras.prt.normal_attribute, in the node's frame,
 *  Blender's axes) back in the mesh's frame, else three.js's from the faces, so the lights'
 *  direct light still has its cosine. */
function restoreNormals(geometry, record, attrs, mirrored) {
  const baked = record.normal && attrs[record.normal];
  if (!baked || baked.itemSize !== 3) { geometry.computeVertexNormals(); return; }
  const out = new Float32Array(baked.count * 3);
  for (let v = 0; v < baked.count; v++) {
    const [a, b, c] = [0, 1, 2].map((k) => baked.getComponent(v, k));
    out.set(mirrored ? [-a, -c, b] : [a, c, -b], 3 * v); // frame (x, -z, y) of the mesh's (x, y, z); mirrored: minus it
  }
  geometry.setAttribute("normal", new THREE.BufferAttribute(out, 3));
}

function prtMaterial(old) {
  const material = new THREE.MeshLambertMaterial({ vertexColors: true, side: old ? old.side : THREE.FrontSide });
  material.name = `PRT: ${old ? old.name : ""}`;
  material.onBeforeCompile = (shader) => {
    shader.vertexShader = shader.vertexShader
      .replace("#include <common>", "#include <common>\nattribute vec3 prtRadiance;\nvarying vec3 vPrtRadiance;")
      .replace("#include <begin_vertex>", "#include <begin_vertex>\nvPrtRadiance = prtRadiance;");
    shader.fragmentShader = shader.fragmentShader
      .replace("#include <common>", "#include <common>\nvarying vec3 vPrtRadiance;")
      .replace("vec3 totalEmissiveRadiance = emissive;", "vec3 totalEmissiveRadiance = vPrtRadiance;");
  };
  return material;
}

function skyMaterial(order) {
  return new THREE.ShaderMaterial({
    side: THREE.BackSide, depthWrite: false,
    defines: { ORDER: order, N2: order * order },
    uniforms: { coefficients: { value: Array.from({ length: order * order }, () => new THREE.Vector3()) } },
    vertexShader: `varying vec3 vDirection;
      void main() { vDirection = position; gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0); }`,
    fragmentShader: `uniform vec3 coefficients[N2]; varying vec3 vDirection;
      void main() {
        vec3 g = normalize(vDirection);
        vec3 d = vec3(g.x, -g.z, g.y); // Blender's axes
        float s = length(d.xy), cp = s > 0.0 ? d.x / s : 1.0, sp = s > 0.0 ? d.y / s : 0.0;
        float pmm = 0.28209479177387814, cm = 1.0, sm = 0.0;
        vec3 radiance = vec3(0.0);
        for (int m = 0; m < ORDER; m++) {
          if (m > 0) {
            pmm *= -sqrt(float(2 * m + 1) / float(2 * m)) * s;
            float c2 = cm * cp - sm * sp; sm = sm * cp + cm * sp; cm = c2;
          }
          float prev = 0.0, cur = pmm;
          for (int l = m; l < ORDER; l++) {
            if (l == m + 1) { prev = cur; cur = sqrt(float(2 * m + 3)) * d.z * pmm; }
            else if (l > m + 1) {
              float a = sqrt(float(4 * l * l - 1) / float(l * l - m * m));
              float b = sqrt(float((l - 1) * (l - 1) - m * m) / float(4 * (l - 1) * (l - 1) - 1));
              float next = a * (d.z * cur - b * prev); prev = cur; cur = next;
            }
            if (m == 0) radiance += cur * coefficients[l * (l + 1)];
            else radiance += 1.4142135623730951 * cur * (cm * coefficients[l * (l + 1) + m] + sm * coefficients[l * (l + 1) - m]);
          }
        }
        gl_FragColor = vec4(max(radiance, 0.0), 1.0);
        #include <tonemapping_fragment>
        #include <colorspace_fragment>
      }`,
  });
}

export class LoadError extends Error {}
/** A load that a later one overtook: the later file is the one shown. */
export class SupersededError extends LoadError {}

export class PrtViewer {
  constructor(canvas) {
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.toneMapping = THREE.LinearToneMapping; // saturate(exposure * linear): Blender's Standard
    this.renderer.outputColorSpace = THREE.SRGBColorSpace;
    this.renderer.shadowMap.enabled = true;
    this.renderer.shadowMap.type = THREE.PCFShadowMap;
    this.camera = new THREE.PerspectiveCamera(35, 1, 0.01, 1000);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.mouseButtons = { LEFT: null, MIDDLE: THREE.MOUSE.DOLLY, RIGHT: THREE.MOUSE.ROTATE };
    this.controls.touches = { ONE: null, TWO: THREE.TOUCH.DOLLY_ROTATE }; // one finger turns the light
    this.controls.addEventListener("change", () => this.render());
    this.scene = new THREE.Scene();
    this.backdropMode = "neutral";
    this.neutral = neutralBackdrop();
    this.scene.add(this.neutral);
    this.skyWindow = null;
    this.exposureChoice = null;
    this.draco = new DRACOLoader().setDecoderPath(DRACO_PATH);
    this.loader = new GLTFLoader().setMeshoptDecoder(MeshoptDecoder).setDRACOLoader(this.draco);
    this.meshes = []; // every mesh of the file, in the file's order: {object, name, prt?}
    this.lights = [];
    this.lamps = []; // {lamp, three}: the file's Point and Spot lamps
    this.lightDirections = null;
    this.rotation = 0;
    this.exposure = 0;
    this.lastRelightMs = 0;
    this.lastShapeMs = 0;
    this.tickAt = 0; // performance.now() of the last animation frame
    this.mixer = null;
    this.playing = false;
    this.record = null;
    this.resize();
  }

  resize() {
    const canvas = this.renderer.domElement;
    const w = canvas.clientWidth || canvas.width, h = canvas.clientHeight || canvas.height;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.render();
  }

  /** Load a .glb (URL or ArrayBuffer); resolves to a summary, rejects with LoadError or
   *  PrtFormatError whose message says what is wrong with the file. */
  async load(source) {
    const ticket = (this.loads = (this.loads || 0) + 1);
    let data = source;
    if (typeof source === "string") {
      const response = await fetch(source);
      if (!response.ok) throw new LoadError(`${source}: ${response.status} ${response.statusText}`);
      data = await response.arrayBuffer();
    }
    let gltf;
    try {
      gltf = await this.loader.parseAsync(data, "");
    } catch (err) {
      throw new LoadError(`This is not a glTF file this viewer can read (${err.message || err}); `
        + "export it again with File > Export > PRT Bake glTF (.glb)");
    }
    const views = await texelViews(gltf.parser).catch((err) => {
      throw new LoadError(`A texel bake's layers could not be read (${err.message || err}); export it again`);
    });
    const backdrop = await backdropView(gltf.parser).catch((err) => {
      throw new LoadError(`The file's HDRI backdrop could not be read (${err.message || err}); export it again`);
    });
    if (ticket !== this.loads) throw new SupersededError("another file was opened while this one loaded");
    this.clear();
    this.texelViews = views;
    const root = gltf.scene;
    root.updateMatrixWorld(true);
    const problems = [];
    const isNode = (o) => gltf.parser.associations.get(o)?.nodes !== undefined;
    try {
      root.traverse((object) => {
        if (!object.isMesh) return;
        const entry = { object, name: object.name, prt: null, node: nodeOf(object, isNode) };
        try {
          entry.prt = this.prepare(object, isNode);
        } catch (err) {
          if (!(err instanceof PrtFormatError)) throw err;
          problems.push(err.message);
        }
        this.meshes.push(entry);
      });
    } catch (err) {
      this.clear(); // nothing half-built stays on the page
      throw new LoadError(`This file could not be shown (${err.message || err}); export it again with PRT Bake`);
    }
    this.scene.add(root);
    this.root = root;
    const prt = this.meshes.filter((m) => m.prt);
    this.record = prt.length ? prt[0].prt.record : null;
    if (this.record) {
      this.rotation = this.record.rotation[2];
      this.exposure = this.record.exposure;
      const ours = this.record.lights.length || this.record.lamps.length;
      root.traverse((o) => { if (o.isLight && ours) o.visible = false; }); // ours replace them
      this.addSky();
      this.addHdri(backdrop, problems);
      this.addLights();
      this.addLamps();
    }
    if (this.hdri) this.backdropMode = "hdri"; // the file's HDRI, where it carries one
    else if (this.backdropMode === "hdri") this.backdropMode = "neutral";
    this.frame(root);
    this.startAnimations(gltf.animations || []);
    this.update();
    this.exposureChoice = this.record ? this.chooseExposure() : null;
    if (this.exposureChoice) this.setExposure(this.exposureChoice.stops);
    this.showBackdrop();
    this.render();
    const unshown = this.info().unshown;
    if (unshown.length) {
      problems.push(`Area lamp(s) ${unshown.join(", ")}: their light is in the file's COLOR_0, but this page relights `
        + "from the transfer and has no area light with shadows to draw them with, so it does not show it");
    }
    if (!this.meshes.length) problems.push("The file holds no mesh");
    else if (!prt.length && !problems.length) {
      problems.push("No PRT data in this file (no node has extras.prt): shown as three.js shows it. "
        + "Export with Include Transfer to relight it here");
    }
    return { ...this.info(), problems };
  }

  /** The relight of one mesh, or null when its glTF node has no extras.prt. ``isNode``
   *  tells a glTF node from the groups three.js adds for a mesh's primitives: the walk
   *  up from a primitive stops at its own node, so a child never takes its parent's. */
  prepare(object, isNode) {
    const node = nodeOf(object, isNode);
    const prt = node && node.userData && node.userData.prt;
    if (!prt || prt.format !== "prt-bake") return null;
    const record = readPrt(node.userData, node.name || object.name);
    if (record.target === "texels") return this.prepareTexels(record, object);
    const source = object.geometry, attrs = source.attributes;
    const transfer = packTransfer(record, attrs, object.name);
    const drawn = record.lamps.some((l) => DRAWN.includes(l.kind));
    const bounce = record.bounce.length && (record.lights.length || drawn)
      ? packTransfer(record, attrs, object.name, record.bounce) : null;
    const relighter = new Relighter(record, transfer, record.lights.length ? bounce : null);
    const shapes = record.shapes ? prepareShapes(record, attrs, object.name, transfer, Boolean(relighter.bounced)) : null;
    const frame = blenderRotation(object);
    // The lamps stay put as the environment turns: their bounced light is made once, or
    // read as the bake measured it (lamp_bounce_attribute).
    const measured = record.lampBounce && attrs[record.lampBounce];
    const lampLight = measured ? Float32Array.from({ length: transfer.count * 3 },
      (_, i) => measured.getComponent(Math.floor(i / 3), i % 3))
      : bounce && drawn ? lampBounce(record, bounce, worldPositions(object), frame) : null;
    const count = transfer.count;
    if (record.albedo && !attrs[record.albedo]) {
      throw new PrtFormatError(`${object.name}: the albedo attribute ${record.albedo.toUpperCase()} is missing`);
    }
    const albedo = record.albedo && attrs[record.albedo];
    const color = new Float32Array(count * 3).fill(1);
    if (albedo) for (let v = 0; v < count; v++) for (let c = 0; c < 3; c++) color[3 * v + c] = albedo.getComponent(v, c);
    // A geometry of this mesh's own (nodes sharing a glTF mesh share three.js's geometry,
    // and each gets its own light), with the file's attributes but the transfer, which
    // the relight now holds (no GPU memory for it).
    const geometry = new THREE.BufferGeometry();
    for (const [name, attribute] of Object.entries(attrs)) if (!name.startsWith("_prt_")) geometry.setAttribute(name, attribute);
    geometry.setIndex(source.index);
    for (const group of source.groups) geometry.addGroup(group.start, group.count, group.materialIndex);
    // three.js morphs the positions and normals; never the colours: "color" is the albedo here,
    // and the relight is the shape's light (the file's COLOR_0 deltas would add to it).
    for (const name of ["position", "normal"]) if (source.morphAttributes[name]) geometry.morphAttributes[name] = source.morphAttributes[name];
    geometry.morphTargetsRelative = source.morphTargetsRelative;
    object.geometry = geometry;
    geometry.setAttribute("color", new THREE.BufferAttribute(color, 3));
    if (!geometry.attributes.normal) restoreNormals(geometry, record, attrs, object.matrixWorld.determinant() < 0);
    const radiance = new THREE.BufferAttribute(relighter.radiance, 3); // the relight writes it in place
    radiance.setUsage(THREE.DynamicDrawUsage);
    geometry.setAttribute("prtRadiance", radiance);
    object.material = prtMaterial(Array.isArray(object.material) ? object.material[0] : object.material);
    object.castShadow = object.receiveShadow = true;
    return { record, relighter, radiance, frame, source, lampLight, shapes };
  }

  /** A texel bake: relit per pixel on the GPU (texels.js), drawn through its lightmap. */
  prepareTexels(record, object) {
    let texels;
    try {
      texels = new TexelRelight(record, this.texelViews, object);
    } catch (err) {
      throw new PrtFormatError(err.message);
    }
    const source = object.geometry;
    const geometry = source.clone();
    geometry.setAttribute("prtUv", source.attributes[texels.uvName]);
    object.geometry = geometry;
    object.material = texels.material(Array.isArray(object.material) ? object.material[0] : object.material);
    object.castShadow = object.receiveShadow = true;
    return { record, texels, frame: blenderRotation(object), source };
  }

  addSky() {
    const box = new THREE.Box3().setFromObject(this.root);
    // Inside the camera's far plane (frame(): 200 x the size), however small the model.
    const radius = (box.getSize(new THREE.Vector3()).length() || 1) * 50;
    // Up to order 10 (100 uniforms): higher orders would pass many GPUs' uniform limit, and
    // the sky is a backdrop; the relight uses every order.
    this.sky = new THREE.Mesh(new THREE.SphereGeometry(radius, 64, 32), skyMaterial(Math.min(this.record.order, 10)));
    this.sky.position.copy(box.getCenter(new THREE.Vector3()));
    this.sky.renderOrder = -1;
    this.scene.add(this.sky);
    const order = Math.min(this.record.order, 10);
    this.skyWindow = skyWindow(this.record.environment.slice(0, order * order), order);
  }

  /** The file's HDRI backdrop (extras.prt.backdrop), decoded: this.hdri {texture, width,
   *  height, mapping}; a backdrop that cannot be decoded is a problem, not a failed load. */
  addHdri(view, problems) {
    if (!view || !this.record.backdrop) return;
    try {
      const texture = hdriTexture(view.buffer);
      this.hdri = { texture, width: texture.image.width, height: texture.image.height, mapping: this.record.backdrop.mapping };
    } catch (err) {
      problems.push(`The file's HDRI backdrop could not be decoded (${err.message || err}): shown without it`);
    }
  }

  /** What the page shows behind the file: "neutral" (a soft grey gradient, the default),
   *  "sky" (the SH environment, Hanning-windowed against ringing), "sky-unwindowed" (as
   *  the transfer sees it) or "hdri" (the HDRI the file carries, where it does: the page
   *  opens on it). A file without PRT data has no sky: neutral. */
  setBackdrop(mode) {
    if (!BACKDROPS.includes(mode)) throw new RangeError(`backdrop must be one of ${BACKDROPS.join(", ")}, not ${mode}`);
    if (mode === "hdri" && !this.hdri) throw new RangeError("this file carries no HDRI backdrop (export it with Include HDRI Backdrop)");
    this.backdropMode = mode;
    this.showBackdrop();
    this.update();
  }

  showBackdrop() {
    const hdri = this.backdropMode === "hdri" && Boolean(this.hdri);
    const sky = !hdri && this.backdropMode !== "neutral" && Boolean(this.sky);
    if (this.sky) this.sky.visible = sky;
    this.neutral.visible = !sky && !hdri;
    this.scene.background = hdri ? this.hdri.texture : null;
  }

  /** Every vertex mesh's relit linear colours as the page draws them, the bright lights'
   *  direct light included (unshadowed: albedo / pi * E * max(n . l, 0)); the Point and Spot
   *  lamps' direct light, and texel bakes, are not counted. Per vertex its largest channel. */
  peaks() {
    const peaks = [], normalMatrix = new THREE.Matrix3(), n = new THREE.Vector3();
    const lights = this.lights.map(({ light }, i) => ({ E: light.irradiance, l: new THREE.Vector3(...sh.blenderToGltf(this.lightDirections[i])) }));
    for (const { object, prt } of this.meshes) {
      if (!prt || prt.texels) continue;
      const radiance = prt.radiance.array, attrs = object.geometry.attributes;
      const normal = attrs.normal, albedo = attrs.color;
      normalMatrix.getNormalMatrix(object.matrixWorld);
      for (let v = 0; v < prt.radiance.count; v++) {
        const rgb = [radiance[3 * v], radiance[3 * v + 1], radiance[3 * v + 2]];
        if (normal && lights.length) {
          n.fromBufferAttribute(normal, v).applyMatrix3(normalMatrix).normalize();
          for (const { E, l } of lights) {
            const cos = Math.max(n.dot(l), 0);
            for (let c = 0; c < 3; c++) rgb[c] += (albedo.getComponent(v, c) / Math.PI) * E[c] * cos;
          }
        }
        peaks.push(Math.max(...rgb));
      }
    }
    return peaks;
  }

  /** The exposure to open at (firstlook.js): the file's, unless the relit colours would clip. */
  chooseExposure() {
    return chooseExposure(this.peaks(), this.record.exposureGiven ? this.record.exposure : null);
  }

  /** The PRT meshes' bounding sphere (glTF axes). */
  bounds() {
    const box = new THREE.Box3();
    this.meshes.filter((m) => m.prt).forEach((m) => box.expandByObject(m.object));
    return box.getBoundingSphere(new THREE.Sphere());
  }

  addLamps() {
    const sphere = this.bounds();
    for (const lamp of this.record.lamps.filter((l) => DRAWN.includes(l.kind))) {
      const three = makeLamp(lamp, sphere);
      this.scene.add(three);
      if (three.isSpotLight) this.scene.add(three.target);
      this.lamps.push({ lamp, three });
    }
  }

  addLights() {
    const sphere = this.bounds();
    for (const light of this.record.lights) {
      const peak = Math.max(...light.irradiance);
      const three = new THREE.DirectionalLight(new THREE.Color(...light.irradiance.map((e) => (peak > 0 ? e / peak : 1))), peak);
      three.name = light.node || "PRT light";
      three.castShadow = true;
      three.shadow.mapSize.set(2048, 2048);
      const r = sphere.radius * 1.2;
      Object.assign(three.shadow.camera, { left: -r, right: r, top: r, bottom: -r, near: 0.01, far: 4 * r + 1 });
      three.shadow.bias = -0.0005;
      three.shadow.normalBias = 0.02 * sphere.radius;
      three.target.position.copy(sphere.center);
      this.scene.add(three, three.target);
      this.lights.push({ light, three, distance: 2 * r });
    }
  }

  frame(root) {
    const box = new THREE.Box3().setFromObject(root);
    if (box.isEmpty()) return;
    const center = box.getCenter(new THREE.Vector3()), size = box.getSize(new THREE.Vector3()).length() || 1;
    this.camera.position.copy(center).add(new THREE.Vector3(0, size * 0.25, size * 1.4));
    this.camera.near = size / 100;
    this.camera.far = size * 200;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(center);
    this.controls.update();
  }

  /** Look from ``position`` at ``target`` (glTF world axes: Y up) with a vertical field
   *  of view of ``fov`` degrees, as a Blender camera would (see tests/scripts/viewer_figure.py). */
  setCamera({ position, target, fov }) {
    this.camera.position.set(...position);
    this.controls.target.set(...target);
    if (fov) this.camera.fov = fov;
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.render();
  }

  /** Remove the file shown, and free what it held on the GPU. */
  clear() {
    if (this.root) {
      this.scene.remove(this.root);
      this.root.traverse((o) => {
        if (o.geometry) o.geometry.dispose();
        for (const m of [o.material].flat()) {
          if (!m) continue;
          for (const value of Object.values(m)) if (value && value.isTexture) value.dispose();
          m.dispose();
        }
      });
    }
    for (const { prt } of this.meshes) {
      if (prt) prt.source.dispose();
      if (prt && prt.texels) prt.texels.dispose();
    }
    if (this.sky) {
      this.scene.remove(this.sky);
      this.sky.geometry.dispose();
      this.sky.material.dispose();
    }
    for (const { three } of [...this.lights, ...this.lamps]) {
      this.scene.remove(three, three.target || three);
      three.dispose(); // its shadow map
    }
    this.lamps = [];
    this.playing = false;
    if (this.mixer) this.mixer.stopAllAction();
    this.mixer = null;
    if (this.hdri) this.hdri.texture.dispose();
    this.scene.background = null;
    this.root = this.sky = this.hdri = null;
    this.skyWindow = this.exposureChoice = null;
    this.neutral.visible = true;
    this.meshes = [];
    this.lights = [];
    this.lightDirections = null;
    this.record = null;
  }

  /** The environment turned about the up axis: ``radians`` is Scene.prt.rotation's Z. */
  setRotation(radians) {
    this.rotation = Number(radians);
    this.update();
  }

  /** Exposure in stops: the display's 2^stops (the radiance itself does not change). */
  setExposure(stops) {
    this.exposure = Number(stops);
    this.render();
  }

  /** Relight for the current rotation and draw. */
  update() {
    this.relight();
    this.render();
  }

  /** Relight every PRT mesh for the current rotation, move the lights and the sky; its
   *  time (performance.now(), milliseconds) is info().relightMs. */
  relight() {
    const start = performance.now();
    let kernelMs = 0, shapeMs = 0;
    if (this.record) {
      const [a, b] = this.record.rotation;
      const R = sh.eulerXYZ([a, b, this.rotation]);
      const order = this.record.order;
      // world = M(R^T) environment (SH); a light's direction world = R^T environment.
      const world = sh.apply(sh.rotation(sh.transpose(R), order), this.record.environment);
      const directions = this.record.lights.map((l) => (l.turns ? sh.times(sh.transpose(R), l.directionEnvironment) : l.directionWorld));
      this.lightDirections = directions;
      for (const entry of this.meshes) {
        const { prt } = entry;
        if (!prt) continue;
        const Q = sh.transpose(sh.multiply(R, prt.frame)); // local = M(O^T R^T) environment
        const local = sh.apply(sh.rotation(Q, prt.record.order), prt.record.environment);
        let lightsLocal = null;
        if (directions.length && (prt.record.bounce.length || (prt.texels && prt.texels.bounced))) {
          lightsLocal = Array.from({ length: prt.record.n2 }, () => [0, 0, 0]);
          directions.forEach((d, i) => {
            const y = sh.basis(sh.times(sh.transpose(prt.frame), d), prt.record.order);
            for (let j = 0; j < y.length; j++) for (let c = 0; c < 3; c++) lightsLocal[j][c] += y[j] * prt.record.lights[i].irradiance[c];
          });
        }
        if (prt.shapes) {
          const shapeStart = performance.now();
          this.followShape(entry.object, prt);
          shapeMs += performance.now() - shapeStart;
        }
        const product = performance.now();
        if (prt.texels) {
          prt.texels.relight(local, lightsLocal);
        } else {
          const out = prt.relighter.relight(local, lightsLocal);
          if (prt.lampLight) for (let i = 0; i < out.length; i++) out[i] += prt.lampLight[i];
          prt.radiance.needsUpdate = true;
        }
        kernelMs += performance.now() - product;
      }
      if (this.sky) {
        const bands = this.backdropMode === "sky" ? this.skyWindow.bands : null;
        this.sky.material.uniforms.coefficients.value.forEach((v, j) => {
          const w = bands ? bands[Math.floor(Math.sqrt(j))] : 1;
          v.set(...world[j].map((x) => w * x));
        });
      }
      if (this.hdri) this.scene.backgroundRotation.copy(backdropRotation(R, this.hdri.mapping)); // turns as the light
      this.lights.forEach(({ three, distance }, i) => {
        const g = sh.blenderToGltf(directions[i]);
        three.position.copy(three.target.position).add(new THREE.Vector3(...g).multiplyScalar(distance));
      });
    }
    this.lastRelightMs = performance.now() - start;
    this.lastKernelMs = kernelMs; // the products alone; the rest is the SH rotations
    this.lastShapeMs = shapeMs; // the shapes' blends and per-vertex turns (0 where no weight changed)
  }

  /** A mesh baked at every shape key: the transfer (and bounce part) of the shape its
   *  morph weights show, written into the relight's own arrays when they changed. */
  followShape(object, prt) {
    const { shapes: block } = prt.record, weights = object.morphTargetInfluences || [];
    const values = new Float64Array(block.keys.length);
    block.targets.forEach((k, t) => { values[k] = weights[t] || 0; });
    const { main, bounced } = prt.relighter;
    prt.shapes.blendInto(prt.shapes.coefficientsFor(values), main.transfer, bounced ? bounced.transfer : null);
  }

  /** The meshes of the glTF node of mesh ``index`` (a node's primitives share its weights). */
  nodeMeshes(index) {
    const entry = this.meshes[index];
    if (!entry) throw new RangeError(`no mesh ${index} (the file has ${this.meshes.length})`);
    return this.meshes.filter((m) => m.node === entry.node);
  }

  /** Morph target ``target`` of mesh ``index`` (and its node's other primitives) at
   *  ``weight``, then relight. Stops the file's animations, which would set it again. */
  setMorph(index, target, weight) {
    const meshes = this.nodeMeshes(index);
    const count = (meshes[0].object.morphTargetInfluences || []).length;
    if (!Number.isInteger(target) || target < 0 || target >= count) {
      throw new RangeError(`mesh ${index} has no morph target ${target} (it has ${count})`);
    }
    this.playAnimations(false);
    for (const m of meshes) m.object.morphTargetInfluences[target] = Number(weight);
    this.update();
  }

  /** Every node with morph targets: its first mesh's index, its name, its targets' names
   *  and weights. */
  morphs() {
    const seen = new Set(), out = [];
    this.meshes.forEach((m, index) => {
      const weights = m.object.morphTargetInfluences;
      if (!weights || !weights.length || seen.has(m.node)) return;
      seen.add(m.node);
      const names = [];
      for (const [name, t] of Object.entries(m.object.morphTargetDictionary || {})) names[t] = name;
      out.push({ mesh: index, name: (m.node && m.node.name) || m.name, targets: weights.map((_, t) => names[t] || `target ${t}`),
        weights: Array.from(weights), shapes: Boolean(m.prt && m.prt.shapes) });
    });
    return out;
  }

  /** Play the file's animations (their morph weights relight each frame), from the start. */
  startAnimations(clips) {
    this.clips = clips;
    if (!clips.length) return;
    this.mixer = new THREE.AnimationMixer(this.root);
    for (const clip of clips) this.mixer.clipAction(clip).play();
    this.playAnimations(true);
  }

  /** Animations on or off (a file without any: nothing to do). */
  playAnimations(on) {
    if (!this.mixer || this.playing === Boolean(on)) return;
    this.playing = Boolean(on);
    if (!this.playing) return;
    this.tickAt = performance.now();
    const tick = () => {
      if (!this.playing || !this.mixer) return;
      const now = performance.now();
      this.mixer.update((now - this.tickAt) / 1000);
      this.tickAt = now;
      this.update();
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  /** Milliseconds per relight over ``updates`` turns of the environment (after 5 to warm
   *  up; nothing drawn): with the WebAssembly kernel where it loaded, then with the
   *  JavaScript loop on the same data, as the baseline. */
  benchmark(updates = 60) {
    const products = this.meshes.filter((m) => m.prt && m.prt.relighter).flatMap((m) => [m.prt.relighter.main, m.prt.relighter.bounced])
      .filter(Boolean);
    const kernels = products.map((p) => p.run);
    const kernel = [];
    const turns = () => Array.from({ length: updates + 5 }, (_, i) => {
      this.rotation = (2 * Math.PI * i) / updates;
      this.relight();
      kernel.push(this.lastKernelMs);
      return this.lastRelightMs;
    }).slice(5);
    const result = { updates, wasm: kernels.length && kernels.every(Boolean) ? turns() : null };
    result.wasmKernel = kernel.splice(0).slice(5);
    products.forEach((p) => { p.run = null; });
    try {
      result.javascript = turns();
      result.javascriptKernel = kernel.slice(5);
    } finally {
      products.forEach((p, i) => { p.run = kernels[i]; });
    }
    result.lightmapMs = this.meshes.filter((m) => m.prt && m.prt.texels).map((m) => Array.from({ length: 6 }, (_, k) => {
      this.rotation = 0.3 * k; // a texel bake's whole relight on the GPU: every texel summed, read back
      this.relight();
      const start = performance.now();
      m.prt.texels.lightmap(this.renderer);
      return performance.now() - start;
    }).slice(1));
    this.update();
    return { ...result, ...this.info() };
  }

  /** Milliseconds per weight change of the first mesh baked at every shape key, over
   *  ``updates`` changes of its first target's weight (after 5 to warm up; nothing
   *  drawn): each the whole relight and, of it, the shapes' blend and turn. Never onto a
   *  baked sample (that is a copy): the weights step through (0.05, 0.95) off them. */
  benchmarkMorphs(updates = 30) {
    const entry = this.meshes.find((m) => m.prt && m.prt.shapes);
    if (!entry) return null;
    const weights = entry.object.morphTargetInfluences, kept = Array.from(weights);
    const relight = [], shapes = [];
    for (let i = 0; i < updates + 5; i++) {
      weights[0] = 0.05 + (0.9 * ((i * 7919) % 997)) / 997 + 1e-4; // scattered over the range
      this.relight();
      if (i >= 5) { relight.push(this.lastRelightMs); shapes.push(this.lastShapeMs); }
    }
    kept.forEach((w, t) => { weights[t] = w; });
    this.update();
    return { updates, relight, shapes, vertices: entry.object.geometry.attributes.position.count,
      order: entry.prt.record.order, channels: entry.prt.record.channels, baked: entry.prt.record.shapes.samples.length };
  }

  render() {
    this.renderer.toneMappingExposure = 2 ** this.exposure;
    this.renderer.render(this.scene, this.camera);
  }

  /** Linear RGB per glTF vertex of mesh ``index`` after the relight, before exposure and
   *  the display transform (the lights' and lamps' direct light, drawn by three.js, not
   *  included; their bounced light included). */
  vertexColors(index) {
    const entry = this.meshes[index];
    if (!entry) throw new RangeError(`no mesh ${index} (the file has ${this.meshes.length})`);
    if (!entry.prt || entry.prt.texels) return null;
    return Array.from(entry.prt.radiance.array);
  }

  /** A texel bake's relit light at every texel of mesh ``index``: {width, height, data}
   *  (Float32Array RGBA, rows bottom first as Blender's images, the file's units, before
   *  exposure and the display transform; the bright lights' direct light, drawn by
   *  three.js, not included), rendered on the GPU; null for a vertex bake. */
  lightmap(index) {
    const entry = this.meshes[index];
    if (!entry) throw new RangeError(`no mesh ${index} (the file has ${this.meshes.length})`);
    if (!entry.prt || !entry.prt.texels) return null;
    return entry.prt.texels.lightmap(this.renderer);
  }

  /** POSITION of mesh ``index`` (the glTF mesh's own frame). */
  vertexPositions(index) {
    const entry = this.meshes[index];
    if (!entry) throw new RangeError(`no mesh ${index} (the file has ${this.meshes.length})`);
    return Array.from(entry.object.geometry.attributes.position.array);
  }

  /** Every vertex of mesh ``index`` in the world (glTF axes), its POSITION dequantized and
   *  through its node's transform: comparable across files a pipeline quantized. */
  worldPositions(index) {
    const entry = this.meshes[index];
    if (!entry) throw new RangeError(`no mesh ${index} (the file has ${this.meshes.length})`);
    const position = entry.object.geometry.attributes.position, p = new THREE.Vector3(), out = [];
    for (let v = 0; v < position.count; v++) out.push(...p.fromBufferAttribute(position, v).applyMatrix4(entry.object.matrixWorld).toArray());
    return out;
  }

  info() {
    return {
      rotation: this.rotation, exposure: this.exposure, relightMs: this.lastRelightMs, shapeMs: this.lastShapeMs,
      morphs: this.morphs(), animations: (this.clips || []).length, playing: this.playing,
      kernel: this.meshes.some((m) => m.prt && m.prt.relighter && m.prt.relighter.simd) ? "wasm-simd" : "javascript",
      version: this.record ? this.record.version : null,
      exposureChoice: this.exposureChoice, // how the file opened: {stops, source, file, top, clipped, why}
      backdrop: {
        mode: this.backdropMode, window: this.skyWindow,
        shown: this.scene.background ? "hdri" : this.sky && this.sky.visible ? this.backdropMode : "neutral",
        hdri: this.hdri ? { width: this.hdri.width, height: this.hdri.height } : null, // what the file carries
        rotation: this.scene.background ? this.scene.backgroundRotation.toArray().slice(0, 3) : null,
      },
      // direction: toward the light, Blender's world axes, for the current rotation
      lights: this.lights.map(({ light }, i) => ({
        node: light.node, source: light.source, turns: light.turns, irradiance: light.irradiance,
        direction: this.lightDirections ? this.lightDirections[i] : null,
      })),
      lamps: this.lamps.map(({ lamp, three }) => lampInfo(lamp, three)),
      unshown: this.record ? this.record.lamps.filter((l) => !DRAWN.includes(l.kind)).map((l) => l.name) : [],
      meshes: this.meshes.map((m) => ({
        name: m.name, prt: Boolean(m.prt), vertices: m.object.geometry.attributes.position.count,
        order: m.prt ? m.prt.record.order : null, channels: m.prt ? m.prt.record.channels : null,
        target: m.prt ? m.prt.record.target : null,
      })),
    };
  }
}
