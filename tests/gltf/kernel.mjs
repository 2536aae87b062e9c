// The viewer's relight product (viewer/src/relight.js) on random data, in Node: the
// WebAssembly SIMD kernel and the JavaScript loop, each against a float64 sum, for both
// transfer widths, several orders, and vertex counts on either side of the kernel's
// four-vertex passes.
//   node kernel.mjs out.json
// Writes, per case, the largest error of each path relative to sum_j |T_j L_j|.
import { readFile, writeFile } from "node:fs/promises";
import { loadKernel, Relighter } from "../../viewer/src/relight.js";

const [outPath] = process.argv.slice(2);
const realFetch = globalThis.fetch;
// Node's fetch does not read file: URLs, which is where relight.js finds relight.wasm here.
globalThis.fetch = async (url) => (String(url).startsWith("file:")
  ? { arrayBuffer: async () => (await readFile(new URL(url))).buffer } : realFetch(url));

let seed = 12345;
const random = () => { seed = (seed * 1103515245 + 12345) % 2147483648; return seed / 2147483648 - 0.5; };

const simd = await loadKernel();
const cases = [];
for (const channels of [1, 3]) {
  for (const order of [1, 2, 5]) {
    const n2 = order * order;
    for (const count of [1, 2, 3, 4, 5, 7, 8, 9, 1003]) {
      const packed = new Float32Array(count * n2 * channels + 4).map(random);
      const light = Array.from({ length: n2 }, () => [random(), random(), random()]);
      const relighter = new Relighter({ n2, channels }, { packed, count });
      const wasm = Float32Array.from(relighter.relight(light));
      relighter.main.run = null; // the JavaScript loop on the same data
      const js = Float32Array.from(relighter.relight(light));
      let wasmError = 0, jsError = 0;
      for (let v = 0; v < count; v++) {
        for (let c = 0; c < 3; c++) {
          let sum = 0, scale = 0;
          for (let j = 0; j < n2; j++) {
            const term = packed[(v * n2 + j) * channels + (channels === 1 ? 0 : c)] * light[j][c];
            sum += term;
            scale += Math.abs(term);
          }
          wasmError = Math.max(wasmError, Math.abs(wasm[3 * v + c] - sum) / scale);
          jsError = Math.max(jsError, Math.abs(js[3 * v + c] - sum) / scale);
        }
      }
      cases.push({ channels, order, count, simd: relighter.simd, wasmError, jsError });
    }
  }
}
await writeFile(outPath, JSON.stringify({ simd, cases }));
