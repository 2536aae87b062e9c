"""Where a bake stores its light, per mesh of a group: at the mesh's vertices or at the
texels of its lightmap UV map. Several meshes bake as one group whatever
their targets (a character per vertex, its floor per texel), so they shadow and light
each other; pure numpy, no Blender.

``group(parts, ...)`` lays the parts out as one ``bake.Group``: with texels among them,
a group of receivers sampling one surface (``bake.Surface``): a vertex part's receivers
are its vertices, a texel part's its covered texels' samples, and a bounce that hits a
part's triangle reads that part's receivers (the triangle's corners by barycentrics, or
the texel at the hit's lightmap UV). All in world space.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import numpy.typing as npt

from . import bake, bounce, refine, sampling, sh, texels

__all__ = ["VertexPart", "TexelPart", "Layout", "group", "texel_points"]



@dataclasses.dataclass(frozen=True)
class VertexPart:
    """A mesh baked at its vertices: world ``positions`` (P, 3), unit ``normals`` (P, 3),
    ``triangles`` (F, 3) indexing them, ``albedo`` (P, 3), ``valid`` (P,) (None: all),
    ``rows`` the vertices whose transfer is written (None: all)."""

    positions: npt.ArrayLike
    normals: npt.ArrayLike
    triangles: npt.ArrayLike
    albedo: npt.ArrayLike
    valid: npt.ArrayLike | None = None
    rows: npt.ArrayLike | None = None
    seed_key: int | None = None  # prt.sampling.object_key of its object (None: seeded by its place in the group)


@dataclasses.dataclass(frozen=True)
class TexelPart:
    """A mesh baked at the texels of its lightmap: world ``positions`` (P, 3),
    ``triangles`` (F, 3), per corner the lightmap ``uv`` (F, 3, 2), the shading normal
    (F, 3, 3, world) and the albedo (F, 3, 3, or a number; or (S, 3) at ``samples``,
    ``prt.texels.sample`` of ``uv`` made beforehand); ``resolution`` texels a side."""

    positions: npt.ArrayLike
    triangles: npt.ArrayLike
    uv: npt.ArrayLike
    corner_normals: npt.ArrayLike
    corner_albedo: npt.ArrayLike
    resolution: int
    samples: texels.TexelSamples | None = None
    seed_key: int | None = None  # prt.sampling.object_key of its object (None: seeded by its place in the group)


@dataclasses.dataclass
class Layout:
    """The group and where each part is in it: ``picks[i]`` the rows of the bake's result
    (``Result.transfer``) that part i writes (its written vertices, or its covered
    texels in ``samples[i].texels`` order); ``rows[i]`` its receivers' rows in the group;
    ``samples[i]`` its texel samples (None for a vertex part)."""

    group: bake.Group
    picks: list[np.ndarray]
    rows: list[np.ndarray]
    samples: list[texels.TexelSamples | None]


class _VertexGather:
    """``bounce.Gather`` of a vertex part: the hit triangle's corners by barycentrics."""

    width = 3  # receivers one hit reads

    def __init__(self, triangles: np.ndarray) -> None:
        self.triangles = triangles

    def __call__(self, faces: np.ndarray, bary: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.triangles[faces], bary


class _PartsGather:
    """``bounce.Gather`` of several parts: each hit is handed to the gather of the part
    whose triangle it hit (faces numbered part after part), its columns moved to that
    part's receiver rows; a part that reads fewer receivers than the widest is padded
    with zero weights (repeats of its first column, merged away with the entries)."""

    def __init__(self, first_faces: np.ndarray, first_rows: np.ndarray, gathers: list) -> None:
        self.first_faces = first_faces  # (parts + 1,): the first face of each part, then the count
        self.first_rows = first_rows
        self.gathers = gathers
        self.width = max(g.width for g in gathers)

    def __call__(self, faces: np.ndarray, bary: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        part = np.searchsorted(self.first_faces, faces, side="right") - 1
        cols = np.empty((len(faces), self.width), np.int64)
        weights = np.zeros((len(faces), self.width), np.float32)
        for i in np.unique(part):
            at = np.flatnonzero(part == i)
            c, w = self.gathers[i](faces[at] - self.first_faces[i], bary[at])
            c = np.asarray(c) + self.first_rows[i]
            cols[at] = c[:, :1]
            cols[at, :c.shape[1]], weights[at, :c.shape[1]] = c, w
        return cols, weights


@dataclasses.dataclass(frozen=True)
class _Receivers:
    """One part's receivers, in its own rows: world positions, normals, albedo (R, 3),
    valid, ray seeds; its ``gather``; the rows it writes; its texel samples (or None)."""

    positions: np.ndarray
    normals: np.ndarray
    albedo: np.ndarray
    valid: np.ndarray
    seeds: np.ndarray
    gather: bounce.Gather
    written: np.ndarray
    samples: texels.TexelSamples | None
    refine: refine.TexelRefine | None = None

    @property
    def seed_span(self) -> int:
        return len(self.positions) if self.samples is None else self.samples.resolution ** 2


def _receivers(part: VertexPart | TexelPart) -> _Receivers:
    p = np.asarray(part.positions, dtype=np.float64).reshape(-1, 3)
    t = np.asarray(part.triangles, dtype=np.int64).reshape(-1, 3)
    if isinstance(part, VertexPart):
        count = len(p)
        albedo = np.broadcast_to(np.asarray(part.albedo, dtype=np.float64), (count, 3))
        valid = np.ones(count, bool) if part.valid is None else np.asarray(part.valid, dtype=bool)
        rows = np.arange(count) if part.rows is None else np.asarray(part.rows, dtype=np.int64)
        return _Receivers(p, np.asarray(part.normals, dtype=np.float64), albedo, valid, np.arange(count),
                          _VertexGather(t), rows, None)
    samples = part.samples if part.samples is not None else texels.sample(part.uv, part.resolution)
    count = len(samples.texels)
    given = np.asarray(part.corner_albedo, dtype=np.float64)
    if given.ndim == 3:
        albedo = samples.interpolate(given)
    elif given.ndim == 2 and part.samples is not None:
        albedo = given.reshape(count, 3)
    else:
        albedo = np.full((count, 3), float(given))
    points, normals, valid = texel_points(samples, p, t, part.corner_normals)
    return _Receivers(points, normals, albedo, valid, samples.texels, texels.TexelGather(part.uv, samples),
                      np.arange(count), samples,
                      refine.TexelRefine(samples.texels, samples.resolution, points, normals, valid))


def texel_points(samples: texels.TexelSamples, positions: npt.ArrayLike, triangles: npt.ArrayLike,
                 corner_normals: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A texel part's receivers: the samples' points (S, 3) on the triangles of
    ``positions``, their unit shading normals (S, 3; zero where the corners' normals
    cancel) and which have one (S,). The bake and the shadows rebuilt for a relight
    both make them here, so their rays start from the same bits."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    length, normals = sh.lengths_and_units(samples.interpolate(corner_normals))
    valid = length > 1e-6
    return _on_smooth_surface(samples, p[t], corner_normals), np.where(valid[:, None], normals, 0.0), valid


def _on_smooth_surface(samples: texels.TexelSamples, corners: np.ndarray, corner_normals: npt.ArrayLike) -> np.ndarray:
    """The samples' points lifted from their flat triangles onto the smooth surface the
    corner normals describe (Hanika 2021, "Hacking the shadow terminator", as Cycles
    offsets its shadow rays): each corner's tangent plane pulls the point up to it where
    the point lies below, blended by the barycentrics. A flat face (its corners' normals
    its own) and a concave one stay where they are. Without it a texel of a low-poly
    sphere near the terminator shadows itself: its smooth normal faces the light, its
    flat triangle does not."""
    point = samples.interpolate(corners)
    v = corners[samples.triangles]  # (S, 3, 3)
    _, n = sh.lengths_and_units(np.asarray(corner_normals, dtype=np.float64)[samples.triangles].reshape(-1, 3))
    n = n.reshape(v.shape)
    below = np.minimum(np.einsum("skd,skd->sk", point[:, None, :] - v, n), 0.0)
    return point - np.einsum("sk,sk,skd->sd", samples.barycentric, below, n)


def _shaded_on(laid: list, triangles: list, first_faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(offsets, faces) of the surface triangles each receiver is shaded on, in the
    group's rows: a texel's own triangle, a vertex's triangles around it."""
    counts, faces = [], []
    for i, r in enumerate(laid):
        if r.samples is not None:
            counts.append(np.ones(len(r.positions), dtype=np.int64))
            faces.append(np.asarray(r.samples.triangles, dtype=np.int64) + first_faces[i])
            continue
        t = triangles[i]
        corner = t.ravel()
        order = np.argsort(corner, kind="stable")
        counts.append(np.bincount(corner, minlength=len(r.positions)).astype(np.int64))
        faces.append(np.repeat(np.arange(len(t)), 3)[order] + first_faces[i])
    every = np.concatenate(counts)
    return np.concatenate([[0], np.cumsum(every)]), np.concatenate(faces)


def group(parts: list, occluder_positions: npt.ArrayLike | None = None,
          occluder_triangles: npt.ArrayLike | None = None, whole: bool = True, sparse: bool = True) -> Layout:
    """One ``bake.Group`` of ``parts`` (``VertexPart`` and ``TexelPart``, at least one a
    texel part) and scene occluders. ``whole``: every receiver is baked (bounces read
    them all); else only what is written (a vertex part's ``rows``, every texel).
    ``sparse``: texels whose neighbours agree are interpolated, not traced
    (``prt.refine``); else every texel is traced.
    Ray directions are seeded per part by vertex or flat texel index: under the part's
    ``seed_key`` (``prt.sampling.receiver_ids``: its rays are its own, whatever else is
    in the group), or, without one, offset by the parts before, so a part's rays do not
    repeat another's."""
    if not any(isinstance(p, TexelPart) for p in parts):
        raise ValueError("targets.group lays out groups with texels; a group of vertices alone is a bake.Group")
    laid = [_receivers(p) for p in parts]
    counts = np.array([len(r.positions) for r in laid])
    first_rows = np.concatenate([[0], np.cumsum(counts)])
    surface_p = [np.asarray(p.positions, dtype=np.float64).reshape(-1, 3) for p in parts]
    surface_t = [np.asarray(p.triangles, dtype=np.int64).reshape(-1, 3) for p in parts]
    first_vertex = np.concatenate([[0], np.cumsum([len(p) for p in surface_p])])
    first_faces = np.concatenate([[0], np.cumsum([len(t) for t in surface_t])])
    seed_spans = [r.seed_span for r in laid]
    seed_offsets = np.concatenate([[0], np.cumsum(seed_spans)])
    rows = [r.written + first_rows[i] for i, r in enumerate(laid)]
    active = None if whole else np.concatenate(rows)
    surface = bake.Surface(np.concatenate(surface_p),
                           np.concatenate([t + first_vertex[i] for i, t in enumerate(surface_t)]),
                           _PartsGather(first_faces, first_rows, [r.gather for r in laid]),
                           refine.PartsRefine(first_rows, [r.refine for r in laid]) if sparse else None,
                           _shaded_on(laid, surface_t, first_faces))
    g = bake.Group(np.concatenate([r.positions for r in laid]), np.concatenate([r.normals for r in laid]),
                   np.zeros((0, 3), np.int64), np.concatenate([r.albedo for r in laid]),
                   valid=np.concatenate([r.valid for r in laid]),
                   vertex_ids=np.concatenate([r.seeds + seed_offsets[i] if p.seed_key is None else
                                              sampling.receiver_ids(p.seed_key, r.seeds)
                                              for i, (p, r) in enumerate(zip(parts, laid, strict=True))]),
                   occluder_positions=occluder_positions, occluder_triangles=occluder_triangles, active=active,
                   surface=surface)
    if whole:
        picks = rows
    else:
        written = np.concatenate([[0], np.cumsum([len(r) for r in rows])])
        picks = [np.arange(a, b) for a, b in zip(written[:-1], written[1:], strict=True)]
    return Layout(g, picks, rows, [r.samples for r in laid])
