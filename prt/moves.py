"""Members of a baked group that move: the light between them follows, ray for ray.

A bake's shadows are a function of each receiver's rays alone, and a receiver's rays
depend only on its position, normal and seed (``prt.sampling``): rows re-baked alone get
the bits a bake of the whole group gives them (``prt.bake``). So when members move (any
change of their vertices' world positions, the triangles kept: a move, a turn, any
scale), only these rows' rays can change:

* every row of a moved member (its rays turn with it, and its rays meet the others anew);
* the rows of the others whose rays meet a moved member where it stood or where it
  stands: each ray is first tested against the member's bounding spheres (numpy), then
  the few that pass against its triangles there (Embree).

Without bounces, ``Follow.move`` adds or takes each changed ray from its row's exact
sums and re-bakes the moved members' rows alone, against a ray scene split in two
(``raytrace.SplitScene``): the members that stood still (built once per set of moving
members, and kept while the same ones move) and the moved ones (small, built per move).
With bounces, every row a ray of which met a moved member (before or after: its closest
hit may have changed) is re-baked with its hits, its bounce entries replace its old
ones, and the whole group bounces again as the bake bounces it (a bounce reads every
row: a few sparse products, no ray).

The light is then the bake of the new layout, ray for ray. What can differ from a fresh
bake of that layout is the tracer's float32 normalisation: a fresh bake takes it from
the new layout's bounds, this keeps the first bake's, so a ray grazing an edge may land
on its other side (``tests/blender/test_moving_objects.py`` allows for them).

Occluders (triangles that shadow but are not baked: a scene's other meshes) move as
members do, with no rows of their own; a ray that hits one returns no light.

Spaces: world; positions in the scene's units; the transfer as ``prt.bake`` gives it
(world-space SH, per active row).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import numpy.typing as npt

from . import bake, bounce, faceplanes, geometry, raytrace, sampling, sh, visibility

__all__ = ["Member", "Follow", "Moved"]

_RAYS_PER_TEST = 1 << 18  # rays tested against a moved member at once (numpy temporaries)


@dataclasses.dataclass(frozen=True)
class Member:
    """One object of a group: its vertices ``first_vertex : first_vertex + vertices``
    of the group's positions, its triangles ``first_triangle : first_triangle +
    triangles`` of the group's triangles (indexing its own vertices only). In a group
    whose receivers sample a surface (texels), the vertices and triangles are the
    surface's, and its receivers ``first_row : first_row + rows`` of the group's."""

    first_vertex: int
    vertices: int
    first_triangle: int
    triangles: int
    first_row: int = -1
    rows: int = -1  # -1: its receivers are its vertices

    @property
    def vertex_rows(self) -> slice:
        return slice(self.first_vertex, self.first_vertex + self.vertices)

    @property
    def receiver_rows(self) -> slice:
        if self.rows < 0:
            return self.vertex_rows
        return slice(self.first_row, self.first_row + self.rows)

    @property
    def triangle_rows(self) -> slice:
        return slice(self.first_triangle, self.first_triangle + self.triangles)


@dataclasses.dataclass(frozen=True)
class Moved:
    """What one ``Follow.move`` did: the active rows re-baked (indices into the
    transfer), how many rays were tested against the moved members' spheres and how
    many against their triangles, and the seconds it took."""

    rows: np.ndarray
    rays_tested: int
    rays_traced: int
    seconds: float


class Follow:
    """A bake with shadows, kept to follow its members' and occluders' moves:
    ``transfer`` is always the bake of the layout shown; with bounces, ``direct`` its
    part before bounces, ``bounced`` the part they add (None: none), ``bounces`` how
    many AUTO chose, ``light_bounce`` the bounces for other lights.

    ``group``: a ``prt.bake.Group`` of vertex receivers, or of receivers sampling a
    surface (texels) every one of which is traced (no ``refine``); its vertices (the
    surface's) and triangles the ``members``' in order; ``settings`` the bake's.

    Kept (``prt.bake.Kept``, per active row): the blocked rays' exact sums, the rays
    traced, AUTO's probe; ``n2`` float64 numbers and a few integers a row (order 5: 216
    bytes a vertex). A move then traces only the rays that pass a moved member's
    bounding sphere, where it stood or stands, and of those, against what stood still,
    only the ones whose answer the member changes; each changed ray adds or takes its
    basis values from its row's sums, exactly, and only the changed rows turn to world
    space again. The moved members' own rows, and AUTO's rows whose probe changes its
    verdict, are baked again whole. A bake that bounces also keeps its bounce entries
    (about 3 per blocked ray, 16 bytes each) and its direct transfer."""

    def __init__(self, done: bake.Bake, group: bake.Group, members: list[Member],
                 occluders: list[Member] | None = None) -> None:
        """Follow a bake that ran (``done``, made with ``keep``) of ``group`` (as given to
        it) made of ``members`` and, when it has occluders, of the ``occluders`` (each one's
        vertices and triangles among the group's occluder positions and triangles; moved
        as parts ``len(members) + j``). ``Follow.baked`` bakes and follows."""
        s = done.settings
        _refused(group)
        if s.effects == "UNSHADOWED" or done.result is None:
            raise ValueError("moves are followed for a finished bake with shadows (AUTO, SHADOWED or INTERREFLECTED)")
        if done.kept is None:
            raise ValueError("the bake traced no ray (or did not keep its sums), so there is nothing to follow")
        self.settings, self.result, self.kept, self._bake = s, done.result, done.kept, done
        # With bounces: each row's bounce entries and direct transfer, kept as the bake
        # made them; every move bounces the whole group again (a bounce reads every row).
        entries, direct = done.kept.entries, done.kept.direct
        self._hits = entries is not None and direct is not None
        if self._hits and not np.array_equal(done.active, np.arange(len(np.asarray(group.positions)))):
            raise ValueError("a bake with bounces is followed when it bakes every receiver, in order")
        self._entries: bounce.Entries | None = None
        self.direct: np.ndarray | None = None
        if entries is not None and direct is not None:
            self._entries = (entries[0].copy(), entries[1].copy(), entries[2].copy())
            self.direct = direct.copy()
        self.bounced = None if done.result.bounced is None else done.result.bounced.copy()
        self.bounces, self.light_bounce = done.result.bounces, done.result.light_bounce
        # Its own copies of what it brings up to date: the caller's arrays stay as given.
        checked = done.group
        checked.positions = np.array(checked.positions, dtype=np.float64)
        if group.surface is None:
            checked.surface_positions = checked.positions
        checked.normals, checked.valid = checked.normals.copy(), checked.valid.copy()
        # The group as given (a re-bake checks it again: unit normals normalised twice
        # would round otherwise); the bake keeps it as checked (the rays it traces).
        self._positions = np.array(group.positions, dtype=np.float64)  # (V, 3) world receivers, as given
        self._normals = np.array(group.normals, dtype=np.float64)  # (V, 3), as given
        self._surface = group.surface
        # The triangles rays meet on the members: theirs, or the surface's the receivers sample
        surface_p = self._positions if group.surface is None else \
            np.array(group.surface.positions, dtype=np.float64).reshape(-1, 3)
        self._triangles = np.asarray(group.triangles if group.surface is None else group.surface.triangles,
                                     dtype=np.int64).reshape(-1, 3)
        self.members = _checked_members(members, len(surface_p), self._triangles)
        _checked_receivers(self.members, len(self._positions), group.surface is not None)
        self._given = dataclasses.replace(group, positions=self._positions, normals=self._normals,
                                          occluder_positions=None, occluder_triangles=None)
        # Everything rays meet: the members' vertices and triangles, then the occluders'
        # (as the bake's scene numbers them); each part's vertices and triangles in it.
        occ_p = np.zeros((0, 3)) if group.occluder_triangles is None else \
            np.asarray(group.occluder_positions, dtype=np.float64).reshape(-1, 3)
        occ_t = np.zeros((0, 3), dtype=np.int64) if group.occluder_triangles is None else \
            np.asarray(group.occluder_triangles, dtype=np.int64).reshape(-1, 3)
        self.occluders = _checked_members(occluders or [], len(occ_p), occ_t, "occluder")
        self._everywhere = np.concatenate([surface_p, occ_p])  # (P + Vo, 3) world
        self._all_triangles = np.concatenate([self._triangles, occ_t + len(surface_p)])
        self._parts = [(m.vertex_rows, m.triangle_rows) for m in self.members] + [
            (_shifted(o.vertex_rows, len(surface_p)), _shifted(o.triangle_rows, len(self._triangles)))
            for o in self.occluders]
        self.frame = raytrace.frame_of(self._everywhere)  # the bake's; every later scene shares it
        self.active = done.active
        self.transfer = done.result.transfer.copy()
        # Each row's face planes: which bake's (a list of ``FacePlanes`` or None, the
        # first bake's first), and its row there (-1: none).
        self._plane_sources: list[faceplanes.FacePlanes | None] = [done.planes]
        self._plane_owner = np.zeros(self.active.size, dtype=np.int64)
        self._plane_local = np.arange(self.active.size)
        self._row_of = np.full(len(self._positions), -1, dtype=np.int64)
        self._row_of[self.active] = np.arange(self.active.size)
        self._shared = visibility.SharedSet(s.rays, s.order)
        self._probe = done._probe_rays()  # AUTO's probe: its first rays
        self._still: tuple[frozenset[int], raytrace.RayScene] | None = None
        # The last moving members, and the flat ids (row * rays + ray) of the other rows'
        # traced rays that meet them where they stand: the next move of the same ones
        # knows where they stood without tracing it.
        self._met: tuple[frozenset[int], np.ndarray] | None = None
        # Each active row's ray frame and origin, as the bake makes them (float32)
        self._frames = np.zeros((self.active.size, 3, 3), dtype=np.float32)
        self._origins = np.zeros((self.active.size, 3), dtype=np.float32)
        self._place_rows(np.arange(self.active.size))

    @classmethod
    def baked(cls, group: bake.Group, members: list[Member], settings: bake.Settings,
              occluders: list[Member] | None = None) -> Follow:
        """Bake ``group`` and follow it."""
        _refused(group)
        meets = group if group.surface is None else group.surface
        _checked_members(members, len(np.asarray(meets.positions).reshape(-1, 3)),
                         np.asarray(meets.triangles).reshape(-1, 3))
        if settings.effects == "UNSHADOWED":
            raise ValueError("moves are followed for bakes with shadows (AUTO, SHADOWED or INTERREFLECTED), "
                             "not UNSHADOWED")
        done = bake.Bake(group, settings, keep=True)
        done.run()
        return cls(done, group, members, occluders)

    def _place_rows(self, rows: np.ndarray) -> None:
        """The ray frames and origins of active ``rows`` as the group stands."""
        g, s = self._bake.group, self.settings
        v = self.active[rows]
        self._frames[rows] = sampling.frames(g.normals[v], sampling.spin_angles(s.seed, g.vertex_ids[v]))
        self._origins[rows] = raytrace.origins_in(self.frame, g.positions[v], g.normals[v])

    def close(self) -> None:
        if self._still is not None:
            self._still[1].close()

    # ------------------------------------------------------------------ moves

    def move(self, moved: dict[int, tuple]) -> Moved:
        """Members (and occluders, as parts ``len(members) + j``) moved: ``{part: (world
        positions (n, 3), unit normals (n, 3); an occluder's normals None)}`` as they
        stand now; in a group whose receivers sample a surface, a member's ``(surface
        positions (n, 3), receiver positions (r, 3), receiver unit normals (r, 3))``.
        Brings every row up to date; returns what it did."""
        start = time.perf_counter()
        placed = {m: self._checked_place(m, *place) for m, place in moved.items()}
        if not placed:
            return Moved(np.zeros(0, dtype=np.int64), 0, 0, 0.0)
        moving = frozenset(placed)
        known = self._met is not None and self._met[0] == moving  # where they stood: the rays that met them
        before = None if known else self._members_scene(moving, self._everywhere)
        positions, normals, everywhere = self._positions.copy(), self._normals.copy(), self._everywhere.copy()
        for m, (p, rp, rn) in placed.items():
            everywhere[self._parts[m][0]] = p
            if rp is not None:
                rows = self.members[m].receiver_rows
                positions[rows], normals[rows] = rp, rn
        after = self._members_scene(moving, everywhere)
        still = self._still_scene(moving, everywhere)
        try:
            spheres = [_bounding_sphere(points[self._parts[m][0]])
                       for m in placed for points in (self._everywhere, everywhere)]
            changed, tested, traced, touched = self._changed_rays(moving, spheres, before, after, still)
            self._positions, self._normals, self._everywhere = positions, normals, everywhere
            self._given = dataclasses.replace(self._given, positions=positions, normals=normals)
            self._check_rows(moving)
            self._place_rows(self._member_rows(moving))
            if self._hits:
                redone = self._bounced_move(np.union1d(self._member_rows(moving), touched), moving, still, after)
            else:
                redone = self._shadowed_move(changed, moving, still, after)
        finally:
            if before is not None:
                before.close()
            after.close()
        return Moved(redone, tested, traced, time.perf_counter() - start)

    def _shadowed_move(self, changed: tuple, moving: frozenset[int], still: raytrace.RayScene,
                       moved: raytrace.RayScene) -> np.ndarray:
        """Without bounces: each changed ray's row sums brought up to date, the moved
        members' rows and AUTO's changed verdicts baked again; returns the rows changed."""
        verdicts = self._apply(changed)
        if verdicts.size:  # rows whose traced rays change: what met them is not known
            self._met = None
        again = np.union1d(self._member_rows(moving), verdicts)
        if again.size:
            self._rebake(again, moving, still, moved)
        turned = np.setdiff1d(np.unique(changed[0]), again)
        if turned.size:
            self.transfer[turned] = self._bake.rows_transfer(self.kept, turned, self.result.channels, still.map)
        return np.union1d(again, turned)

    def _bounced_move(self, again: np.ndarray, moving: frozenset[int], still: raytrace.RayScene,
                      moved: raytrace.RayScene) -> np.ndarray:
        """With bounces: the rows ``again`` (the moved members', and those a ray of which
        met them before or after: its closest hit may have changed) baked again whole
        with their hits, then the whole group bounced again as the bake bounces it;
        returns the rows whose transfer changed."""
        if again.size:
            was = self.kept.traced[again].copy()
            self._rebake(again, moving, still, moved)
            if np.any(self.kept.traced[again] != was):  # AUTO traced other rays: what met them is not known
                self._met = None
        assert self._entries is not None and self.direct is not None  # with bounces
        transport = bounce.Transport(self.active.size, [self._entries])
        total, bounces, _, _ = self._bake._bounce(transport, self.direct, self.result.channels, still.map)
        before = self.transfer
        self.transfer, self.bounces = total, bounces
        self.bounced = total - self.direct if bounces else None
        self.light_bounce = self._bake._light_bounce(transport, bounces, None)
        return np.flatnonzero(np.any((total != before).reshape(len(total), -1), axis=1))

    def _check_rows(self, moving: frozenset[int]) -> None:
        """The checked group (the bake's) brought to the moved members' vertices, as a
        bake checks them (``bake.checked_normals``, vertex by vertex)."""
        g, given = self._bake.group, self._given.valid
        for m in moving & set(range(len(self.members))):
            rows = self.members[m].receiver_rows
            g.positions[rows] = self._positions[rows]
            g.normals[rows], g.valid[rows] = bake.checked_normals(
                self._positions[rows], self._normals[rows], None if given is None else np.asarray(given)[rows])

    def _checked_place(self, m: int, positions: npt.ArrayLike, *receivers: npt.ArrayLike | None
                       ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """(surface positions, receiver positions, receiver normals; None for an
        occluder) of part ``m`` moved, checked."""
        if not 0 <= m < len(self._parts):
            raise ValueError(f"no member {m}: the group has {len(self.members)} and {len(self.occluders)} "
                             "occluder(s)")
        rows = self._parts[m][0]
        count = rows.stop - rows.start
        p = np.asarray(positions, dtype=np.float64)
        if m >= len(self.members):
            if p.shape != (count, 3):
                raise ValueError(f"occluder {m - len(self.members)} has {count} vertices: its positions must be "
                                 f"({count}, 3), got {p.shape}")
            return p, None, None
        if self._surface is None:
            n = np.asarray(receivers[0], dtype=np.float64)
            if p.shape != (count, 3) or n.shape != (count, 3):
                raise ValueError(f"member {m} has {count} vertices: positions and normals must be ({count}, 3), "
                                 f"got {p.shape} and {n.shape}")
            return p, p, n
        r = self.members[m].receiver_rows
        rp, rn = (np.asarray(a, dtype=np.float64) for a in receivers)
        if p.shape != (count, 3) or rp.shape != (r.stop - r.start, 3) or rn.shape != rp.shape:
            raise ValueError(f"member {m} has {count} surface vertices and {r.stop - r.start} receivers: give "
                             f"(surface positions, receiver positions, receiver normals) of those shapes, got "
                             f"{p.shape}, {rp.shape} and {rn.shape}")
        return p, rp, rn

    def _member_rows(self, moving: frozenset[int]) -> np.ndarray:
        """The active rows of the ``moving`` members."""
        mask = np.zeros(len(self._positions), dtype=bool)
        for m in moving:
            if m < len(self.members):
                mask[self.members[m].receiver_rows] = True
        rows = self._row_of[mask]
        return rows[rows >= 0]

    def _moving_triangles(self, moving: frozenset[int]) -> np.ndarray:
        """(F + Fo,) bool: the ``moving`` parts' triangles among everything rays meet."""
        keep = np.zeros(len(self._all_triangles), dtype=bool)
        for m in moving:
            keep[self._parts[m][1]] = True
        return keep

    def _triangles_of(self, moving: frozenset[int], inside: bool) -> np.ndarray:
        keep = self._moving_triangles(moving)
        return self._all_triangles[keep if inside else ~keep]

    def _members_scene(self, moving: frozenset[int], positions: np.ndarray) -> raytrace.RayScene:
        """The ``moving`` parts' triangles at ``positions`` (everything rays meet), in the
        bake's frame (their own vertices only: the scene takes in no other)."""
        mask = np.zeros(len(positions), dtype=bool)
        for m in moving:
            mask[self._parts[m][0]] = True
        index = np.cumsum(mask) - 1
        return raytrace.RayScene(positions[mask], index[self._triangles_of(moving, True)],
                                 threads=self.settings.threads, frame=self.frame)

    def _still_scene(self, moving: frozenset[int], positions: np.ndarray) -> raytrace.RayScene:
        """Every member and occluder but ``moving``, as it stands, in the bake's frame; kept while the
        same members move (no other can have moved meanwhile: it would be in ``moving``)."""
        if self._still is not None and self._still[0] == moving:
            return self._still[1]
        if self._still is not None:
            self._still[1].close()
            self._still = None  # closed: never handed out again, even if the next build fails
        scene = raytrace.RayScene(positions, self._triangles_of(moving, False), threads=self.settings.threads,
                                  frame=self.frame)
        self._still = (moving, scene)
        return scene

    # --------------------------------------------------------- what can change

    def _changed_rays(self, moving: frozenset[int], spheres: list, before: raytrace.RayScene | None,
                      after: raytrace.RayScene, still: raytrace.RayScene) -> tuple[tuple, int, int, np.ndarray]:
        """((rows, rays, +1 newly blocked / -1 newly open), rays tested, rays traced, the
        rows a ray of which meets the moving members before or after) of the still
        members' rows: of each row's traced rays, those through a sphere are
        traced against the moving members before and after (before: known, when the
        same members moved last, from the rays that met them then); where the answers
        differ, against what stood still too (a ray it blocks stays blocked)."""
        s, g, kept = self.settings, self._bake.group, self.kept
        mask = np.ones(self.active.size, dtype=bool)
        mask[self._member_rows(moving)] = False
        rows = np.flatnonzero(mask & g.valid[self.active])
        step = max(1, _RAYS_PER_TEST // s.rays)
        blocks = [rows[lo:lo + step] for lo in range(0, rows.size, step)]
        centre, scale = self.frame
        normalised = [((c - centre) / scale, r / scale) for c, r in spheres]
        met = self._met[1] if self._met is not None and self._met[0] == moving else None

        def one(block: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray, np.ndarray]:
            origins, frames_v = self._origins[block], self._frames[block]
            traced = np.arange(s.rays)[None, :] < kept.traced[block][:, None]
            near = [np.zeros((block.size, s.rays), dtype=bool) for _ in range(2)]  # towards before, after
            for i, (c, r) in enumerate(normalised):
                if i % 2 or met is None:
                    near[i % 2] |= _towards_sphere(origins, frames_v, self._shared.local, c, r)
            if met is not None:  # the rays that met them where they stood
                flat = met[(met >= block[0] * s.rays) & (met < (block[-1] + 1) * s.rays)]
                at = np.searchsorted(block, flat // s.rays)
                keep = (at < block.size) & (block[np.minimum(at, block.size - 1)] == flat // s.rays)
                near[0][at[keep], flat[keep] % s.rays] = True
            row, ray = np.nonzero((near[0] | near[1]) & traced)
            o, d = origins[row], sampling.paired_directions(frames_v[row], self._shared.local32[ray])
            count = 0
            answers = []
            for scene, towards in zip((None if met is not None else before, after), near, strict=True):
                ask = np.flatnonzero(towards[row, ray])
                hit = np.zeros(row.size, dtype=bool)
                if scene is None:
                    hit[ask] = True  # known to meet them
                else:
                    hit[ask] = scene.occluded(o[ask], d[ask])
                    count += ask.size
                answers.append(hit)
            was, now = answers
            meeting = block[row[now]] * s.rays + ray[now]
            flip = np.flatnonzero(was != now)
            count += flip.size
            flip = flip[~still.occluded(o[flip], d[flip])]
            return block[row[flip]], ray[flip], np.where(now[flip], 1, -1), count, meeting, block[row[was | now]]

        found = still.map(one, blocks) if blocks else []
        empty = np.zeros(0, dtype=np.int64)
        changed = tuple(np.concatenate([f[i] for f in found]) if found else empty for i in range(3))
        self._met = (moving, np.sort(np.concatenate([f[4] for f in found])) if found else empty)
        touched = np.unique(np.concatenate([f[5] for f in found])) if found else empty
        return changed, rows.size * s.rays, int(sum(f[3] for f in found)), touched

    def _apply(self, changed: tuple) -> np.ndarray:
        """Add each changed ray's basis values to its row's sums (weighted by the face
        planes it clears), count AUTO's probe; returns the rows AUTO must bake again:
        a locally convex row whose probe changes its verdict (all open: the probe alone;
        one blocked: every ray)."""
        rows, rays, sign = changed
        kept = self.kept
        if not rows.size:
            return np.zeros(0, dtype=np.int64)
        weight = sign.astype(np.float64) * self._cleared(rows, rays)
        # Sums of multiples of 2^-32: exact in any order (``visibility``), so grouped by row
        order = np.argsort(rows, kind="stable")
        sorted_rows = rows[order]
        starts = np.flatnonzero(np.r_[True, sorted_rows[1:] != sorted_rows[:-1]])
        kept.blocked[sorted_rows[starts]] += np.add.reduceat(
            weight[order][:, None] * self._shared.table[rays[order]], starts, axis=0)
        if kept.probe_blocked is None or kept.convex is None:
            return np.zeros(0, dtype=np.int64)
        probe = rays < self._probe
        was = kept.probe_blocked > 0
        np.add.at(kept.probe_blocked, rows[probe], sign[probe])
        verdict = np.unique(rows)
        return verdict[kept.convex[verdict] & ((kept.probe_blocked[verdict] > 0) != was[verdict])]

    def _cleared(self, rows: np.ndarray, rays: np.ndarray) -> np.ndarray:
        """(N,) float64: the face planes each ray (row, ray) clears, as the bake counts
        them (``faceplanes.clear_counts``: per ray, whatever the batch); 1 at a row
        without planes. Counted ray index by ray index (one height each), only at rows
        that keep planes."""
        out = np.ones(rows.size)
        owners = self._plane_owner[rows]
        for j in np.unique(owners[owners >= 0]):
            planes = self._plane_sources[j]
            if planes is None:
                continue
            pick = np.flatnonzero(owners == j)
            pick = pick[planes.faces[self._plane_local[rows[pick]]] > 0]
            if not pick.size:
                continue
            unique, inverse = np.unique(rows[pick], return_inverse=True)
            taken = planes.take(self._plane_local[unique])
            assert taken is not None  # every row here keeps planes
            dirs = sampling.world_directions(self._frames[unique], self._shared.local32)
            out[pick] = faceplanes.clear_counts(dirs, taken, self._shared.local[:, 2])[inverse, rays[pick]]
        return out

    # ----------------------------------------------------------------- re-bake

    def _rebake(self, rows: np.ndarray, moving: frozenset[int], still: raytrace.RayScene,
                moved: raytrace.RayScene) -> None:
        """Bake active ``rows`` alone in the layout now; put them and their sums in.

        The bake takes only those rows' vertices and the triangles at them (their face
        planes, their neighbours for AUTO's local convexity), in the group's order: a
        row's bake reads nothing else (the rays meet the scenes given)."""
        part = self._vertex_part(self.active[rows]) if self._surface is None else \
            self._sampling_part(self.active[rows])
        scene = raytrace.SplitScene(still, moved, moving_offset=len(self._triangles_of(moving, False)))
        again = bake.Bake(part, dataclasses.replace(self.settings, bounces=0), scene=scene, traced=True, keep=True,
                          channels=self.result.channels, hits=self._hits,
                          receivers=self._scene_receivers(moving) if self._hits else None)
        (self.direct if self.direct is not None else self.transfer)[rows] = again.run().transfer
        self._splice(rows, again)

    def _vertex_part(self, vertices: np.ndarray) -> bake.Group:
        """The group's ``vertices`` alone, with the triangles at them and their corners."""
        at = np.zeros(len(self._positions), dtype=bool)
        at[vertices] = True
        ring = self._triangles[at[self._triangles].any(axis=1)]
        keep = at.copy()
        keep[ring.ravel()] = True
        index = np.cumsum(keep) - 1
        albedo = np.asarray(self._given.albedo, dtype=np.float64)
        return dataclasses.replace(
            self._given, positions=self._positions[keep], normals=self._normals[keep], triangles=index[ring],
            albedo=albedo if albedo.ndim == 0 else albedo[keep],
            valid=None if self._given.valid is None else np.asarray(self._given.valid)[keep],
            vertex_ids=self._bake.group.vertex_ids[keep], active=index[vertices])

    def _sampling_part(self, rows: np.ndarray) -> bake.Group:
        """The receivers ``rows`` of a group sampling a surface alone, on the surface as
        it stands, each shaded on its own faces (its face planes) as in the bake."""
        surface = self._surface
        assert surface is not None
        faces = None
        if surface.faces is not None:
            offsets, every = (np.asarray(a, dtype=np.int64) for a in surface.faces)
            counts = offsets[rows + 1] - offsets[rows]
            starts = np.repeat(offsets[rows] - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
            faces = (np.concatenate([[0], np.cumsum(counts)]), every[np.arange(int(counts.sum())) + starts])
        points = len(self._everywhere) - sum(o.vertices for o in self.occluders)
        albedo = np.asarray(self._given.albedo, dtype=np.float64)
        return dataclasses.replace(
            self._given, positions=self._positions[rows], normals=self._normals[rows], triangles=np.zeros((0, 3), int),
            albedo=albedo if albedo.ndim == 0 else albedo[rows],
            valid=None if self._given.valid is None else np.asarray(self._given.valid)[rows],
            vertex_ids=self._bake.group.vertex_ids[rows], active=None,
            surface=bake.Surface(self._everywhere[:points], self._triangles, surface.gather, None, faces))

    def _scene_receivers(self, moving: frozenset[int]) -> bounce.Receivers:
        """Everything rays meet as the split scene numbers it (what stood still, then the
        ``moving`` parts'), the normals as a bake takes them (in the tracer's frame), the
        occluders' triangles marked: a hit's columns are then the group's vertices, and a
        hit on an occluder returns no light, as in a bake of it."""
        inside = self._moving_triangles(moving)
        order = np.concatenate([np.flatnonzero(~inside), np.flatnonzero(inside)])
        triangles = self._all_triangles[order]
        centre, scale = self.frame
        normals = geometry.triangle_normals((self._everywhere - centre) / scale, triangles)
        gather = None
        if self._surface is not None:
            sampled = self._surface.gather

            def gather(faces: np.ndarray, bary: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                return sampled(order[faces], bary)  # the surface's own numbering
        return bounce.Receivers(triangles, sh.lengths_and_units(normals)[1], self.settings.rays, gather,
                                occluding=order >= len(self._triangles))

    def _splice(self, rows: np.ndarray, again: bake.Bake) -> None:
        """The re-baked ``rows``' sums, probe and face planes into what is kept."""
        kept, new = self.kept, again.kept
        if new is None:  # nothing traced (no valid row): nothing blocked, no planes, no hits
            kept.blocked[rows], kept.traced[rows] = 0.0, 0
            self._plane_owner[rows] = -1
            if self._entries is not None:
                empty = np.zeros(0, dtype=np.int64)
                self._entries = _spliced(self._entries, rows, (empty, empty, empty), self.active.size)
            return
        kept.blocked[rows], kept.traced[rows] = new.blocked, new.traced
        if self._entries is not None and new.entries is not None:
            self._entries = _spliced(self._entries, rows, new.entries, self.active.size)
        if kept.probe_blocked is not None and new.probe_blocked is not None and kept.convex is not None:
            kept.probe_blocked[rows], kept.convex[rows] = new.probe_blocked, new.convex
        if new.factor is not None and kept.factor is None:  # planes where the first bake had none
            kept.factor, kept.below = np.ones(self.active.size), np.zeros_like(kept.blocked)
        if kept.factor is not None and kept.below is not None:
            # no planes at these rows: the blocked sums as they are (times 1, plus 0)
            kept.factor[rows] = 1.0 if new.factor is None else new.factor
            kept.below[rows] = 0.0 if new.below is None else new.below
        self._plane_sources.append(again.planes)
        self._plane_owner[rows] = len(self._plane_sources) - 1
        self._plane_local[rows] = np.arange(rows.size)


def _spliced(entries: bounce.Entries, rows: np.ndarray, new: bounce.Entries, count: int) -> bounce.Entries:
    """Bounce entries (rows increasing) with those of ``rows`` replaced by ``new`` (rows
    indexing ``rows``, increasing): each row's entries stay in their order."""
    drop = np.zeros(count, dtype=bool)
    drop[rows] = True
    keep = ~drop[entries[0]]
    old = [a[keep] for a in entries]
    new_rows = rows[new[0]]
    at = np.searchsorted(old[0], new_rows)
    return (np.insert(old[0], at, new_rows), np.insert(old[1], at, new[1]), np.insert(old[2], at, new[2]))


def _checked_members(members: list[Member], vertices: int, triangles: np.ndarray,
                     what: str = "member") -> list[Member]:
    """The members (or occluders, ``what``), checked to cover the group's ``vertices``
    and ``triangles`` (its occluders') in order, each one's triangles indexing its own
    vertices."""
    vertex, triangle = 0, 0
    for i, m in enumerate(members):
        if m.first_vertex != vertex or m.first_triangle != triangle or m.vertices < 0 or m.triangles < 0:
            raise ValueError(f"{what} {i} must start at vertex {vertex} and triangle {triangle}")
        t = triangles[m.triangle_rows]
        if t.size and (t.min() < m.first_vertex or t.max() >= m.first_vertex + m.vertices):
            raise ValueError(f"{what} {i}'s triangles index vertices of another {what}")
        vertex, triangle = vertex + m.vertices, triangle + m.triangles
    if vertex != vertices or triangle != len(triangles):
        raise ValueError(f"the {what}s cover {vertex} vertices and {triangle} triangles; the group has "
                         f"{vertices} and {len(triangles)}")
    return list(members)


def _refused(group: bake.Group) -> None:
    """ValueError when moves of ``group`` cannot be followed: receivers interpolated from
    their neighbours (adaptive texels) trace no rays of their own to bring up to date."""
    if group.surface is not None and group.surface.refine is not None:
        raise ValueError("moves are followed where every receiver is traced: texels interpolated from their "
                         "neighbours (refine) are not")


def _checked_receivers(members: list[Member], rows: int, sampling: bool) -> None:
    """The members' receivers cover the group's ``rows`` in order: their vertices' own
    (a group of vertex receivers), or as each member names them (``sampling``)."""
    if not sampling:
        if any(m.rows >= 0 for m in members):
            raise ValueError("a group of vertex receivers: its members' receivers are their vertices (rows -1)")
        return
    row = 0
    for i, m in enumerate(members):
        if m.rows < 0 or m.first_row != row:
            raise ValueError(f"member {i} must name its receivers, starting at row {row}")
        row += m.rows
    if row != rows:
        raise ValueError(f"the members' receivers cover {row} rows; the group has {rows}")


def _shifted(rows: slice, by: int) -> slice:
    return slice(rows.start + by, rows.stop + by)


def _bounding_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre, radius) of a sphere holding every finite point (world units)."""
    finite = points[np.all(np.isfinite(points), axis=1)]
    if not finite.size:
        return np.zeros(3), 0.0
    centre = (finite.min(axis=0) + finite.max(axis=0)) / 2.0
    return centre, float(np.sqrt(((finite - centre) ** 2).sum(axis=1).max()))


def _towards_sphere(origins: np.ndarray, frames_v: np.ndarray, local: np.ndarray, centre: np.ndarray,
                    radius: float) -> np.ndarray:
    """(B, R) bool: the rays (origins (B, 3), vertex frames (B, 3, 3), the shared set
    ``local`` (R, 3); normalised frame) whose line ahead passes within ``radius`` of
    ``centre``: within the cone the sphere fills seen from the origin. Tested in each
    vertex's own frame (the centre's direction turned back once per vertex, then one
    product with the shared set, in float32), so no direction is built; generous by 1e-4
    in the cone's cosine and a millionth of the radius, far beyond the float32 rounding
    of this test and of the directions the bake traces, so a ray that meets what the
    sphere holds always passes."""
    to = centre[None, :] - origins.astype(np.float64)  # (B, 3)
    distance = np.sqrt((to ** 2).sum(axis=1))
    reach = radius * (1.0 + 1e-6) + 1e-6
    inside = distance <= reach
    safe = np.where(inside, 1.0, distance)
    towards = np.einsum("bji,bj->bi", frames_v, (to / safe[:, None]).astype(np.float32))  # F^T u
    cone = (np.sqrt(np.maximum(1.0 - (reach / safe) ** 2, 0.0)) - 1e-4).astype(np.float32)
    return inside[:, None] | (towards @ local.astype(np.float32).T >= cone[:, None])
