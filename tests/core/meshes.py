"""Small test meshes for the bake tests, built here (no ``prt`` code), plus the closed-form
answers that go with them.

Every builder returns (positions (V, 3), normals (V, 3) unit, triangles (F, 3) int64)
with triangles wound right-handed towards the side that should be the front: the
front face is where (v1 - v0) x (v2 - v0) points (``orient`` flips any triangle whose
geometric normal disagrees with the wanted side, so the winding is right by construction
and ``front_normals`` lets a test confirm it).

Closed forms:

* ``polygon_form_factor``: Lambert's contour formula, the cosine-weighted solid angle / pi
  of a planar polygon seen from a point: F = (1 / 2 pi) sum_i gamma_i (n . u_i), gamma_i
  the angle the edge i subtends, u_i the unit normal of the plane through the point and
  the edge. Exact for any polygon wholly above the point's tangent plane.
* A point on the inside of a sphere of radius R sees any region of that sphere's inner
  surface with form factor area / (4 pi R^2) (the sphere's "equal view" property); so a
  spherical cap of polar half-angle c seen from a point on it: (1 - cos c) / 2, and the
  open hemisphere bowl: 1/2.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull


def geometric_normals(positions, triangles):
    p = positions[triangles]
    return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])


def orient(positions, triangles, wanted):
    """Flip the triangles whose right-handed normal points away from ``wanted`` (F, 3)."""
    t = np.array(triangles, dtype=np.int64).reshape(-1, 3)
    flip = np.einsum("ij,ij->i", geometric_normals(positions, t), wanted) < 0.0
    t[flip] = t[flip][:, [0, 2, 1]]
    return t


def front_normals(positions, triangles):
    n = geometric_normals(positions, triangles)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ---------------------------------------------------------------------------- the pit

def pit(radius, height, segments=64, wall_rows=4):
    """An open cylindrical pit: a floor disc (fan around the centre vertex 0, front +Z) and
    walls of the given radius and height, front faces looking inward. Vertex 0 is the
    centre of the floor, normal +Z. The rim is a regular ``segments``-gon of vertex
    radius ``radius`` (``pit_rim``)."""
    ang = 2.0 * math.pi * np.arange(segments) / segments
    ring = np.stack([np.cos(ang), np.sin(ang), np.zeros(segments)], axis=1) * radius
    rows = [ring + [0.0, 0.0, height * k / wall_rows] for k in range(wall_rows + 1)]
    positions = np.vstack([[[0.0, 0.0, 0.0]]] + rows)
    inward = -_unit(np.stack([np.cos(ang), np.sin(ang), np.zeros(segments)], axis=1))
    corner = _unit(inward + [0.0, 0.0, 1.0])
    normals = np.vstack([[[0.0, 0.0, 1.0]], corner] + [inward] * wall_rows)
    tris, want = [], []
    first = lambda k: 1 + k * segments  # noqa: E731  (first vertex of ring row k)
    for i in range(segments):
        j = (i + 1) % segments
        tris.append([0, first(0) + i, first(0) + j])
        want.append([0.0, 0.0, 1.0])
    for k in range(wall_rows):
        for i in range(segments):
            j = (i + 1) % segments
            a, b, c, d = first(k) + i, first(k) + j, first(k + 1) + i, first(k + 1) + j
            mid = -(ring[i] + ring[j]) / 2.0
            tris += [[a, b, d], [a, d, c]]
            want += [mid, mid]
    triangles = orient(positions, tris, np.array(want))
    return positions, normals, triangles


def pit_rim(radius, height, segments=64):
    ang = 2.0 * math.pi * np.arange(segments) / segments
    return np.stack([np.cos(ang) * radius, np.sin(ang) * radius, np.full(segments, float(height))], axis=1)


def polygon_form_factor(point, normal, polygon):
    """Lambert's formula: cosine-weighted solid angle / pi of a planar polygon (K, 3)
    seen from ``point`` with unit ``normal``; the polygon must lie wholly above the
    point's tangent plane."""
    a = np.asarray(polygon, dtype=np.float64) - np.asarray(point, dtype=np.float64)
    b = np.roll(a, -1, axis=0)
    cross = np.cross(a, b)
    gamma = np.arctan2(np.linalg.norm(cross, axis=1), np.einsum("ij,ij->i", a, b))
    return abs(float(np.sum(gamma * (_unit(cross) @ np.asarray(normal, dtype=np.float64))))) / (2.0 * math.pi)


def pit_cone_integral(func, radius, height, segments=64, n_phi=24, n_theta=40):
    """(1 / pi) integral, over the directions from the pit's floor centre that leave
    through its rim polygon, of func(w) cos(theta) dw, by Gauss-Legendre quadrature in
    the azimuth over each edge's sector and in theta up to that edge.
    ``func(dirs (N, 3)) -> (N,)``; exact to rounding for smooth (band-limited) func."""
    apothem = radius * math.cos(math.pi / segments)
    xp, wp = np.polynomial.legendre.leggauss(n_phi)
    xt, wt = np.polynomial.legendre.leggauss(n_theta)
    total = 0.0
    for i in range(segments):
        lo, hi = 2.0 * math.pi * i / segments, 2.0 * math.pi * (i + 1) / segments
        mid = (lo + hi) / 2.0
        phi = mid + (hi - lo) / 2.0 * xp
        wphi = (hi - lo) / 2.0 * wp
        tmax = np.arctan(apothem / np.cos(phi - mid) / height)  # (n_phi,)
        theta = tmax[:, None] / 2.0 * (xt[None, :] + 1.0)
        wtheta = tmax[:, None] / 2.0 * wt[None, :]
        pp = np.broadcast_to(phi[:, None], theta.shape)
        dirs = np.stack([np.sin(theta) * np.cos(pp), np.sin(theta) * np.sin(pp), np.cos(theta)], axis=-1)
        weight = wphi[:, None] * wtheta * np.cos(theta) * np.sin(theta)
        total += float(np.sum(weight * func(dirs.reshape(-1, 3)).reshape(theta.shape)))
    return total / math.pi


# -------------------------------------------------------------------------- the bowl

def bowl(cap_angle, rings=8, segments=32, radius=1.0):
    """The inside of a spherical cap of polar half-angle ``cap_angle`` (radians) around the
    south pole of a sphere of ``radius`` centred at the origin: vertex 0 the pole, then
    ``rings`` rings of ``segments``; normals and front faces point to the centre.
    ``cap_angle = pi / 2`` is the open hemisphere bowl, its rim the last ring (at z = 0)."""
    alpha = cap_angle * np.arange(1, rings + 1) / rings
    ang = 2.0 * math.pi * np.arange(segments) / segments
    pts = [[0.0, 0.0, -radius]]
    for a in alpha:
        pts += list(np.stack([np.sin(a) * np.cos(ang), np.sin(a) * np.sin(ang), -np.cos(a) * np.ones(segments)],
                             axis=1) * radius)
    positions = np.array(pts)
    positions[np.abs(positions) < 1e-15] = 0.0
    normals = -positions / radius
    tris = []
    for i in range(segments):
        tris.append([0, 1 + i, 1 + (i + 1) % segments])
    for k in range(rings - 1):
        for i in range(segments):
            j = (i + 1) % segments
            a, b = 1 + k * segments + i, 1 + k * segments + j
            c, d = a + segments, b + segments
            tris += [[a, b, d], [a, d, c]]
    tris = np.array(tris)
    triangles = orient(positions, tris, -positions[tris].mean(axis=1))
    return positions, normals, triangles


def bowl_rim(positions, segments):
    return positions[-segments:]


# ------------------------------------------------------------ convex and other shapes

def fibonacci_sphere(count, radius=1.0):
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    phi = math.pi * (1.0 + math.sqrt(5.0)) * k
    s = np.sqrt(1.0 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1) * radius


def convex_sphere(count=200, radius=1.0):
    """A closed convex polyhedron: the convex hull of points on a sphere, wound outward,
    vertex normals radial."""
    p = fibonacci_sphere(count, radius)
    hull = ConvexHull(p)
    triangles = orient(p, hull.simplices, p[hull.simplices].mean(axis=1))
    return p, _unit(p), triangles


def dented_sphere(count=200, depth=0.5):
    """``convex_sphere`` with one vertex pushed in towards the centre: closed, not convex."""
    p, n, t = convex_sphere(count)
    p = p.copy()
    p[0] *= 1.0 - depth
    return p, n, t


def height_field(size=24, amplitude=0.35, extent=1.0):
    """z = amplitude sin(3x) cos(2y) on [-extent, extent]^2, size x size vertices, front
    faces and normals up: an open surface that shadows itself in its valleys."""
    x = np.linspace(-extent, extent, size)
    xx, yy = np.meshgrid(x, x, indexing="ij")
    zz = amplitude * np.sin(3.0 * xx) * np.cos(2.0 * yy)
    positions = np.stack([xx, yy, zz], axis=-1).reshape(-1, 3)
    dzdx = 3.0 * amplitude * np.cos(3.0 * xx) * np.cos(2.0 * yy)
    dzdy = -2.0 * amplitude * np.sin(3.0 * xx) * np.sin(2.0 * yy)
    normals = _unit(np.stack([-dzdx, -dzdy, np.ones_like(zz)], axis=-1).reshape(-1, 3))
    tris = []
    for i in range(size - 1):
        for j in range(size - 1):
            a, b, c, d = i * size + j, (i + 1) * size + j, i * size + j + 1, (i + 1) * size + j + 1
            tris += [[a, b, d], [a, d, c]]
    triangles = orient(positions, tris, np.tile([0.0, 0.0, 1.0], (len(tris), 1)))
    return positions, normals, triangles


def box(lo, hi):
    """A closed axis-aligned box, wound outward, with (face-averaged) corner normals."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float64)
    positions = lo + corners * (hi - lo)
    quads = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    tris = []
    for a, b, c, d in quads:
        tris += [[a, b, c], [a, c, d]]
    tris = np.array(tris)
    centre = (lo + hi) / 2.0
    triangles = orient(positions, tris, positions[tris].mean(axis=1) - centre)
    return positions, _unit(corners - 0.5), triangles


def _floor(size, extent):
    """A flat square grid of size x size vertices on [-extent, extent]^2 at z = 0 and its
    triangles, front +Z: (positions (size^2, 3), triangles)."""
    x = np.linspace(-extent, extent, size)
    xx, yy = np.meshgrid(x, x, indexing="ij")
    floor = np.stack([xx, yy, np.zeros_like(xx)], axis=-1).reshape(-1, 3)
    tris = []
    for i in range(size - 1):
        for j in range(size - 1):
            a, b, c, d = i * size + j, (i + 1) * size + j, i * size + j + 1, (i + 1) * size + j + 1
            tris += [[a, b, d], [a, d, c]]
    return floor, orient(floor, tris, np.tile([0.0, 0.0, 1.0], (len(tris), 1)))


def floor_with_box(size=20, extent=4.0, box_half=0.3, box_height=0.6):
    """A flat floor (front +Z) of size x size vertices on [-extent, extent]^2 with a small
    closed box standing on its middle: most floor vertices see open sky."""
    floor, floor_t = _floor(size, extent)
    bp, bn, bt = box([-box_half, -box_half, 0.0], [box_half, box_half, box_height])
    positions = np.vstack([floor, bp])
    normals = np.vstack([np.tile([0.0, 0.0, 1.0], (len(floor), 1)), bn])
    return positions, normals, np.vstack([floor_t, bt + len(floor)])


def floor_and_ceiling(size=12, extent=1.0, height=0.5, ceiling_half=0.6, ceiling_faces_down=True):
    """A square floor (front +Z, normals +Z) of size x size vertices on [-extent, extent]^2
    and above it, at ``height``, a 2-triangle square ceiling of half-width
    ``ceiling_half``, its front face (and vertex normals) down towards the floor, or up.
    Returns (positions, normals, triangles, number of floor vertices)."""
    floor, floor_t = _floor(size, extent)
    s = ceiling_half
    ceiling = np.array([[-s, -s, height], [s, -s, height], [s, s, height], [-s, s, height]])
    down = -1.0 if ceiling_faces_down else 1.0
    ceil_t = orient(ceiling, [[0, 1, 2], [0, 2, 3]], np.tile([0.0, 0.0, down], (2, 1))) + len(floor)
    positions = np.vstack([floor, ceiling])
    normals = np.vstack([np.tile([0.0, 0.0, 1.0], (len(floor), 1)), np.tile([0.0, 0.0, down], (4, 1))])
    return positions, normals, np.vstack([floor_t, ceil_t]), len(floor)
