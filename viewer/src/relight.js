// The relight of one primitive: radiance[v][c] = sum_j T[v][j](c) * light[j][c], in
// WebAssembly SIMD (relight.wasm, 4 lanes per multiply) where the browser has it, else
// the same loop in JavaScript. Linear, scene-referred, before exposure.

let kernelModule = null;

/** Compile relight.wasm once; false (and the JavaScript loop) where SIMD is missing. */
export async function loadKernel(url = new URL("./relight.wasm", import.meta.url)) {
  try {
    const bytes = await (await fetch(url)).arrayBuffer();
    if (!WebAssembly.validate(bytes)) return false;
    kernelModule = await WebAssembly.compile(bytes);
    return true;
  } catch {
    kernelModule = null;
    return false;
  }
}

const align16 = (n) => Math.ceil(n / 16) * 16;

/** One product's memory: the packed transfer, the light rows and the output. */
class Product {
  constructor(packed, count, n2, width) {
    this.count = count;
    this.n2 = n2;
    this.width = width;
    const tBytes = align16(packed.byteLength), lBytes = n2 * 16, oBytes = align16(count * 12 + 4);
    if (kernelModule) {
      const pages = Math.ceil((tBytes + lBytes + oBytes) / 65536);
      this.instance = new WebAssembly.Instance(kernelModule, {});
      // The module exports its own memory: grow it once, then take the views (growing
      // again would detach them).
      const memory = this.instance.exports.memory;
      memory.grow(Math.max(0, pages - memory.buffer.byteLength / 65536));
      this.buffer = memory.buffer;
      this.run = width === 1 ? this.instance.exports.grey : this.instance.exports.rgb;
    } else {
      this.buffer = new ArrayBuffer(tBytes + lBytes + oBytes);
      this.run = null;
    }
    this.offsets = { t: 0, l: tBytes, o: tBytes + lBytes };
    this.transfer = new Float32Array(this.buffer, 0, packed.length);
    this.transfer.set(packed);
    this.light = new Float32Array(this.buffer, tBytes, n2 * 4);
    this.out = new Float32Array(this.buffer, tBytes + lBytes, count * 3);
  }

  /** out = transfer . rows (n2 rows of [r, g, b]). */
  apply(rows) {
    const L = this.light;
    for (let j = 0, l = 0; j < this.n2; j++, l += 4) {
      L[l] = rows[j][0];
      L[l + 1] = rows[j][1];
      L[l + 2] = rows[j][2];
      L[l + 3] = 0;
    }
    if (this.run) this.run(this.offsets.t, this.offsets.l, this.offsets.o, this.count, this.n2);
    else this.applyJs();
    return this.out;
  }

  applyJs() {
    const { transfer: T, light: L, out, n2, count, width } = this;
    const g1 = width === 1 ? 0 : 1, b2 = width === 1 ? 0 : 2; // grey: one value for R, G and B
    for (let v = 0, t = 0, o = 0; v < count; v++, o += 3) {
      let r = 0, g = 0, b = 0;
      for (let l = 0; l < 4 * n2; l += 4, t += width) {
        r += T[t] * L[l];
        g += T[t + g1] * L[l + 1];
        b += T[t + b2] * L[l + 2];
      }
      out[o] = r;
      out[o + 1] = g;
      out[o + 2] = b;
    }
  }
}

export class Relighter {
  /** ``transfer`` and ``bounce`` ({packed, count}, see format.packTransfer; bounce may be
   *  null) of a record with ``n2`` coefficients and ``channels``. */
  constructor(record, transfer, bounce = null) {
    this.count = transfer.count;
    this.main = new Product(transfer.packed, transfer.count, record.n2, record.channels);
    this.bounced = bounce ? new Product(bounce.packed, bounce.count, record.n2, record.channels) : null;
    // The product's own output is the radiance (no copy per relight: 1.2 MB at 100k).
    this.radiance = this.main.out;
    this.simd = Boolean(this.main.run);
  }

  /** Radiance per vertex (V * 3): the environment's ``local`` rows through the transfer,
   *  plus max(bounce . lightsLocal, 0) where the lights bounce (rows summed over the
   *  lights: sum_i E_i y_j(l_i); null without lights). The returned array is reused. */
  relight(local, lightsLocal = null) {
    const out = this.main.apply(local);
    if (!this.bounced || !lightsLocal) return out;
    const extra = this.bounced.apply(lightsLocal);
    for (let i = 0; i < out.length; i++) out[i] += Math.max(extra[i], 0);
    return out;
  }
}
