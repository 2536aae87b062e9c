// The viewer's shape blend pieces (viewer/src/shapes.js) on random data, in Node: each
// vertex's frame from a random edge and normal (some edges along the normal, some normals
// zero) as ZYZ pairs of F and of F^T, and random coefficients turned by them (orders 1 to
// 6, one and three channels), by the plain loops and by the unrolled kernel (summing two
// halves); and key coefficients for given values. The test holds the
// frames to their definition and the turns to scipy's spherical harmonics.
//   node shapes.mjs out.json
import { writeFile } from "node:fs/promises";
import { Turn, framePairs, keyCoefficients } from "../../viewer/src/shapes.js";

let seed = 4242;
const random = () => { seed = (seed * 1103515245 + 12345) % 2147483648; return (seed / 2147483648) * 2 - 1; };

const frames = [];
for (let k = 0; k < 60; k++) {
  const n = [random(), random(), random()];
  let e = [random(), random(), random()];
  if (k % 7 === 0) e = n.map((x) => 2 * x); // along the normal: the fixed axis stands in
  if (k % 11 === 0) e = [0, 0, 0];
  const zero = k % 13 === 0;
  const normal = zero ? [0, 0, 0] : n;
  for (const transpose of [false, true]) {
    const pairs = new Float64Array(6);
    framePairs(e, normal, 0, 1e-6, transpose, pairs);
    frames.push({ edge: e, normal, transpose, pairs: Array.from(pairs) });
  }
}
const turns = [];
for (const order of [1, 2, 3, 5, 6]) {
  for (const channels of [1, 3]) {
    const turn = new Turn(order, channels);
    for (let k = 0; k < 4; k++) {
      const { pairs } = frames[(7 * k + order) % frames.length];
      const coefficients = Array.from({ length: order * order * channels }, random);
      turn.a.set(coefficients);
      turn.apply(pairs);
      const unrolled = new Float64Array(coefficients.length); // the hot path's kernel, on a layer of two halves
      const half = Float64Array.from(coefficients, (x) => x / 2);
      turn.kernel(1, [half, half], [1, 1], 2, Float64Array.from(pairs), unrolled);
      turns.push({ order, channels, pairs, coefficients, turned: Array.from(turn.a), unrolled: Array.from(unrolled) });
    }
  }
}
// Key 1 sampled at 1/3, 2/3, 1 (shapes 1 to 3), key 2 at 1 (shape 4), key 3 at 0.5 and 1.
const samples = [[1, 1 / 3], [1, 2 / 3], [1, 1], [2, 1], [3, 0.5], [3, 1]];
const values = [[0, 0, 0, 0], [0, 0.5, 0, 0], [0, 1 / 3, 0, 0], [0, 1, 1, 0], [0, 1.5, -0.5, 0.25], [0, 0.2, 0, 0.75]];
const coefficients = values.map((v) => ({ values: v, c: Array.from(keyCoefficients(v, samples)) }));
await writeFile(process.argv[2], JSON.stringify({ frames, turns, samples, coefficients }));
