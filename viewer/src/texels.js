// Texel bakes in the viewer (extras.prt version 3, target "texels"): the transfer's
// float16 RGBA layers (extras.prt.texels, docs/conventions.md section 6) as one
// 2D texture array each, relit per pixel in the fragment shader with the light as
// uniforms, so a turn of the environment only sets uniforms. One sampler per array
// (transfer, bounced part, albedo and normal): RGB order 5 is 75 values in 19 layers of
// one sampler, far inside WebGL2's 16 samplers. Drawn through the lightmap's TEXCOORD
// as a Lambert material's emission (its albedo from the layers, so three.js's
// directional lights and shadow maps add the bright lights as they do for vertex
// bakes); lightmap() renders the same sum at every texel into a float target.
import * as THREE from "three";

/** The ArrayBuffers of every buffer view a texel bake of this glTF names, by index. */
export async function texelViews(parser) {
  const wanted = new Set();
  for (const node of parser.json.nodes || []) {
    const block = node.extras && node.extras.prt && node.extras.prt.target === "texels" && node.extras.prt.texels;
    if (!block) continue;
    for (const key of ["transfer", "bounced", "albedo_normal"]) if (block[key]) wanted.add(block[key].bufferView);
  }
  const views = new Map();
  await Promise.all([...wanted].map(async (i) => { views.set(i, await parser.getDependency("bufferView", i)); }));
  return views;
}

function arrayTexture(buffer, resolution, layers, name) {
  const halves = new Uint16Array(buffer, 0, layers * resolution * resolution * 4);
  if (halves.length !== layers * resolution * resolution * 4) throw new Error(`${name}: its layers are cut short`);
  const texture = new THREE.DataArrayTexture(halves, resolution, resolution, layers);
  Object.assign(texture, { format: THREE.RGBAFormat, type: THREE.HalfFloatType, magFilter: THREE.LinearFilter,
    minFilter: THREE.LinearFilter, wrapS: THREE.ClampToEdgeWrapping, wrapT: THREE.ClampToEdgeWrapping,
    generateMipmaps: false, flipY: false, needsUpdate: true });
  texture.colorSpace = THREE.NoColorSpace;
  return texture;
}

// The SH sum of one array at texture coordinates t (Blender's rows: bottom first), or
// with ``exact`` at the texel itself (texelFetch: lightmap() reads every texel as stored).
const SUM = `
vec3 prtSum(highp sampler2DArray layers, vec3 light[N2], vec2 t, ivec2 texel, bool exact) {
  vec3 r = vec3(0.0);
  for (int k = 0; k < LAYERS; k++) {
    vec4 v = exact ? texelFetch(layers, ivec3(texel, k), 0) : texture(layers, vec3(t, float(k)));
    for (int q = 0; q < 4; q++) {
      int m = 4 * k + q;
      if (m >= VALUES) break;
#if CHANNELS == 1
      r += v[q] * light[m];
#else
      int j = m / 3, c = m - 3 * j;
      r += v[q] * light[j] * vec3(c == 0 ? 1.0 : 0.0, c == 1 ? 1.0 : 0.0, c == 2 ? 1.0 : 0.0);
#endif
    }
  }
  return r;
}
vec3 prtLight(vec2 t, ivec2 texel, bool exact) {
  vec3 r = prtSum(prtTransfer, prtEnvironment, t, texel, exact);
#ifdef PRT_BOUNCED
  r += max(prtSum(prtBounced, prtLights, t, texel, exact), 0.0);
#endif
  return r;
}`;

export class TexelRelight {
  /** ``record`` from readPrt, ``views`` from texelViews, ``object`` the three.js mesh. */
  constructor(record, views, object) {
    const block = record.texels, res = block.resolution;
    const view = (key) => {
      const buffer = views.get(block[key].bufferView);
      if (!buffer) throw new Error(`${object.name}: texels.${key} names a missing buffer view`);
      return arrayTexture(buffer, res, block[key].layers, `${object.name}: texels.${key}`);
    };
    this.record = record;
    this.resolution = res;
    this.transfer = view("transfer");
    this.bounced = block.bounced && record.lights.length ? view("bounced") : null;
    this.surface = block.albedo_normal ? view("albedo_normal") : null;
    const vectors = () => Array.from({ length: record.n2 }, () => new THREE.Vector3());
    this.uniforms = {
      prtTransfer: { value: this.transfer }, prtEnvironment: { value: vectors() },
      prtBounced: { value: this.bounced }, prtLights: { value: vectors() }, prtSurface: { value: this.surface },
    };
    this.defines = { N2: record.n2, CHANNELS: record.channels, VALUES: record.n2 * record.channels,
      LAYERS: block.transfer.layers };
    if (this.bounced) this.defines.PRT_BOUNCED = "";
    this.uvName = block.texcoord === 0 ? "uv" : `uv${block.texcoord}`;
    if (!object.geometry.attributes[this.uvName]) throw new Error(`${object.name}: no TEXCOORD_${block.texcoord} for its lightmap`);
  }

  declarations() {
    return `uniform highp sampler2DArray prtTransfer; uniform vec3 prtEnvironment[N2];
      ${this.bounced ? "uniform highp sampler2DArray prtBounced; uniform vec3 prtLights[N2];" : ""}
      ${this.surface ? "uniform highp sampler2DArray prtSurface;" : ""}
      ${SUM}`;
  }

  /** The mesh's material: Lambert, its emission the relit light at the lightmap's UV, its
   *  albedo the baked one (three.js's lights add the bright lights' direct light). */
  material(old) {
    const material = new THREE.MeshLambertMaterial({ side: old ? old.side : THREE.FrontSide });
    material.name = `PRT texels: ${old ? old.name : ""}`;
    material.defines = { ...this.defines };
    material.onBeforeCompile = (shader) => {
      Object.assign(shader.uniforms, this.uniforms);
      shader.vertexShader = shader.vertexShader
        .replace("#include <common>", "#include <common>\nattribute vec2 prtUv;\nvarying vec2 vPrtUv;")
        .replace("#include <begin_vertex>", "#include <begin_vertex>\nvPrtUv = vec2(prtUv.x, 1.0 - prtUv.y);");
      shader.fragmentShader = shader.fragmentShader
        .replace("#include <common>", `#include <common>\nvarying vec2 vPrtUv;\n${this.declarations()}`)
        .replace("#include <color_fragment>", this.surface
          ? "#include <color_fragment>\ndiffuseColor.rgb = texture(prtSurface, vec3(vPrtUv, 0.0)).rgb;"
          : "#include <color_fragment>\ndiffuseColor.rgb = vec3(0.0);")
        .replace("vec3 totalEmissiveRadiance = emissive;", "vec3 totalEmissiveRadiance = prtLight(vPrtUv, ivec2(0), false);");
    };
    return material;
  }

  /** New light: ``local`` (n2 rows [R, G, B], the node's frame), ``lightsLocal`` (the
   *  bright lights' SH for the bounced part, or null). Uniforms only. */
  relight(local, lightsLocal) {
    this.uniforms.prtEnvironment.value.forEach((v, j) => v.set(...local[j]));
    if (lightsLocal) this.uniforms.prtLights.value.forEach((v, j) => v.set(...lightsLocal[j]));
  }

  /** {width, height, data}: the relit light (the environment and the bright lights'
   *  bounced light; their direct light is three.js's) at every texel, Float32Array RGBA,
   *  rows bottom first, before exposure and the display transform. */
  lightmap(renderer) {
    const res = this.resolution;
    if (!this.quad) {
      const material = new THREE.ShaderMaterial({
        glslVersion: THREE.GLSL3, defines: { ...this.defines }, uniforms: this.uniforms, depthTest: false,
        vertexShader: "void main() { gl_Position = vec4(position.xy, 0.0, 1.0); }",
        fragmentShader: `${this.declarations()}
          out vec4 prtOut;
          void main() { prtOut = vec4(prtLight(vec2(0.0), ivec2(gl_FragCoord.xy), true), 1.0); }`,
      });
      this.quad = new THREE.Mesh(new THREE.PlaneGeometry(2, 2), material);
      this.quad.frustumCulled = false;
      this.target = new THREE.WebGLRenderTarget(res, res, { type: THREE.FloatType, format: THREE.RGBAFormat,
        depthBuffer: false });
      this.camera = new THREE.OrthographicCamera(-1, 1, 1, -1, 0, 1);
    }
    const data = new Float32Array(res * res * 4);
    const previous = renderer.getRenderTarget(), tone = renderer.toneMapping;
    renderer.toneMapping = THREE.NoToneMapping;
    renderer.setRenderTarget(this.target);
    renderer.render(this.quad, this.camera);
    renderer.readRenderTargetPixels(this.target, 0, 0, res, res, data);
    renderer.setRenderTarget(previous);
    renderer.toneMapping = tone;
    return { width: res, height: res, data };
  }

  dispose() {
    for (const t of [this.transfer, this.bounced, this.surface]) if (t) t.dispose();
    if (this.quad) { this.quad.geometry.dispose(); this.quad.material.dispose(); this.target.dispose(); }
  }
}
