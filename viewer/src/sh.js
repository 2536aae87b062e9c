// Real spherical harmonics as extras.prt.sh states them (PRT Bake's docs/conventions.md):
// orthonormal, Condon-Shortley phase, theta from +Z, phi from +X toward +Y, index
// j = l(l+1) + m; and rotations of SH coefficients. Directions are in Blender's axes.

/** y_j(d) for j < order^2 at a unit direction d = [x, y, z] (Float64Array). */
export function basis([x, y, z], order) {
  const out = new Float64Array(order * order);
  const s = Math.hypot(x, y);
  const cp = s > 0 ? x / s : 1, sp = s > 0 ? y / s : 0;
  let pmm = 1 / Math.sqrt(4 * Math.PI), cm = 1, sm = 0; // P_m^m normalised; cos(m phi), sin(m phi)
  for (let m = 0; m < order; m++) {
    if (m > 0) {
      pmm *= -Math.sqrt((2 * m + 1) / (2 * m)) * s;
      [cm, sm] = [cm * cp - sm * sp, sm * cp + cm * sp];
    }
    let prev = 0, cur = pmm;
    for (let l = m; l < order; l++) {
      if (l === m + 1) [prev, cur] = [cur, Math.sqrt(2 * m + 3) * z * pmm];
      else if (l > m + 1) {
        const a = Math.sqrt((4 * l * l - 1) / (l * l - m * m));
        const b = Math.sqrt(((l - 1) ** 2 - m * m) / (4 * (l - 1) ** 2 - 1));
        [prev, cur] = [cur, a * (z * cur - b * prev)];
      }
      if (m === 0) out[l * (l + 1)] = cur;
      else {
        out[l * (l + 1) + m] = Math.SQRT2 * cur * cm;
        out[l * (l + 1) - m] = Math.SQRT2 * cur * sm;
      }
    }
  }
  return out;
}

/** Gauss-Legendre nodes and weights on [-1, 1] (Newton on the Legendre recurrence). */
function gaussLegendre(n) {
  const nodes = new Float64Array(n), weights = new Float64Array(n);
  for (let i = 0; i < n; i++) {
    let z = Math.cos(Math.PI * (i + 0.75) / (n + 0.5)), dp = 1;
    for (let it = 0; it < 100; it++) {
      let p0 = 1, p1 = z;
      for (let k = 2; k <= n; k++) [p0, p1] = [p1, ((2 * k - 1) * z * p1 - (k - 1) * p0) / k];
      dp = (n * (z * p1 - p0)) / (z * z - 1); // P_n'(z) from P_n and P_(n-1)
      const step = p1 / dp;
      z -= step;
      if (Math.abs(step) < 1e-15) break;
    }
    nodes[i] = z;
    weights[i] = 2 / ((1 - z * z) * dp * dp);
  }
  return { nodes, weights };
}

const quadratures = new Map();

/** Directions and weights integrating exactly every product of two SH of band < order. */
function quadrature(order) {
  if (!quadratures.has(order)) {
    const { nodes, weights } = gaussLegendre(order); // exact in z to degree 2 order - 1
    const nPhi = 2 * order; // exact in phi to frequency 2 order - 1
    const dirs = [], w = [];
    for (let i = 0; i < order; i++) {
      const z = nodes[i], s = Math.sqrt(Math.max(0, 1 - z * z));
      for (let k = 0; k < nPhi; k++) {
        const phi = (2 * Math.PI * (k + 0.5)) / nPhi;
        dirs.push([s * Math.cos(phi), s * Math.sin(phi), z]);
        w.push((weights[i] * 2 * Math.PI) / nPhi);
      }
    }
    quadratures.set(order, { dirs, w, y: dirs.map((d) => basis(d, order)) });
  }
  return quadratures.get(order);
}

/** M(R) (n2 x n2, rows): the coefficients of f turned by R (g(x) = f(R^T x)) are M c.
 *  R is 3x3 as rows. Exact (a quadrature of y_i(x) y_j(R^T x)); block diagonal by band. */
export function rotation(R, order) {
  const n2 = order * order;
  const { dirs, w, y } = quadrature(order);
  const M = Array.from({ length: n2 }, () => new Float64Array(n2));
  dirs.forEach(([x0, x1, x2], k) => {
    // R^T x: column j of R dotted with x
    const turned = basis([R[0][0] * x0 + R[1][0] * x1 + R[2][0] * x2, R[0][1] * x0 + R[1][1] * x1 + R[2][1] * x2,
      R[0][2] * x0 + R[1][2] * x1 + R[2][2] * x2], order);
    for (let l = 0; l < order; l++) {
      for (let i = l * l; i < (l + 1) * (l + 1); i++) {
        const wy = w[k] * y[k][i];
        for (let j = l * l; j < (l + 1) * (l + 1); j++) M[i][j] += wy * turned[j];
      }
    }
  });
  return M;
}

/** M c for coefficient rows c (n2 rows of [r, g, b]). */
export function apply(M, rows) {
  return M.map((row) => {
    const out = [0, 0, 0];
    row.forEach((m, j) => { if (m !== 0) for (let c = 0; c < 3; c++) out[c] += m * rows[j][c]; });
    return out;
  });
}

// ---------------------------------------------------------------- 3x3 rotations (rows)

export const transpose = (A) => [0, 1, 2].map((i) => [0, 1, 2].map((j) => A[j][i]));
export const multiply = (A, B) => [0, 1, 2].map((i) => [0, 1, 2].map((j) => A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j]));
export const times = (A, v) => [0, 1, 2].map((i) => A[i][0] * v[0] + A[i][1] * v[1] + A[i][2] * v[2]);

/** Blender's Euler XYZ: R = Rz(c) Ry(b) Rx(a). */
export function eulerXYZ([a, b, c]) {
  const rx = [[1, 0, 0], [0, Math.cos(a), -Math.sin(a)], [0, Math.sin(a), Math.cos(a)]];
  const ry = [[Math.cos(b), 0, Math.sin(b)], [0, 1, 0], [-Math.sin(b), 0, Math.cos(b)]];
  const rz = [[Math.cos(c), -Math.sin(c), 0], [Math.sin(c), Math.cos(c), 0], [0, 0, 1]];
  return multiply(rz, multiply(ry, rx));
}

// glTF (x, y, z) is Blender (x, -z, y); Blender (x, y, z) is glTF (x, z, -y).
export const gltfToBlender = ([x, y, z]) => [x, -z, y];
export const blenderToGltf = ([x, y, z]) => [x, z, -y];

export const det3 = (G) => G[0][0] * (G[1][1] * G[2][2] - G[1][2] * G[2][1])
  - G[0][1] * (G[1][0] * G[2][2] - G[1][2] * G[2][0]) + G[0][2] * (G[1][0] * G[2][1] - G[1][1] * G[2][0]);

/** The orthogonal factor of a 3x3 matrix's polar decomposition (Newton's iteration
 *  Q <- (Q + Q^-T) / 2, from Q scaled to unit size): right under shear, where normalising
 *  the columns is not. */
export function polarFactor(M) {
  let Q = M.map((r) => r.slice());
  for (let k = 0; k < 60; k++) {
    const d = det3(Q);
    // Q^-T = cofactor(Q) / det
    const cof = [0, 1, 2].map((i) => [0, 1, 2].map((j) => {
      const r = [0, 1, 2].filter((x) => x !== i), c = [0, 1, 2].filter((x) => x !== j);
      return ((i + j) % 2 ? -1 : 1) * (Q[r[0]][c[0]] * Q[r[1]][c[1]] - Q[r[0]][c[1]] * Q[r[1]][c[0]]);
    }));
    // Scaled Newton (Higham): converges in a handful of steps even for very unequal scales.
    const gamma = Math.cbrt(Math.abs(1 / d));
    const next = Q.map((r, i) => r.map((x, j) => 0.5 * (gamma * x + cof[i][j] / (gamma * d))));
    const change = Math.max(...next.flatMap((r, i) => r.map((x, j) => Math.abs(x - Q[i][j]))));
    Q = next;
    if (change < 1e-15) break;
  }
  return Q;
}
