// A mesh baked at every shape key (extras.prt.shapes, PRT Bake's prt/shapes.py): the
// transfer of the shape shown, blended from the baked shapes by the morph targets'
// weights. Each baked transfer T_j is taken into its vertices' local frames F_j once
// (tangent from the edge to a fixed neighbour, bitangent, normal: columns, the node's
// frame in Blender's axes); on a change of weights the blend of those is turned into
// the frames of the blended normals and edges:
//     T = M(F) sum_j c_j M(F_j^T) T_j
// with M the SH rotation, per vertex, as Rz(a) Ry(b) Rz(c) = Z(a) X Z(b) X^T Z(c)
// (Ry(b) = A Rz(b) A^T, A = Rx(-90 deg)): z turns by the (cos, sin) recurrence, the two
// fixed 90-degree turns one sparse matrix per order (prt.sh.rotate_zyz_major's way).
// One baked shape exactly (c_j = 1) is its own transfer, not turned.
import { rotation } from "./sh.js";

const SIN_FLOOR = 1e-9; // below it the ZYZ split is degenerate: alpha 0, gamma the whole turn
const WEAK_SHOWN = 1e-3; // a tangent shorter than this times its edge is no tangent (the live path's float32 frames)
const WEAK_BAKED = 1e-6; // the baked shapes' frames (float64, prt.shapes.local_frames)

export const DIAGONALS = ["falling", "rising"]; // how two keys baked together split each cell of their grid

/** Coefficients of the baked shapes (j = 0 the basis) for the keys' ``values`` (by key
 *  index; missing: 0): prt.shapes.key_coefficients. ``samples`` of shapes 1..S: [key,
 *  value], one key alone, or [[key a, value a], [key b, value b]], two keys baked together
 *  at values each was baked at alone (every pair of their values alone, 0 aside);
 *  ``diagonals`` {"a,b": "falling" | "rising"} (a < b) how each such pair's grid cells are
 *  split. Each key's part is linear between its two samples alone around its value; two
 *  keys baked together are instead linear over the triangle of their grid holding their
 *  values. */
export function keyCoefficients(values, samples, diagonals = {}) {
  const { singles, pairs } = splitSamples(samples);
  const c = new Float64Array(samples.length + 1);
  c[0] = 1;
  const segments = new Map(); // key -> [lower shape, upper shape, t]
  values.forEach((v, k) => {
    if (!v) return;
    const seg = segment(v, [[0, 0], ...(singles.get(k) || [])].sort((a, b) => a[0] - b[0] || a[1] - b[1]), k);
    segments.set(k, seg);
    c[seg[0]] += 1 - seg[2];
    c[seg[1]] += seg[2];
    c[0] -= 1;
  });
  for (const { a, b, grid } of pairs.values()) {
    if (!segments.has(a) || !segments.has(b)) continue;
    const diagonal = diagonals[`${a},${b}`];
    if (!DIAGONALS.includes(diagonal)) {
      throw new Error(`keys ${a} and ${b} were baked together: say how their cells are split, one of `
        + `${DIAGONALS.join(", ")}, got ${diagonal}`);
    }
    addJoint(c, segments.get(a), segments.get(b), corners(grid, singles, a, b), diagonal);
  }
  return c;
}

/** {singles: key -> [[value, shape]], pairs: "a,b" -> {a, b, grid: "va,vb" -> shape}} of
 *  keyCoefficients' samples, a < b (prt.shapes._split_samples). */
function splitSamples(samples) {
  const singles = new Map(), pairs = new Map();
  samples.forEach((sample, i) => {
    const j = i + 1;
    if (Array.isArray(sample[0])) {
      const [[a, va], [b, vb]] = [...sample].sort((x, y) => x[0] - y[0]);
      if (a === b) throw new Error(`shape ${j} pairs key ${a} with itself`);
      if (!pairs.has(`${a},${b}`)) pairs.set(`${a},${b}`, { a, b, grid: new Map() });
      pairs.get(`${a},${b}`).grid.set(`${va},${vb}`, j); // String(x) round-trips: keys match as the values do
    } else {
      const [key, value] = sample;
      if (!singles.has(key)) singles.set(key, []);
      singles.get(key).push([value, j]);
    }
  });
  return { singles, pairs };
}

/** [lower shape, upper shape, t] of the two samples ``own`` ([value, shape], ascending,
 *  the basis first) around ``v``, t its place between them (the end segments carried
 *  on: t outside [0, 1]) (prt.shapes._segment). */
function segment(v, own, key) {
  if (own.length < 2) throw new Error(`key ${key} has a value but no baked shape`);
  let i = own.length - 2;
  while (i > 0 && own[i][0] > v) i--; // the segment [s_i, s_(i+1)) holding v, the end ones carried on
  const [lo, jLo] = own[i], [hi, jHi] = own[i + 1];
  return [jLo, jHi, (v - lo) / (hi - lo)];
}

/** The shape of keys a and b at (shape of a alone, shape of b alone): the basis, one
 *  alone, or both together from ``grid`` (prt.shapes._corners). */
function corners(grid, singles, a, b) {
  const valueOf = (key) => new Map((singles.get(key) || []).map(([s, j]) => [j, s]));
  const valueA = valueOf(a), valueB = valueOf(b);
  return (ja, jb) => {
    if (ja === 0 || jb === 0) return ja + jb;
    const both = grid.get(`${valueA.get(ja)},${valueB.get(jb)}`);
    if (both === undefined) {
      throw new Error(`keys ${a} and ${b} were baked together, but not at ${valueA.get(ja)} and ${valueB.get(jb)}`);
    }
    return both;
  };
}

/** Two keys' parts in ``c`` (each its segment's blend, less the basis) replaced by the
 *  blend over the triangle of their grid cell holding (u, v): "falling" splits the cell
 *  from (a's upper, b's lower) to (a's lower, b's upper), "rising" from the lower corner
 *  to the upper one (prt.shapes._add_joint). */
function addJoint(c, [a0, a1, u], [b0, b1, v], shape, diagonal) {
  let triangle;
  if (diagonal === "falling") {
    triangle = u + v <= 1 ? [[a0, b0, 1 - u - v], [a1, b0, u], [a0, b1, v]]
      : [[a1, b1, u + v - 1], [a1, b0, 1 - v], [a0, b1, 1 - u]];
  } else {
    triangle = u >= v ? [[a0, b0, 1 - u], [a1, b0, u - v], [a1, b1, v]] : [[a0, b0, 1 - v], [a0, b1, v - u], [a1, b1, u]];
  }
  for (const [ja, jb, w] of triangle) c[shape(ja, jb)] += w;
  for (const [j, w] of [[a0, 1 - u], [a1, u], [b0, 1 - v], [b1, v], [0, -1]]) c[j] -= w;
}

/** Sparse rows of M(Rx(-90 deg)) (or its transpose): {start, cols, weights}. */
function x90Terms(order, transpose) {
  const M = rotation([[1, 0, 0], [0, 0, 1], [0, -1, 0]], order);
  const n2 = order * order, start = new Int32Array(n2 + 1), cols = [], weights = [];
  for (let i = 0; i < n2; i++) {
    for (let j = 0; j < n2; j++) {
      const w = transpose ? M[j][i] : M[i][j];
      if (Math.abs(w) > 1e-12) { cols.push(j); weights.push(w); }
    }
    start[i + 1] = cols.length;
  }
  return { start, cols: Int32Array.from(cols), weights: Float64Array.from(weights) };
}

/** The ZYZ (cos, sin) pairs of R = Rz(a) Ry(b) Rz(c) from the entries that decide them,
 *  into ``out`` at ``o``: [ca, sa, cb, sb, cg, sg] (prt.shapes._pairs). */
function zyz(r02, r12, r22, r20, r21, r10, r11, out, o) {
  const sinB = Math.sqrt(r02 * r02 + r12 * r12);
  let ca = 1, sa = 0, cg = r11, sg = r10;
  if (sinB > SIN_FLOOR) { ca = r02 / sinB; sa = r12 / sinB; cg = -r20 / sinB; sg = r21 / sinB; }
  const cb = Math.min(Math.max(r22, -1), 1);
  const ha = Math.sqrt(ca * ca + sa * sa), hb = Math.sqrt(cb * cb + sinB * sinB), hg = Math.sqrt(cg * cg + sg * sg);
  out[o] = ca / ha; out[o + 1] = sa / ha; out[o + 2] = cb / hb; out[o + 3] = sinB / hb; out[o + 4] = cg / hg;
  out[o + 5] = sg / hg;
}

/** A vertex's frame (prt.shapes._columns) from its edge e and normal n (3 each, at
 *  ``at``), as the ZYZ pairs of F (``transpose`` false) or of F^T, into ``out`` at ``o``. */
export function framePairs(e, n, at, weak, transpose, out, o = 0) {
  let nx = n[at], ny = n[at + 1], nz = n[at + 2];
  const length = Math.sqrt(nx * nx + ny * ny + nz * nz);
  if (!(length > 0.5)) { out.set([1, 0, 1, 0, 1, 0], o); return; } // no normal: the identity
  nx /= length; ny /= length; nz /= length;
  const ex = e[at], ey = e[at + 1], ez = e[at + 2];
  const d = ex * nx + ey * ny + ez * nz;
  let tx = ex - d * nx, ty = ey - d * ny, tz = ez - d * nz;
  let tl = Math.sqrt(tx * tx + ty * ty + tz * tz);
  if (tl <= weak * Math.sqrt(ex * ex + ey * ey + ez * ez)) { // no edge, or one along the normal: a fixed axis
    const ax = Math.abs(nx) < 0.9 ? 1 : 0, ay = 1 - ax, da = ax * nx + ay * ny;
    tx = ax - da * nx; ty = ay - da * ny; tz = -da * nz;
    tl = Math.sqrt(tx * tx + ty * ty + tz * tz);
  }
  tx /= tl; ty /= tl; tz /= tl;
  const bx = ny * tz - nz * ty, by = nz * tx - nx * tz, bz = nx * ty - ny * tx;
  // F = [t b n] (columns): F[i][0] = t_i, F[i][1] = b_i, F[i][2] = n_i; F^T swaps the indices.
  if (transpose) zyz(tz, bz, nz, nx, ny, bx, by, out, o);
  else zyz(nx, ny, nz, tz, bz, ty, by, out, o);
}

/** The per-vertex SH turn of one order and channel count, on a vertex's coefficients
 *  laid out [j * C + c] (Float64Array n2 * C), by ZYZ pairs [ca, sa, cb, sb, cg, sg]. The
 *  plain loops, which the tests hold to the harmonics; ``kernel`` is the same arithmetic
 *  unrolled for the hot path. */
export class Turn {
  constructor(order, channels) {
    this.order = order;
    this.C = channels;
    this.x = x90Terms(order, false);
    this.xt = x90Terms(order, true);
    this.a = new Float64Array(order * order * channels);
    this.b = new Float64Array(order * order * channels);
    this.kernel = unrolled(order, channels, this.x, this.xt);
  }

  /** In place: each (m, -m) pair of every band turned by m times the angle (cos1, sin1). */
  z(v, cos1, sin1) {
    const { order, C } = this;
    let c = 1, s = 0;
    for (let m = 1; m < order; m++) {
      const c2 = c * cos1 - s * sin1;
      s = s * cos1 + c * sin1;
      c = c2;
      for (let l = m; l < order; l++) {
        const p = (l * (l + 1) + m) * C, q = (l * (l + 1) - m) * C;
        for (let k = 0; k < C; k++) {
          const P = v[p + k], Q = v[q + k];
          v[p + k] = P * c - Q * s;
          v[q + k] = Q * c + P * s;
        }
      }
    }
  }

  /** out = M v for the sparse rows ``terms``. */
  product(terms, v, out) {
    const { start, cols, weights } = terms, C = this.C, n2 = start.length - 1;
    for (let i = 0; i < n2; i++) {
      for (let k = 0; k < C; k++) {
        let sum = 0;
        for (let t = start[i]; t < start[i + 1]; t++) sum += weights[t] * v[cols[t] * C + k];
        out[i * C + k] = sum;
      }
    }
  }

  /** ``this.a`` (the vertex's coefficients) turned by the pairs; the result is in ``this.a``. */
  apply(p) {
    this.z(this.a, p[4], p[5]);
    this.product(this.xt, this.a, this.b);
    this.z(this.b, p[2], p[3]);
    this.product(this.x, this.b, this.a);
    this.z(this.a, p[0], p[1]);
  }
}

/** A function (count, layers, weights, used, pairs, out) that, for every vertex v, sums
 *  weights[u] * layers[u] over the first ``used`` layers (Float32Arrays, n2 * C a vertex)
 *  and writes it turned by the vertex's pairs (pairs[6 v ..]) into ``out``: Turn.apply's
 *  arithmetic, unrolled into straight-line code over local variables for this order and
 *  channel count, band by band and channel by channel (the turns never mix bands, and a
 *  band's 2l + 1 values stay in registers): several times the loops' speed. */
function unrolled(order, C, x, xt) {
  const W = order * order * C, lines = ["for (let n = 0; n < count; n++) {", `const o = n * ${W}, p = 6 * n;`];
  for (const [name, at] of [["a", 0], ["b", 2], ["g", 4]]) { // cos, sin of m times each angle, by the recurrence
    lines.push(`const c${name}1 = P[p + ${at}], s${name}1 = P[p + ${at + 1}];`);
    for (let m = 2; m < order; m++) {
      lines.push(`const c${name}${m} = c${name}${m - 1} * c${name}1 - s${name}${m - 1} * s${name}1, `
        + `s${name}${m} = s${name}${m - 1} * c${name}1 + c${name}${m - 1} * s${name}1;`);
    }
  }
  for (let l = 0; l < order; l++) {
    const base = l * (l + 1), v = (m) => `v${m + l}`, ms = Array.from({ length: 2 * l + 1 }, (_, i) => i - l);
    const z = (name) => {
      for (let m = 1; m <= l; m++) {
        lines.push(`t = ${v(m)}; ${v(m)} = t * c${name}${m} - ${v(-m)} * s${name}${m}; `
          + `${v(-m)} = ${v(-m)} * c${name}${m} + t * s${name}${m};`);
      }
    };
    const product = ({ start, cols, weights }) => {
      lines.push("{");
      for (const m of ms) {
        const terms = [];
        for (let t = start[base + m]; t < start[base + m + 1]; t++) terms.push(`${weights[t]} * ${v(cols[t] - base)}`);
        lines.push(`const y${m + l} = ${terms.join(" + ") || "0"};`);
      }
      lines.push(ms.map((m) => `${v(m)} = y${m + l};`).join(" "), "}");
    };
    for (let k = 0; k < C; k++) {
      const at = (m) => `o + ${(base + m) * C + k}`;
      lines.push(`{ let t = 0, ${ms.map((m) => `${v(m)} = 0`).join(", ")};`);
      lines.push("for (let u = 0; u < used; u++) { const L = layers[u], w = weights[u];");
      lines.push(ms.map((m) => `${v(m)} += w * L[${at(m)}];`).join(" "), "}");
      z("g");
      product(xt);
      z("b");
      product(x);
      z("a");
      lines.push(ms.map((m) => `out[${at(m)}] = ${v(m)};`).join(" "), "}");
    }
  }
  lines.push("}");
  return new Function("count", "layers", "weights", "used", "P", "out", lines.join("\n")); // eslint-disable-line no-new-func
}

/** Every baked shape of one primitive and the blend of the shape shown. ``shapes`` per
 *  baked shape j: {transfer, bounce (or null), normals, edges}: Float32Arrays, the
 *  transfer packed [v][j][c] as format.packTransfer makes it (n2 * C a vertex, + 4). */
export class ShapeBlend {
  constructor(record, shapes, samples, count, diagonals = {}) {
    this.samples = samples; // of shapes 1..S: [key, value] or [[key a, value a], [key b, value b]] (keyCoefficients)
    this.diagonals = diagonals; // {"a,b": "falling" | "rising"} of the keys baked together
    this.count = count;
    this.width = record.n2 * record.channels;
    this.turn = new Turn(record.order, record.channels);
    this.normals = shapes.map((s) => s.normals);
    this.edges = shapes.map((s) => s.edges);
    this.raw = shapes.map((s) => s.transfer);
    this.rawBounce = shapes.every((s) => s.bounce) ? shapes.map((s) => s.bounce) : null;
    this.pairs = new Float64Array(6 * count); // each vertex's turn, [ca, sa, cb, sb, cg, sg]
    const local = (raw, j) => { // M(F_j^T) T_j per vertex, float32
      for (let v = 0; v < count; v++) framePairs(this.edges[j], this.normals[j], 3 * v, WEAK_BAKED, true, this.pairs, 6 * v);
      const out = new Float32Array(count * this.width);
      this.turn.kernel(count, [raw], [1], 1, this.pairs, out);
      return out;
    };
    this.local = this.raw.map(local);
    this.localBounce = this.rawBounce ? this.rawBounce.map(local) : null;
    this.normal = new Float64Array(3);
    this.edge = new Float64Array(3);
    this.coefficients = null;
  }

  /** The coefficients for the keys' values, by key index (prt.shapes.key_coefficients). */
  coefficientsFor(values) {
    return keyCoefficients(values, this.samples, this.diagonals);
  }

  /** The shape for coefficients ``c`` into ``transfer`` (and ``bounce``, when both are
   *  given): Float32Arrays laid out as the raw ones. False when ``c`` is the last one. */
  blendInto(c, transfer, bounce = null) {
    if (this.coefficients && this.coefficients.every((x, j) => x === c[j])) return false;
    this.coefficients = Float64Array.from(c);
    const used = [], W = this.width, count = this.count;
    c.forEach((x, j) => { if (x !== 0) used.push(j); });
    const withBounce = Boolean(bounce && this.localBounce);
    if (used.length === 1 && c[used[0]] === 1) { // one baked shape exactly: its own transfer
      transfer.set(this.raw[used[0]].subarray(0, count * W));
      if (withBounce) bounce.set(this.rawBounce[used[0]].subarray(0, count * W));
      return true;
    }
    const { normal: n, edge: e, pairs } = this, weights = used.map((j) => c[j]);
    const normals = used.map((j) => this.normals[j]), edges = used.map((j) => this.edges[j]);
    for (let v = 0, i = 0; v < count; v++, i += 3) { // the shown frames, from the blended normals and edges
      n[0] = n[1] = n[2] = e[0] = e[1] = e[2] = 0;
      for (let u = 0; u < used.length; u++) {
        const N = normals[u], E = edges[u], w = weights[u];
        n[0] += w * N[i]; n[1] += w * N[i + 1]; n[2] += w * N[i + 2];
        e[0] += w * E[i]; e[1] += w * E[i + 1]; e[2] += w * E[i + 2];
      }
      const length = Math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
      if (length > 0) { n[0] /= length; n[1] /= length; n[2] /= length; }
      framePairs(e, n, 0, WEAK_SHOWN, false, pairs, 6 * v);
    }
    this.turn.kernel(count, used.map((j) => this.local[j]), weights, used.length, pairs, transfer);
    if (withBounce) this.turn.kernel(count, used.map((j) => this.localBounce[j]), weights, used.length, pairs, bounce);
    return true;
  }
}
