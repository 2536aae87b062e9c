"""Bake the transfer of one rigid group of receivers (pure numpy + embreex).

A ``Group`` is every vertex and triangle that bakes together (the selected meshes, in
world space) plus optional occluder-only triangles. ``Bake(group, settings).steps()`` is
a generator: it yields progress after every chunk of rays, so a caller can show it or
stop early (nothing is produced unless the generator runs to the end); ``run()`` drives
it and returns a ``Result`` whose transfer is in world space.

Effects (``settings.effects``):

* ``UNSHADOWED``: the analytic cosine transfer; no rays.
* ``SHADOWED``: every vertex shoots all its rays; blocked rays darken its transfer.
* ``INTERREFLECTED``: as SHADOWED with closest hits kept, then ``bounces`` bounces.
* ``AUTO`` simulates only what the group calls for and records why: a convex receiver
  group with no occluders needs no rays; otherwise a probe (the first eighth of every
  vertex's stratified rays, at least 16) runs first, and a vertex stops there when none
  of its probe rays is blocked and it is locally convex (no neighbour above its tangent
  plane, so no nearby geometry can hide between the probe's rays); it keeps the cosine
  transfer, exact unless a distant occluder smaller than the probe's spacing (about 1/16
  of the cosine-weighted hemisphere at 256 rays) slips past it. Bounces are added while the
  next one adds at least ``BOUNCE_CUTOFF`` of the light so far, measured under uniform
  light on the same hits (cheap: one number per vertex), up to ``bounces``; albedo that
  is grey everywhere bakes one channel.

Receivers that sample a surface (texels) may trace sparsely (``Surface.refine``,
``prt.refine``): a coarse lattice first, then each finer receiver interpolated from its
neighbours where they and its own probe agree, else traced; the turn to world space and
the bounces then run on the traced receivers alone and are spread to all at the end.

Determinism: a vertex's rays depend only on (seed, vertex id, normal); its shadowed
transfer only on its rays (see ``visibility``); bounces sum each row in a fixed order.
So threads and chunk sizes never change a byte, and ``active`` (a vertex range) baked
alone gives exactly those rows of the whole bake, for shadows without bounces.
"""

from __future__ import annotations

import collections
import concurrent.futures
import dataclasses
import functools
import time
from collections.abc import Callable, Generator, Iterator, Sequence

import numpy as np
import numpy.typing as npt

from . import bounce, faceplanes, geometry, raytrace, refine, sampling, sh, visibility

__all__ = ["EFFECTS", "BOUNCE_CUTOFF", "Group", "Settings", "Result", "Bake", "BakeError", "Kept"]

EFFECTS = ("AUTO", "UNSHADOWED", "SHADOWED", "INTERREFLECTED")
BOUNCE_CUTOFF = 0.005
_BYTES_PER_RAY = 96  # directions, origins, hit records, blocked mask, while tracing
_GREY = 1e-4
_ROWS_PER_TURN = 4096  # rows turned to world space per task
_Traced = tuple[np.ndarray, visibility.SliceResult, float]  # a slice's rows, what it found, seconds


class BakeError(ValueError):
    """The bake cannot be done as asked; the message says why and what to do."""


@dataclasses.dataclass(frozen=True)
class Surface:
    """The surface receivers sample when they are not its vertices (texels of a
    lightmap): world ``positions`` (P, 3), ``triangles`` (F, 3) indexing them, and
    ``gather`` (a ``bounce.Gather``): the receivers whose transfer a ray that hits
    triangle f at barycentrics b reads, for bounces; ``refine`` (a
    ``prt.refine.PartsRefine``, or None: trace every receiver) which receivers to trace
    and which to interpolate from their neighbours, level by level; ``faces`` (offsets
    (R + 1,), triangles (C,)) the triangles each receiver is shaded on (a texel's own, a
    vertex's around it), whose planes hide part of its sky (``faceplanes``; None: none)."""

    positions: npt.ArrayLike
    triangles: npt.ArrayLike
    gather: bounce.Gather
    refine: refine.PartsRefine | None = None
    faces: tuple[npt.ArrayLike, npt.ArrayLike] | None = None


@dataclasses.dataclass
class Group:
    """World-space receivers (V vertices, triangles indexing them) and occluders.
    With a ``surface`` the receivers are points sampling it (texels) and ``triangles``
    is empty: rays meet the surface's triangles, and a bounce reads the receivers
    ``surface.gather`` names (AUTO then treats no receiver as locally convex).

    ``normals`` unit, ``valid`` marks vertices with a usable normal and position (the
    others get zero transfer); ``albedo`` a number, (V,) or (V, 3) in [0, 1]; ``vertex_ids``
    seed the ray directions (default 0..V-1); ``active`` the vertices to bake (default
    all). Each takes anything array-like; ``Bake`` checks them and keeps arrays."""

    positions: npt.ArrayLike
    normals: npt.ArrayLike
    triangles: npt.ArrayLike
    albedo: npt.ArrayLike
    valid: npt.ArrayLike | None = None
    vertex_ids: npt.ArrayLike | None = None
    occluder_positions: npt.ArrayLike | None = None
    occluder_triangles: npt.ArrayLike | None = None
    active: npt.ArrayLike | None = None
    surface: Surface | None = None


class _CheckedGroup(Group):
    """A ``Group`` as ``_checked_group`` returns it (``Bake.group``): float64 positions and
    normals (V, 3) (normals zero where not valid), int64 triangles (F, 3), float64 albedo
    (V, 3), bool valid (V,), int64 vertex_ids (V,), integer active (A,); the occluder
    positions are checked (float64 (P, 3)) only when there are occluder triangles."""

    positions: np.ndarray
    normals: np.ndarray
    triangles: np.ndarray
    albedo: np.ndarray
    valid: np.ndarray
    vertex_ids: np.ndarray
    occluder_triangles: np.ndarray | None
    active: np.ndarray
    surface_positions: np.ndarray  # the triangles' corners: positions, or the surface's
    surface_triangles: np.ndarray


@dataclasses.dataclass
class Settings:
    order: int = 5
    rays: int = 256
    bounces: int = 1
    effects: str = "AUTO"
    seed: int = 0
    threads: int | None = None
    face_planes: bool = True  # each corner shaded from its own face, as Cycles (``faceplanes``); not UNSHADOWED
    memory_budget: int = 2 << 30  # bytes


@dataclasses.dataclass
class Result:
    transfer: np.ndarray        # (A, n2) or (A, n2, 3) float64, world space, A active vertices
    channels: int
    effects: str                # what was simulated, e.g. "shadows + 2 bounces"
    reason: str                 # why
    rays_traced: int
    bounces: int
    seconds: float
    ray_seconds: float
    shadowed: bool = False      # shadows were traced: directional lights need visibility
    bounced: np.ndarray | None = None  # the part of ``transfer`` bounces added (None: none)
    interpolated: int = 0       # receivers interpolated from their neighbours, not traced
    light_bounce: bounce.LightBounce | None = None  # the bounces, for any other light (lamps)
    creased: int = 0            # receivers whose corners were each lit from their own face (``faceplanes``)


@dataclasses.dataclass
class Kept:
    """What a bake with shadows keeps to bring rows up to date later (``prt.moves``),
    per active row (A): ``blocked`` (A, n2) the blocked rays' sums before the face
    planes, exact (``visibility``); ``traced`` (A,) the rays it traced; ``probe_blocked``
    (A,) AUTO's probe rays blocked and ``convex`` (A,) whether it is locally convex (None
    unless AUTO traced a probe); ``factor`` (A,) and ``below`` (A, n2) the face planes'
    scale of the blocked sums and what they hide (None without planes). A bake that
    bounces (or is asked for ``hits``) also keeps its bounce operator's ``entries`` (rows:
    active rows; columns as the bake's receivers name them), weighed by the face planes,
    and ``direct`` (A, n2[, 3]) its transfer before bounces (None otherwise)."""

    blocked: np.ndarray
    traced: np.ndarray
    probe_blocked: np.ndarray | None = None
    convex: np.ndarray | None = None
    factor: np.ndarray | None = None
    below: np.ndarray | None = None
    entries: bounce.Entries | None = None
    direct: np.ndarray | None = None


class Bake:
    """``scene``: the group's triangles as a ray scene the caller built and keeps (a
    ``raytrace.SplitScene`` of what stood still and what moved, ``prt.moves``), traced
    instead of one built here; ``traced``: the caller knows the group needs rays (rows
    re-baked of a group whose bake traced them), so AUTO's test of the whole group for
    convexity is skipped; ``keep``: keep the sums of a bake with shadows (``kept``, a
    ``Kept``; None when no ray was traced); ``channels``: bake these (1 or 3) whatever
    the albedo (rows of a bake that chose them); ``hits``: trace closest hits and keep
    the bounce entries (in ``kept``; with ``keep``) without bouncing, their columns named
    by ``receivers`` (a ``bounce.Receivers`` of ``scene``'s triangles, in its order) when
    given: rows re-baked for a bake that bounces (``prt.moves``)."""

    def __init__(self, group: Group, settings: Settings, scene: raytrace.Tracer | None = None,
                 traced: bool = False, keep: bool = False, channels: int | None = None, hits: bool = False,
                 receivers: bounce.Receivers | None = None) -> None:
        self.settings = _checked_settings(settings)
        self.group = _checked_group(group)
        self._given_scene = scene
        self._traced = traced
        self._keep = keep
        self._given_channels = channels
        self._hits = hits
        self._receivers = receivers
        self.kept: Kept | None = None
        self._probe: tuple[np.ndarray, np.ndarray] | None = None  # AUTO: (probe rays blocked, locally convex)
        self.result: Result | None = None
        self.rays_traced = 0
        self.ray_seconds = 0.0
        self.fills: list[refine.Fill] = []  # receivers interpolated, not traced, level by level
        self._planned = 1  # rays the bake expects to trace, for progress
        self._progress = 0.0
        self.planes = self._face_planes()

    # ------------------------------------------------------------------ plan

    def _channels(self) -> tuple[int, str]:
        if self._given_channels is not None:
            return self._given_channels, f"{self._given_channels} channel(s), as asked"
        albedo = self.group.albedo[self.active]
        if albedo.size == 0 or np.ptp(albedo, axis=1).max() <= _GREY:
            return 1, "grey albedo, 1 channel"
        return 3, "coloured albedo, 3 channels"

    def _check_memory(self, channels: int) -> None:
        n2 = self.settings.order ** 2
        need = self.active.size * n2 * channels * 8 * 3
        if need > self.settings.memory_budget:
            raise BakeError(
                f"The transfer alone needs {_size(need)} ({self.active.size:,} vertices x {n2} coefficients "
                f"x {channels} channel(s), float64 while baking) but the memory budget is "
                f"{_size(self.settings.memory_budget)}: lower the order, bake fewer vertices, or raise the budget")

    def _face_planes(self) -> faceplanes.FacePlanes | None:
        """The receivers' face planes, or None: texels (a point inside one face), cosine
        only as asked, or turned off."""
        s, g = self.settings, self.group
        if not s.face_planes or s.effects == "UNSHADOWED":
            return None
        if g.surface is not None:
            if g.surface.faces is None:
                return None
            offsets, faces = (np.asarray(a, dtype=np.int64) for a in g.surface.faces)
            planes = faceplanes.FacePlanes.on_faces(g.surface_positions, g.surface_triangles, offsets, faces,
                                                    g.normals, self.active)
        elif len(g.triangles):
            planes = faceplanes.FacePlanes(g.positions, g.normals, g.triangles, self.active)
        else:
            return None
        planes.faces[~g.valid[self.active]] = 0  # no rays, no transfer
        planes.creased = int(np.count_nonzero(planes.faces))
        return planes if planes.faces.any() else None

    # ------------------------------------------------------------------- run

    def run(self) -> Result:
        for _ in self.steps():
            pass
        assert self.result is not None  # steps() sets it before its last yield
        return self.result

    @property
    def active(self) -> np.ndarray:
        return self.group.active

    def steps(self) -> Iterator[float]:
        """Yield progress (fraction done, 0..1) while baking; sets ``self.result``."""
        start = time.perf_counter()
        s, g = self.settings, self.group
        if self.active.size != len(g.positions) and s.bounces > 0 and s.effects in ("AUTO", "INTERREFLECTED"):
            raise BakeError("Bounces need every vertex's transfer: bake the whole group, or a vertex range "
                            "with bounces=0 (shadows merge exactly across ranges)")
        channels, channel_note = self._channels()
        self._check_memory(channels)
        plan = self._static_plan()
        scene: raytrace.Tracer | None = None
        bounced: np.ndarray | None = None
        light_bounce: bounce.LightBounce | None = None
        try:
            if plan is None:
                scene = self._given_scene or self._scene()
                want_hits = self._hits or s.effects == "INTERREFLECTED" or (
                    s.effects == "AUTO" and s.bounces > 0 and g.albedo[self.active].max() > BOUNCE_CUTOFF)
                shared = visibility.SharedSet(s.rays, s.order)
                blocked, counts, entries = yield from self._trace(scene, shared, want_hits)
                if s.effects == "AUTO" and not counts.any():
                    plan = ("cosine only", f"no ray of a {self._probe_rays()}-ray probe per vertex was blocked")
                    self.fills = []  # the exact cosine costs nothing
            map_fn = scene.map if scene is not None else None
            if plan is not None:
                below = blocked if scene is not None else self._below_planes(map_fn)[0]
                direct = self._direct(below / s.rays, channels, map_fn)
                effects, reason, bounces = plan[0], plan[1], 0
                self._keep_direct(direct)
            else:
                interp = (refine.Interpolation(self.active.size, self.fills)
                          if any(len(f.rows) for f in self.fills) else None)
                basis = None if interp is None else interp.basis
                white = self._white(blocked / s.rays, map_fn, basis)
                direct = self._with_albedo(white, channels, basis)
                self._keep_direct(direct)
                effects, reason, bounces = "shadows", "the mesh can occlude itself", 0
                if not want_hits and s.effects == "AUTO" and s.bounces > 0:
                    reason = f"albedo at most {BOUNCE_CUTOFF:.1%}, so bounces cannot matter"
                if want_hits and s.bounces > 0:
                    assert entries is not None and scene is not None  # traced, with hits
                    rows, cols, weights = entries
                    if not np.array_equal(self.active, np.arange(self.active.size)):
                        position = np.empty(len(g.positions), dtype=np.int64)
                        position[self.active] = np.arange(self.active.size)  # vertex -> row
                        cols = position[cols]
                    if interp is None:
                        transport = bounce.Transport(self.active.size, [(rows, cols, weights)])
                    else:
                        transport = bounce.Transport(len(interp.basis), [interp.compose((rows, cols, weights))])
                    total, bounces, reason, incoming = self._bounce(transport, direct, channels, scene.map, interp)
                    light_bounce = self._light_bounce(transport, bounces, interp)
                    effects = f"shadows + {bounces} bounce{'s' if bounces != 1 else ''}"
                if interp is not None:
                    direct, total = self._to_every_row(interp, white, incoming if bounces else None, channels, map_fn)
                if bounces:
                    bounced = total - direct
                    direct = total
        finally:  # also when the caller stops the bake early
            if scene is not None and scene is not self._given_scene:
                scene.close()
        creased = 0 if self.planes is None else self.planes.creased
        self.result = Result(direct, channels, effects, f"{reason}{_creased_words(creased)}; {channel_note}",
                             self.rays_traced, bounces,
                             time.perf_counter() - start, self.ray_seconds, shadowed=plan is None, bounced=bounced,
                             interpolated=sum(len(f.rows) for f in self.fills), light_bounce=light_bounce,
                             creased=creased)
        yield 1.0

    def _static_plan(self) -> tuple[str, str] | None:
        """(effects, why) when no ray is needed, else None."""
        s, g = self.settings, self.group
        if s.effects == "UNSHADOWED":
            return "cosine only", "cosine only was asked for"
        if not g.valid[self.active].any():
            return "cosine only", "no vertex has a usable position and normal"
        if len(g.surface_triangles) == 0 and g.occluder_triangles is None and self._given_scene is None:
            return "cosine only", "there are no triangles to cast shadows"
        if s.effects == "AUTO" and g.occluder_triangles is None and not self._traced:
            # Welded by position: a vertex split by its normals (a hard edge) is one point.
            welded, corner = np.unique(g.surface_positions, axis=0, return_inverse=True)
            convex, _ = geometry.is_convex(welded, corner.ravel()[g.surface_triangles])
            if convex:
                return "cosine only", "the mesh is convex, so nothing can occlude it"
        return None

    def _scene(self) -> raytrace.RayScene:
        g = self.group
        positions, triangles = g.surface_positions, g.surface_triangles
        if g.occluder_triangles is not None and len(g.occluder_triangles):
            assert g.occluder_positions is not None  # checked along with the triangles
            positions = np.concatenate([positions, g.occluder_positions])
            triangles = np.concatenate([triangles, g.occluder_triangles + len(g.surface_positions)])
        return raytrace.RayScene(positions, triangles, threads=self.settings.threads)

    def _probe_rays(self) -> int:
        return min(self.settings.rays, max(16, self.settings.rays // 8))

    def _schedule(self, counts: np.ndarray, traced: np.ndarray) -> Iterator[tuple[np.ndarray, int, int, bool]]:
        """(rows, first ray, last ray, blocked counts only) of each pass: every active row
        at once, or level by level as the surface's ``refine`` says: a level's
        candidates count their probe's blocked rays (any hit, nothing kept), then those
        not interpolated from their neighbours (``self.fills``) trace all their rays.
        ``counts`` and ``traced`` (each row's blocked and traced rays) are brought up to
        date by the caller between passes."""
        everyone = np.arange(self.active.size)
        surface, s = self.group.surface, self.settings
        refiner = None if surface is None or not np.array_equal(self.active, everyone) else surface.refine
        if refiner is None:
            yield from ((rows, first, last, False) for rows, first, last in self._passes(everyone, counts))
            return
        yield from ((rows, first, last, False) for rows, first, last in self._passes(refiner.first(), counts))
        probe = self._probe_rays()
        while (candidates := refiner.candidates(counts / np.maximum(traced, 1))) is not None:
            yield candidates, 0, probe, True
            fill, rest = refiner.decide(counts / np.maximum(traced, 1), probe, s.rays)
            self.fills.append(fill)
            counts[rest] = traced[rest] = 0  # traced again in full, with what a bake keeps
            yield rest, 0, s.rays, False

    def _passes(self, rows: np.ndarray, counts: np.ndarray) -> Iterator[tuple[np.ndarray, int, int]]:
        """(rows of the active vertices, first ray, last ray) for each pass over ``rows``;
        AUTO traces its probe, then the rest of the rays only where the probe was blocked."""
        s = self.settings
        everyone = rows
        if s.effects != "AUTO":
            yield everyone, 0, s.rays
            return
        probe = self._probe_rays()
        yield everyone, 0, probe
        if probe < s.rays:
            g = self.group
            convex = (np.zeros(self.active.size, dtype=bool) if g.surface is not None else
                      geometry.locally_convex(g.positions, g.normals, g.triangles)[self.active])
            self._probe = (counts.copy(), convex)
            yield rows[(counts[rows] > 0) | ~convex[rows]], probe, s.rays

    def _trace(self, scene: raytrace.Tracer, shared: visibility.SharedSet,
               want_hits: bool) -> Generator[float, None, tuple[np.ndarray, np.ndarray, bounce.Entries | None]]:
        """Trace every level's passes; returns (blocked sums (A, n2), blocked counts (A,),
        transport entries of blocked rays or None); the rows interpolated instead are in
        ``self.fills``.

        Each pass is cut into slices of about ``raytrace.RAYS_PER_TASK`` rays, streamed
        through the scene's threads with a bounded number in flight (the memory budget)
        and consumed in submission order, so no core waits at a chunk boundary and the
        results never depend on timing."""
        s, g, a = self.settings, self.group, self.active
        blocked = np.zeros((a.size, s.order ** 2))
        counts = np.zeros(a.size, dtype=np.int64)
        # Per vertex once, not per slice: float32 frames (directions are float32) and
        # normalised origins.
        frames_a = sampling.frames(g.normals[a], sampling.spin_angles(s.seed, g.vertex_ids[a])).astype(np.float32)
        origins_a = scene.origins(g.positions[a], g.normals[a])
        receivers = self._receivers if want_hits else None
        if want_hits and receivers is None:
            # Normals in the scene's normalised frame: their size no longer depends on the
            # mesh's (float32 would overflow or underflow at 1e20 or 1e-21 units).
            normals = geometry.triangle_normals(scene.normalise(g.surface_positions), g.surface_triangles)
            receivers = bounce.Receivers(g.surface_triangles, sh.lengths_and_units(normals)[1], s.rays,
                                         None if g.surface is None else g.surface.gather)
        parts: list[bounce.Entries] = []
        traced = np.zeros(a.size, dtype=np.int64)  # rays traced per row so far
        self._planned = a.size * s.rays  # an upper bound until the probe and the levels say more

        planes = self.planes

        def trace(rows: np.ndarray, first: int, last: int, counts_only: bool) -> _Traced:
            t = time.perf_counter()
            found = visibility.trace_slice(scene, origins_a[rows], frames_a[rows], shared, first, last,
                                           receivers, counts_only, None if planes is None else planes.take(rows))
            return rows, found, time.perf_counter() - t

        cleared = np.zeros(a.size, dtype=np.int64)  # with face planes: the planes the rays cleared, summed

        def consume(chunk: np.ndarray, found: visibility.SliceResult) -> None:
            if found.blocked is not None:
                blocked[chunk] += found.blocked
            if found.cleared is not None:
                cleared[chunk] += found.cleared
            counts[chunk] += found.blocked_count
            if found.entries is not None:
                r, c, w = found.entries
                parts.append((chunk[r], c, w))

        for rows, first, last, counts_only in self._schedule(counts, traced):
            if first > 0 or traced.any():
                later = int(np.count_nonzero(~(traced > 0))) - (rows.size if first == 0 else 0)
                self._planned = self.rays_traced + rows.size * (last - first) + later * s.rays
            traced[rows] += last - first
            traced_rows = rows[g.valid[a[rows]]]
            yield from self._trace_pass(scene, functools.partial(trace, counts_only=counts_only), consume,
                                        traced_rows, first, last)
        entries = _merge_entries(parts) if want_hits else None
        blocked, entries = self._kept_and_planes(blocked, cleared, traced, entries, scene.map, frames_a)
        if self.kept is not None and entries is not None and (self._hits or s.bounces > 0):
            self.kept.entries = entries
        if entries is not None and self.fills:
            # Interpolated rows' probe hits: their bounces are their sources' too.
            keep = np.ones(a.size, dtype=bool)
            for fill in self.fills:
                keep[fill.rows] = False
            kept = keep[entries[0]]
            entries = (entries[0][kept], entries[1][kept], entries[2][kept])
        return blocked, counts, entries

    def _keep_direct(self, direct: np.ndarray) -> None:
        """Keep the transfer before bounces where the bounce entries are kept."""
        if self.kept is not None and self.kept.entries is not None:
            self.kept.direct = direct

    def _kept_and_planes(self, blocked: np.ndarray, cleared: np.ndarray, traced: np.ndarray,
                         entries: bounce.Entries | None, map_fn: bounce.MapFn,
                         frames_a: np.ndarray) -> tuple[np.ndarray, bounce.Entries | None]:
        """Keep the sums as traced (``keep``), then weigh them by the face planes."""
        if self._keep:
            self.kept = Kept(blocked, traced, *(self._probe or (None, None)))
        if self.planes is None:
            return blocked, entries
        return self._with_planes(blocked, cleared, entries, map_fn, frames_a)

    def _with_planes(self, blocked: np.ndarray, cleared: np.ndarray, entries: bounce.Entries | None,
                     map_fn: bounce.MapFn, frames_a: np.ndarray) -> tuple[np.ndarray, bounce.Entries | None]:
        """The traced rows' blocked sums and bounce entries with their face planes': the
        blocked light above the planes (``_above_scale``), once divided by each row's
        faces, and what the planes hide."""
        below, hidden = self._below_planes(map_fn, frames_a)
        scale = self._above_scale(cleared, hidden)
        factor = scale / self._faces()
        if self.kept is not None:
            self.kept.factor, self.kept.below = factor, below
        blocked = blocked * factor[:, None] + below
        if entries is not None:
            entries = (entries[0], entries[1], (entries[2] * scale[entries[0]]).astype(np.float32))
        return blocked, entries

    def _above_scale(self, cleared: np.ndarray, hidden: np.ndarray) -> np.ndarray:
        """(A,) the ratio that makes the traced rays' share above the face planes, sum c_k
        / (F R), the dense set's, 1 - hidden: the blocked light above the planes is then
        the blocked share of the rays there times that share, so with what the planes
        hide it never passes the whole (no negative light, whatever the rays found). 1
        where a row traced nothing above its planes."""
        s = self.settings
        above = cleared / (self._faces() * s.rays)
        return np.where(cleared > 0, (1.0 - hidden) / np.where(cleared > 0, above, 1.0), 1.0)

    def _below_planes(self, map_fn: bounce.MapFn | None,
                      frames_a: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """((A, n2) what the rows' face planes hide of an open sky (``faceplanes.below_sums``),
        scaled as the blocked sums of R rays are: divided by the rows' face counts, times
        R; (A,) the share of the cosine-weighted sky they hide); zeros without face
        planes."""
        s, g, a, planes = self.settings, self.group, self.active, self.planes
        out = np.zeros((a.size, s.order ** 2))
        hidden = np.zeros(a.size)
        if planes is None:
            return out, hidden
        if frames_a is None:
            frames_a = sampling.frames(g.normals[a], sampling.spin_angles(s.seed, g.vertex_ids[a])).astype(np.float32)
        rows = np.flatnonzero(planes.faces > 0)
        step = 4096  # rows per task

        def one(part: np.ndarray) -> None:
            taken = planes.take(part)
            assert taken is not None  # every row here keeps planes
            sums, share = faceplanes.below_sums(frames_a[part], taken, s.order)
            out[part] = sums / taken.faces[:, None]
            hidden[part] = share / taken.faces

        faceplanes.wedge_table(s.order)  # made once, before the threads need it
        parts = [rows[lo:lo + step] for lo in range(0, rows.size, step)]
        (map_fn or (lambda fn, items: [fn(i) for i in items]))(one, parts)
        return out * s.rays, hidden

    def _faces(self) -> np.ndarray:
        """(A,) each row's face planes, at least 1: what its weighted sums divide by."""
        return np.ones(self.active.size) if self.planes is None else np.maximum(self.planes.faces, 1).astype(float)

    def _trace_pass(self, scene: raytrace.Tracer, trace: Callable[[np.ndarray, int, int], _Traced],
                    consume: Callable[[np.ndarray, visibility.SliceResult], None], rows: np.ndarray, first: int,
                    last: int) -> Iterator[float]:
        """Rays ``first:last`` of ``rows``, in slices streamed through the scene's threads,
        each slice's (rows, what it found) handed to ``consume`` in submission order."""
        step = max(1, raytrace.RAYS_PER_TASK // max(last - first, 1))
        slices = [rows[lo:lo + step] for lo in range(0, rows.size, step)]
        in_flight = self._slices_in_flight(step * (last - first), scene.threads)
        pending: collections.deque[concurrent.futures.Future[_Traced]] = collections.deque()
        for index in range(len(slices) + in_flight):
            if index < len(slices):
                pending.append(scene.submit(trace, slices[index], first, last))
            if len(pending) > in_flight or (index >= len(slices) and pending):
                chunk, found, seconds = pending.popleft().result()
                self.ray_seconds += seconds / scene.threads
                self.rays_traced += chunk.size * (last - first)
                consume(chunk, found)
                self._progress = max(self._progress, min(self.rays_traced / max(self._planned, 1), 0.99))
                yield self._progress

    def _slices_in_flight(self, rays_per_slice: int, threads: int) -> int:
        """Slices traced at once: enough to keep every thread busy, few enough for the
        memory budget."""
        fits = self.settings.memory_budget // 2 // max(rays_per_slice * _BYTES_PER_RAY, 1)
        return int(max(1, min(2 * threads, fits)))

    # ----------------------------------------------------------------- finish

    def _light_bounce(self, transport: bounce.Transport, bounces: int,
                      interp: refine.Interpolation | None) -> bounce.LightBounce | None:
        """The bake's bounces kept for other lights (lamps), None if it made none."""
        if not bounces:
            return None
        albedo = self.group.albedo[self.active]
        if interp is None:
            return bounce.LightBounce(transport, self.active, albedo, bounces)
        return bounce.LightBounce(transport, self.active, albedo, bounces, interp.basis, interp.expand)

    def _direct(self, blocked_mean: np.ndarray, channels: int, map_fn: bounce.MapFn | None = None) -> np.ndarray:
        """World-space direct transfer (A, n2[, 3]) from the blocked ray means (A, n2)."""
        return self._with_albedo(self._white(blocked_mean, map_fn), channels)

    def _to_every_row(self, interp: refine.Interpolation, white: np.ndarray, incoming: np.ndarray | None, channels: int,
                map_fn: bounce.MapFn | None) -> tuple[np.ndarray, np.ndarray]:
        """(direct, total) of every row from the basis rows' white transfer and the light
        their bounces brought in (None: no bounces), spread once and times each row's
        albedo."""
        direct = self._with_albedo(interp.expand(white, map_fn), channels)
        if incoming is None:
            return direct, direct
        return direct, direct + _scale_rows(interp.expand(incoming, map_fn), self.group.albedo[self.active], channels)

    def _with_albedo(self, white: np.ndarray, channels: int, rows: np.ndarray | None = None) -> np.ndarray:
        """White transfer of active ``rows`` (all by default) times their albedo."""
        albedo = self.group.albedo[self.active]
        return _with_albedo(white, albedo if rows is None else albedo[rows], channels)

    def rows_transfer(self, kept: Kept, rows: np.ndarray, channels: int,
                      map_fn: bounce.MapFn | None = None) -> np.ndarray:
        """The direct transfer of active ``rows`` from ``kept`` sums, to the bit as
        ``steps`` makes it from the same sums (every step is elementwise over rows)."""
        blocked = kept.blocked[rows]
        if kept.factor is not None and kept.below is not None:
            blocked = blocked * kept.factor[rows][:, None] + kept.below[rows]
        return self._with_albedo(self._white_of(blocked / self.settings.rays, self.active[rows], map_fn),
                                 channels, rows)

    def _white(self, blocked_mean: np.ndarray, map_fn: bounce.MapFn | None = None,
               rows: np.ndarray | None = None) -> np.ndarray:
        """World-space white transfer of active ``rows`` (all by default) from the
        blocked ray means (A, n2)."""
        a = self.active if rows is None else self.active[rows]
        return self._white_of(blocked_mean if rows is None else blocked_mean[rows], a, map_fn)

    def _white_of(self, blocked_mean: np.ndarray, a: np.ndarray, map_fn: bounce.MapFn | None = None) -> np.ndarray:
        """World-space white transfer of the group's vertices ``a`` from their blocked
        ray means (len(a), n2).

        Rows are turned in blocks, on ``map_fn``'s threads when given: each row's bits
        depend on that row alone (``sh.rotate_zyz_cs`` is elementwise over rows)."""
        s, g = self.settings, self.group
        local = visibility.SharedSet(1, s.order).cosine[None, :] - blocked_mean
        local[~g.valid[a]] = 0.0
        polar, azimuth = sampling.normal_cos_sin(g.normals[a])
        spins = sampling.spin_angles(s.seed, g.vertex_ids[a])
        spin = (np.cos(spins), np.sin(spins))
        white = np.empty_like(local)

        def turn(block: slice) -> None:
            pick = [(c[block], t[block]) for c, t in (azimuth, polar, spin)]
            white[block] = sh.rotate_zyz_cs(local[block], *pick)

        blocks = [slice(lo, lo + _ROWS_PER_TURN) for lo in range(0, a.size, _ROWS_PER_TURN)]
        (map_fn or (lambda fn, items: [fn(i) for i in items]))(turn, blocks)
        return white

    def _bounce(self, transport: bounce.Transport, direct: np.ndarray, channels: int, map_fn: bounce.MapFn,
                interp: refine.Interpolation | None = None) -> tuple[np.ndarray, int, str, np.ndarray]:
        """Add bounces to the direct transfer of the rows ``transport`` joins (every
        active row, or ``interp``'s basis): (total, bounces done, why, the light the
        bounces brought in before the albedo, summed).

        The share a bounce adds is measured under a uniform sky of 1: the radiance it
        adds there is its coefficient 0 (times sqrt(4 pi), which cancels in the ratio),
        averaged over every active row (a basis row counts for the rows it stands for).
        AUTO decides on that one number per vertex first (cheap), then bounces the SH."""
        s, albedo = self.settings, self.group.albedo[self.active]
        if interp is not None:
            albedo = albedo[interp.basis]
        share_of = None if interp is None else interp.share

        def mean(values: np.ndarray) -> float:
            return float(np.mean(values) if share_of is None else np.mean(np.tensordot(share_of, values, (0, 0))))

        total, previous = direct.copy(), direct
        incoming = np.zeros_like(direct)
        uniform, uniform_total = direct[:, 0], direct[:, 0].copy()
        share = 0.0
        for b in range(1, s.bounces + 1):
            if s.effects == "AUTO":
                uniform = _scale_rows(transport.apply(uniform, map_fn), albedo, channels)
                share = mean(uniform) / max(mean(uniform_total), 1e-300)
                if share < BOUNCE_CUTOFF:
                    return total, b - 1, f"a {_ordinal(b)} bounce would add {share:.1%} of the light", incoming
                uniform_total += uniform
            arriving = transport.apply(previous, map_fn)
            if interp is not None:
                incoming += arriving
            previous = _scale_rows(arriving, albedo, channels)
            if s.effects != "AUTO":
                share = mean(previous[:, 0]) / max(mean(total[:, 0]), 1e-300)
            total += previous
        plural = "s" if s.bounces != 1 else ""
        if s.effects == "AUTO":
            return total, s.bounces, (f"stopped at the {s.bounces}-bounce limit, though the last added {share:.1%} "
                                      "of the light (raise Bounces for more)"), incoming
        return (total, s.bounces, f"{s.bounces} bounce{plural} asked for (the last added {share:.1%} of the light)",
                incoming)


# ----------------------------------------------------------------------- helpers

def _with_albedo(white: np.ndarray, albedo: np.ndarray, channels: int) -> np.ndarray:
    """White transfer (V, n2) times albedo: (V, n2) grey, or (V, n2, 3) per channel."""
    if channels == 1:
        return white * albedo[:, :1]
    return white[:, :, None] * albedo[:, None, :]


def _scale_rows(values: np.ndarray, albedo: np.ndarray, channels: int) -> np.ndarray:
    """Each vertex's values (V, ...) times its albedo (grey, or the last axis per
    channel)."""
    if channels == 1:
        return values * albedo[:, 0].reshape((-1,) + (1,) * (values.ndim - 1))
    return values * albedo.reshape((-1,) + (1,) * (values.ndim - 2) + (3,))


def _merge_entries(parts: Sequence[bounce.Entries]) -> bounce.Entries:
    """Transport entries of all chunks with each row's entries in a fixed order: chunk
    order within a pass, probe pass before the rest (a stable merge of sorted runs)."""
    if not parts:
        return np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0, np.float32)
    rows, cols, weights = (np.concatenate([p[i] for p in parts]) for i in range(3))
    if rows.size > 1 and np.any(rows[1:] < rows[:-1]):
        order = np.argsort(rows, kind="stable")
        rows, cols, weights = rows[order], cols[order], weights[order]
    return rows, cols, weights


def _creased_words(creased: int) -> str:
    """What the reason says of the receivers lit per face (``faceplanes``)."""
    if not creased:
        return ""
    return "; each corner lit from its own face, as in Cycles"


def _size(nbytes: int) -> str:
    """Bytes in GiB, or MiB below one GiB (so two different sizes never read alike)."""
    return f"{nbytes / 2**30:.2f} GiB" if nbytes >= 2**30 else f"{nbytes / 2**20:.1f} MiB ({nbytes / 2**30:.4f} GiB)"


def _ordinal(n: int) -> str:
    return {1: "1st", 2: "2nd", 3: "3rd"}.get(n, f"{n}th")


def _checked_settings(s: Settings) -> Settings:
    sh.check_order(s.order)
    if isinstance(s.rays, bool) or int(s.rays) != s.rays or not 1 <= s.rays <= 1 << 16:
        raise BakeError(f"rays must be a whole number from 1 to {1 << 16}, got {s.rays!r}")
    if isinstance(s.bounces, bool) or int(s.bounces) != s.bounces or not 0 <= s.bounces <= 1000:
        raise BakeError(f"bounces must be a whole number from 0 to 1000, got {s.bounces!r}")
    if s.effects not in EFFECTS:
        raise BakeError(f"effects must be one of {', '.join(EFFECTS)}, got {s.effects!r}")
    if s.memory_budget <= 0:
        raise BakeError(f"memory_budget must be a positive number of bytes, got {s.memory_budget!r}")
    return s


def _checked_triangles(triangles: object, count: int, name: str, indexed: str) -> np.ndarray:
    """(F, 3) int64 from an (F, 3) (or flat 3F) array of whole numbers indexing ``count``
    points, else BakeError naming ``name``."""
    t = np.asarray(triangles) if triangles is not None else None
    numeric = t is not None and (np.issubdtype(t.dtype, np.integer) or np.issubdtype(t.dtype, np.floating))
    if t is None or t.dtype == object or not numeric:
        raise BakeError(f"{name} must be an (F, 3) array of vertex indices, got {type(triangles).__name__}")
    if not ((t.ndim == 2 and t.shape[1] == 3) or (t.ndim == 1 and t.size % 3 == 0)):
        raise BakeError(f"{name} must be an (F, 3) array of vertex indices (three corners per triangle), "
                        f"got shape {t.shape}")
    if np.issubdtype(t.dtype, np.floating) and not np.all(np.isfinite(t) & (t == np.round(t))):
        raise BakeError(f"{name} must hold whole vertex indices; some are fractional or not finite")
    t = t.astype(np.int64).reshape(-1, 3)
    if t.size and (t.min() < 0 or t.max() >= count):
        raise BakeError(f"{name} must index the {count} {indexed}")
    return t


def checked_normals(positions: np.ndarray, normals: np.ndarray,
                    valid: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(unit normals, zero where not valid; valid) of vertices (float64 (V, 3) each), as
    a bake checks them, vertex by vertex: ``valid`` (V,) those the caller marks usable
    (None: all), and of them those with a finite position and a finite, non-zero normal."""
    length, unit = sh.lengths_and_units(normals)
    ok = np.isfinite(length) & (length > 0) & np.all(np.isfinite(unit), axis=1) & np.all(np.isfinite(positions), axis=1)
    if valid is not None:
        ok &= valid
    return np.where(ok[:, None], unit, 0.0), ok


def _checked_group(g: Group) -> _CheckedGroup:
    p = np.asarray(g.positions, dtype=np.float64)
    count = p.shape[0] if p.ndim == 2 else -1
    if p.ndim != 2 or p.shape[1] != 3:
        raise BakeError(f"positions must be (V, 3), got shape {p.shape}")
    if count == 0:
        raise BakeError("There is nothing to bake: the group has no vertices")
    n = np.asarray(g.normals, dtype=np.float64)
    if n.shape != p.shape:
        raise BakeError(f"normals must have the shape of positions {p.shape}, got {n.shape}")
    t = _checked_triangles(g.triangles, count, "triangles", "positions")
    albedo = np.asarray(g.albedo, dtype=np.float64)
    if albedo.ndim == 0:
        albedo = np.full((count, 3), float(albedo))
    elif albedo.shape == (count,):
        albedo = np.repeat(albedo[:, None], 3, axis=1)
    if albedo.shape != (count, 3) or not np.all(np.isfinite(albedo)) or albedo.min() < 0 or albedo.max() > 1:
        raise BakeError("albedo must be a number, (V,) or (V, 3), finite and within [0, 1]")
    n, valid = checked_normals(p, n, None if g.valid is None else np.asarray(g.valid, dtype=bool))
    ids = np.arange(count, dtype=np.int64) if g.vertex_ids is None else np.asarray(g.vertex_ids, dtype=np.int64)
    if ids.shape != (count,):
        raise BakeError(f"vertex_ids must have one id per vertex ({count})")
    active = np.arange(count) if g.active is None else np.asarray(g.active, dtype=np.int64)
    if active.size == 0:
        raise BakeError("There is nothing to bake: active names no vertex")
    if active.min() < 0 or active.max() >= count or np.unique(active).size != active.size:
        raise BakeError(f"active must index the {count} vertices, each at most once")
    occ_p, occ_t = g.occluder_positions, g.occluder_triangles
    if occ_t is not None:
        occ_p = np.asarray(occ_p, dtype=np.float64).reshape(-1, 3)
        occ_t = _checked_triangles(occ_t, len(occ_p), "occluder_triangles", "occluder_positions")
    checked = _CheckedGroup(p, n, t, albedo, valid, ids, occ_p, occ_t, active, g.surface)
    checked.surface_positions, checked.surface_triangles = _checked_surface(g.surface, p, t)
    return checked


def _checked_surface(surface: Surface | None, positions: np.ndarray,
                     triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The triangles rays meet and their corners: the group's own, or its surface's."""
    if surface is None:
        return positions, triangles
    if len(triangles):
        raise BakeError("A group with a surface (texel receivers) takes its triangles from the surface; "
                        "leave triangles empty")
    p = np.asarray(surface.positions, dtype=np.float64).reshape(-1, 3)
    return p, _checked_triangles(surface.triangles, len(p), "surface.triangles", "surface positions")

