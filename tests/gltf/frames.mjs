// The viewer's polar factor (viewer/src/sh.js polarFactor), which gives each mesh its
// frame as prt.frames.rotation_part does, on random matrices (some far from orthogonal,
// some with very unequal scales); the test holds them to scipy.linalg.polar.
//   node frames.mjs out.json
import { writeFile } from "node:fs/promises";
import { polarFactor } from "../../viewer/src/sh.js";

let seed = 987;
const random = () => { seed = (seed * 1103515245 + 12345) % 2147483648; return (seed / 2147483648) * 2 - 1; };
const cases = Array.from({ length: 50 }, (_, k) => {
  const m = [0, 1, 2].map(() => [0, 1, 2].map(random));
  if (k % 3 === 0) m.forEach((row) => { row[0] *= 1000; });
  if (k % 5 === 0) m.forEach((row) => { row[2] *= 1e-3; });
  return { matrix: m, polar: polarFactor(m) };
});
await writeFile(process.argv[2], JSON.stringify(cases));
