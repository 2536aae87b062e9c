"""The bake of a mesh at several shapes: which shapes (each shape key alone, with
in-betweens where a key turns the surface far, and keys that shade each other together;
or frames of an animation), reading the
selection in each, running the bakes one after another, and writing every shape's
arrays beside the first's.

The operator reads the selection once per shape into a plan (``_Plan`` in
``bake_operator``); each plan gets ``posed`` (the objects, by index, whose shape it
gives) and ``sample`` (a key plan: ((key index, value), ...); a frame plan: the frame). The
first plan is the basis (keys) or the first frame, and its arrays are written as a
one-shape bake's are; the others after it (``mesh_io.write_shape``).
"""

import itertools

import numpy as np

from ..prt import bake, inbetweens, joint, sh, shapes
from .data import corners, mesh_io, shape_keys
from .live import relight as live

MAX_TURN = 30.0  # degrees of a key's turn of the normals one baked shape spans; more gets in-betweens
MAX_STEPS = 6  # shapes baked per key at most
TURN_SLACK = 1.0  # degrees: a key turning 30.4 deg (a 30 deg fold, rounded) needs no in-between
JOINT_SHADING = 0.05  # sky fraction two keys' sum may miss (95th percentile) before they are baked together
MAX_TOGETHER = 36  # shapes of keys baked together a mesh may add
MAX_PAIRS = 28  # pairs of a mesh's keys measured for shading each other (all of 8 keys'), the nearest first
MAX_TURN_TOGETHER = 22.5  # ... for keys baked together: the two parts turn against each other by twice this a cell


class Chain:
    """The bakes of several groups (one per shape), one after another, as one job: its
    steps' progress runs over all of them; ``results`` in order. ``keep``: the first
    bake keeps its sums (``prt.bake.Kept``) and stays as ``first``, to follow moves."""

    def __init__(self, groups, settings, keep: bool = False):
        self.groups, self.settings, self.keep = groups, settings, keep
        self.results: list = []
        self.first = None
        self.rays_traced, self.ray_seconds = 0, 0.0

    def steps(self):
        for i, group in enumerate(self.groups):
            job = bake.Bake(group, self.settings, keep=self.keep and i == 0)
            if self.keep and i == 0:
                self.first = job
            rays, seconds = self.rays_traced, self.ray_seconds
            for fraction in job.steps():
                self.rays_traced, self.ray_seconds = rays + job.rays_traced, seconds + job.ray_seconds
                yield (i + fraction) / len(self.groups)
            self.rays_traced, self.ray_seconds = rays + job.rays_traced, seconds + job.ray_seconds
            self.results.append(job.result)


# ------------------------------------------------------------------- which shapes

def key_plans(context, read, objects, keyed) -> tuple[list, list]:
    """Plans for ``keyed`` objects' shape keys: the basis (every keyed object at its
    basis), each key alone at 1, in-betweens where a key turns far, and keys that shade
    each other baked together, with in-betweens closer for them; ``read()`` reads the
    selection as shown into (plan, notes). Returns (plans, the first plan's notes and
    what was chosen, in words)."""
    poses = [(-1, ())] + [(objects.index(o), ((k, 1.0),)) for o in keyed
                          for k in range(1, len(shape_keys.key_blocks(o.data)))]
    plans, notes = _posed_plans(context, read, objects, keyed, poses)
    paths = {(p.posed[0], p.sample[0][0]): _path(plans[0], p) for p in plans[1:]}
    turns = {k: float(path[1][-1]) for k, path in paths.items()}
    steps = {k: _steps(t, MAX_TURN) for k, t in turns.items()}

    def read_between(counts: dict) -> dict:
        """{key: its in-betweens' plans} for ``counts`` ({key: shapes}), read in one pass."""
        poses = [pose for k, n in counts.items() for pose in _between_poses(k, n, paths[k])]
        read_plans = _posed_plans(context, read, objects, keyed, poses)[0]
        return {k: [p for p in read_plans if (p.posed[0], p.sample[0][0]) == k] for k in counts}
    between = read_between(steps)
    pairs, unmeasured = shading_pairs(plans[0], plans[1:] + [p for more in between.values() for p in more])
    closer = {(i, k): _steps(turns[i, k], MAX_TURN_TOGETHER) for i, a, b, _ in pairs for k in (a, b)}
    closer = {k: n for k, n in closer.items() if n > steps[k]}
    if closer:  # the pairs' grids finer: measured again on them, for the way each blends
        steps.update(closer)
        between.update(read_between(closer))
        alone = plans[1:] + [p for more in between.values() for p in more]
        pairs = shading_pairs(plans[0], alone, only={q[:3] for q in pairs})[0]
    plans += [p for more in between.values() for p in more]
    paired, joint_words, diagonals = together(plans, pairs)
    plans += _posed_plans(context, read, objects, keyed, paired)[0]
    plans[1:] = sorted(plans[1:], key=lambda p: (p.posed, len(p.sample), p.sample))
    plans[0].posed = tuple(sorted({i for p in plans[1:] for i in p.posed}))
    plans[0].diagonals = diagonals
    words = [_between_words(plans[0], k, turns[k], between[k], k in closer) for k, n in steps.items() if n > 1]
    return plans, notes + words + joint_words + unmeasured


def key_rows(context, keyed) -> dict:
    """{object name: its rows (``corners.Common.rows``: every shape of a bake keeps one set,
    a row per vertex and normal it has in any of them)} of the ``keyed`` objects, over the
    basis and each key alone at 1 (an in-between's normals lie between them)."""
    poses = {o: [(0, 0.0)] + [(k, 1.0) for k in range(1, len(shape_keys.key_blocks(o.data)))] for o in keyed}
    accumulated = {o.name: corners.Common(o.data) for o in keyed}
    with live.paused():
        try:
            for step in range(max((len(p) for p in poses.values()), default=0)):
                posed = {o: p[step] for o, p in poses.items() if step < len(p)}
                with shape_keys.posed(posed):
                    context.view_layer.update()
                    _add_shown(context, posed, accumulated)
        finally:
            context.view_layer.update()  # the keys as they were
    return {name: common.rows() for name, common in accumulated.items()}


def frame_rows(context, objects, frames) -> dict:
    """{object name: its rows (``corners.Common.rows``)} of ``objects`` over the ``frames``;
    the scene's frame put back after."""
    scene = context.scene
    was = (scene.frame_current, scene.frame_subframe)
    accumulated = {o.name: corners.Common(o.data) for o in objects}
    with live.paused():
        try:
            for frame in frames:
                scene.frame_set(frame)
                _add_shown(context, objects, accumulated)
        finally:
            scene.frame_set(was[0], subframe=was[1])
    return {name: common.rows() for name, common in accumulated.items()}


def _add_shown(context, objects, accumulated) -> None:
    """Each object's surface shown now into its ``corners.Common``."""
    depsgraph = context.evaluated_depsgraph_get()
    for obj in objects:
        evaluated = obj.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        try:
            accumulated[obj.name].add(mesh, mesh_io.corner_vertices(mesh))
        finally:
            evaluated.to_mesh_clear()


def _posed_plans(context, read, objects, keyed, poses) -> tuple[list, list]:
    """A plan per pose (object index, ((key index, value), ...): those keys at those
    values on that object, its other keys and every other keyed object at the basis;
    index -1: all at their basis), and the first one's notes. A plan's ``sample`` is
    the pose's ((key, value), ...) as Blender holds the values."""
    plans, notes = [], []
    if not poses:
        return plans, notes
    with live.paused():
        try:
            for index, keys in poses:
                pose = {o: (0, 0.0) for o in keyed}
                if index >= 0:
                    pose[objects[index]] = keys
                with shape_keys.posed(pose) as held:
                    context.view_layer.update()
                    plan, more = read()
                plan.posed = (index,) if index >= 0 else ()
                plan.sample = tuple((k, held[objects[index]][k]) for k, _ in keys) if index >= 0 else None
                plans.append(plan)
                notes += more if len(plans) == 1 else []
        finally:
            context.view_layer.update()  # the keys as they were, before the live relight wakes
    return plans, notes


def _path(basis_plan, plan) -> tuple:
    """(values, the path's turn up to each, degrees) of the key of ``plan`` (alone at 1)
    from its object's basis (``prt.inbetweens.path_turn`` on the surfaces shown); where
    the key's triangles differ from the basis's (a modifier that changes the topology),
    the turn of the normals from the basis to the key (99th percentile), as a straight
    path."""
    index = plan.posed[0]
    basis, keyed = basis_plan.geoms[index], plan.geoms[index]
    if len(basis.positions) == len(keyed.positions) and np.array_equal(basis.triangles, keyed.triangles):
        return inbetweens.path_turn(basis.positions, keyed.positions, basis.triangles)
    usable = basis.valid[basis.rows] & keyed.valid[keyed.rows]
    cosine = np.einsum("vi,vi->v", basis.normals[basis.rows][usable], keyed.normals[keyed.rows][usable])
    turn = float(np.degrees(np.percentile(np.arccos(np.clip(cosine, -1.0, 1.0)), 99))) if cosine.size else 0.0
    return np.array([0.0, 1.0]), np.array([0.0, turn])


def _steps(turn: float, max_turn: float) -> int:
    """Shapes a key turning the surface by ``turn`` degrees is baked at: one per
    ``max_turn`` of it, at most ``MAX_STEPS``."""
    return int(min(MAX_STEPS, max(1, np.ceil((turn - TURN_SLACK) / max_turn))))


def _between_poses(key: tuple, steps: int, path: tuple) -> list:
    """The poses of one key's in-betweens ((object index, key index), ``steps`` shapes
    in all, the last at 1): where its ``path`` has turned by equal parts."""
    index, k = key
    return [(index, ((k, float(v)),)) for v in inbetweens.spaced(*path, steps)] if steps > 1 else []


def _between_words(basis_plan, key: tuple, turn: float, plans: list, closer: bool) -> str:
    index, k = key
    obj = basis_plan.objects[index]
    why = (f"a shape per {MAX_TURN_TOGETHER:.1f} deg of turn: it is baked together with another key" if closer else
           f"a shape per {MAX_TURN:.0f} deg of turn")
    values = ", ".join(f"{p.sample[0][1]:.2f}" for p in plans)
    return (f"{obj.name}: '{shape_keys.key_blocks(obj.data)[k].name}' turns the surface by up to {turn:.0f} deg: "
            f"baked at {values} too, where it has turned by equal parts ({why})")


def shading_pairs(basis_plan, alone_plans, only=None) -> tuple[list, list]:
    """([(object index, key a, key b, ``prt.joint.PairMeasure``)] of each object's keys
    (baked alone in ``alone_plans``) whose motions shade each other: the sky the sum of
    their parts misses over their grid at least ``JOINT_SHADING`` (95th percentile),
    the most shading first; and words for pairs left unmeasured). Pairs whose moving
    parts are farther apart than either's size are not measured, and of the rest at most
    ``MAX_PAIRS`` per object, the nearest first. With ``only`` ({(object index, key a,
    key b)}, pairs found before), just those are measured (again, on finer grids)."""
    found, words = [], []
    for index in sorted({p.posed[0] for p in alone_plans}):
        if only is not None and not any(q[0] == index for q in only):
            continue
        basis, alone = basis_plan.geoms[index], _alone(alone_plans, index)
        shapes_of = {k: list(v.items()) for k, v in alone.items()}
        if any(len(g.positions) != len(basis.positions) or not np.array_equal(g.triangles, basis.triangles)
               for v in shapes_of.values() for _, g in v):
            continue  # a modifier that changes the topology: nothing to compare vertex by vertex
        p0 = basis.positions
        moved = {k: np.any([np.any(g.positions != p0, axis=1) for _, g in v], axis=0) for k, v in shapes_of.items()}
        near = _near_pairs(p0, shapes_of, moved) if only is None else sorted(q[1:] for q in only if q[0] == index)
        if len(near) > MAX_PAIRS:
            words.append(f"{basis_plan.objects[index].name}: {len(near) - MAX_PAIRS} pairs of its keys were not "
                         f"measured for shading each other ({MAX_PAIRS} were, the nearest first); they blend as "
                         "the sum of each alone")
        skies = joint.Skies(basis.triangles, joint.probe_vertices(np.any(list(moved.values()), axis=0)))
        for a, b in near[:MAX_PAIRS]:
            measured = joint.measure_pair(p0, [((a, v), g.positions) for v, g in shapes_of[a]],
                                          [((b, v), g.positions) for v, g in shapes_of[b]], basis.triangles,
                                          skies.vertices, skies)
            if measured.shading >= JOINT_SHADING:
                found.append((index, a, b, measured))
    return sorted(found, key=lambda m: (m[3].shading, -m[0]), reverse=True), words


def _near_pairs(basis: np.ndarray, shapes_of: dict, moved: dict) -> list:
    """The pairs of keys whose moving parts' boxes (over every sample) are apart by no
    more than the larger box's diagonal, the nearest first."""
    boxes = {}
    for k, samples in shapes_of.items():
        if np.any(moved[k]):
            points = np.concatenate([basis[moved[k]]] + [g.positions[moved[k]] for _, g in samples])
            boxes[k] = (points.min(axis=0), points.max(axis=0))
    pairs = []
    for a, b in itertools.combinations(sorted(boxes), 2):
        (lo_a, hi_a), (lo_b, hi_b) = boxes[a], boxes[b]
        gap = float(np.linalg.norm(np.maximum(0.0, np.maximum(lo_a - hi_b, lo_b - hi_a))))
        if gap <= max(np.linalg.norm(hi_a - lo_a), np.linalg.norm(hi_b - lo_b)):
            pairs.append((gap, a, b))
    return [(a, b) for _, a, b in sorted(pairs)]


def together(plans, pairs) -> tuple[list, list, dict]:
    """The poses of keys to bake together, the words that say why, and how each pair's
    grid is split ({(object index, key a, key b): diagonal}): each pair of
    ``shading_pairs`` gets a shape at every pair of its keys' samples, in order, up to
    ``MAX_TOGETHER`` shapes per object."""
    poses, words, diagonals = [], [], {}
    budget: dict = {}
    for index, a, b, found in pairs:
        alone = _alone(plans[1:], index)
        grid = [((a, va), (b, vb)) for va in alone[a] for vb in alone[b]]
        obj = plans[0].objects[index]
        blocks = shape_keys.key_blocks(obj.data)
        names = f"{obj.name}: '{blocks[a].name}' and '{blocks[b].name}'"
        left = budget.setdefault(index, MAX_TOGETHER)
        if len(grid) > left:
            words.append(f"{names} shade each other ({found.shading:.0%} of the sky their sum misses) but baking "
                         f"them together takes {len(grid)} shapes, over the {MAX_TOGETHER} a mesh may add: "
                         "blended as the sum of each alone")
            continue
        budget[index] = left - len(grid)
        poses += [(index, keys) for keys in grid]
        diagonals[(index, a, b)] = found.diagonal
        follows = "sum" if found.diagonal == "falling" else "difference"
        words.append(f"{names} shade each other ({found.shading:.0%} of the sky their sum misses, 95th "
                     f"percentile): baked together at {len(grid)} shape{'s' if len(grid) > 1 else ''}, blended by "
                     f"the {follows} of their values (that predicts the sky between them within "
                     f"{found.errors[found.diagonal]:.1%}, the other way {_other(found):.1%})")
    return poses, words, diagonals


def _other(found) -> float:
    return found.errors["rising" if found.diagonal == "falling" else "falling"]


def _alone(plans, index) -> dict:
    """{key: {value: geometry}} of each key of object ``index`` baked alone in ``plans``."""
    alone: dict = {}
    for plan in plans:
        if plan.posed == (index,) and len(plan.sample) == 1:
            (key, value), = plan.sample
            alone.setdefault(key, {})[value] = plan.geoms[index]
    return {k: dict(sorted(v.items())) for k, v in alone.items()}


def frames_to_bake(scene, start: int, end: int, step: int) -> list:
    """The frames a ``frame_step`` bake bakes: ``start``, ``start + step``, ... and
    ``end`` (the scene's range when ``end`` < ``start``). ValueError when that is fewer
    than two frames."""
    if end < start:
        start, end = scene.frame_start, scene.frame_end
    frames = list(range(start, end + 1, step))
    if frames and frames[-1] != end:
        frames.append(end)
    if len(frames) < 2:
        raise ValueError(f"Baked frames need at least two frames: frames {start} to {end} every {step} give "
                         f"{len(frames)}; widen the range or lower frame_step")
    return frames


def frame_plans(context, read, frames, framed) -> tuple[list, list]:
    """A plan per frame of ``frames`` (the scene set to it: armatures, keys, every
    animation as Blender evaluates them), each giving the shapes of the objects
    ``framed`` (indices); the scene's frame put back after. Returns (plans, the first
    plan's notes)."""
    scene = context.scene
    was = (scene.frame_current, scene.frame_subframe)
    plans, notes = [], []
    with live.paused():
        try:
            for frame in frames:
                scene.frame_set(frame)
                plan, more = read()
                plan.posed, plan.sample = tuple(framed), frame
                plans.append(plan)
                notes += more if len(plans) == 1 else []
        finally:
            scene.frame_set(was[0], subframe=was[1])
    return plans, notes


def check_memory(plans, order: int, bounced: bool, memory_gib: float) -> None:
    """ValueError when the transfers of every baked shape (held until all are baked,
    then stored) would exceed the memory budget."""
    counts: dict = {}
    for plan in plans[1:]:
        for index in plan.posed:
            counts[index] = counts.get(index, 1) + 1
    parts = 2 if bounced else 1
    vertices = sum(len(plans[0].geoms[i].rows) * shapes_count for i, shapes_count in counts.items())
    need = vertices * order * order * 3 * 4 * parts  # float32, RGB at most
    if need > memory_gib * 2**30:
        raise ValueError(
            f"Baking each shape keeps {sum(counts.values())} transfers ({need / 2**30:.2f} GiB at order {order}, "
            f"RGB{' with bounces' if parts == 2 else ''}), over the memory budget of {memory_gib:.2f} GiB: raise "
            "Memory Budget, lower the order, or bake the shape shown (shape_keys='SHOWN', frame_step=0)")


# -------------------------------------------------------------------- arrays and writes

def _in_frame(geom, result_rows, result):
    """One object's rows of a bake ``result`` in its own frame, float32: (transfer,
    bounced part or None)."""
    transfer = sh.rotate_all(result.transfer[result_rows], geom.rotation.T).astype(np.float32)
    bounced = None
    if result.bounced is not None:
        bounced = sh.rotate_all(result.bounced[result_rows], geom.rotation.T).astype(np.float32)
    return transfer, bounced


def _arrays(geom, transfer, bounced, neighbour) -> list:
    """[transfer, bounced, normals, edges to each vertex's ``neighbour``] of one baked
    shape, in the object's frame, float32."""
    rows = geom.rows
    normals = (geom.normals[rows] @ geom.rotation).astype(np.float32)
    edges = (shapes.edges_to(geom.positions[rows], neighbour) @ geom.rotation).astype(np.float32)
    return [transfer, bounced, normals, edges]


def outputs(plans, results, first) -> dict:
    """Per object baked at several shapes (its index in the group): the arrays of every
    shape, the first plan's (``first``: that object's (transfer, bounced) as written)
    first, all with as many channels and parts as the richest (a grey shape among RGB
    ones made RGB; a shape without bounces given a zero bounced part)."""
    shaped: dict = {}
    for index in plans[0].posed:
        mesh = plans[0].objects[index].data
        neighbour = shapes.neighbours(mesh_io.edge_vertices(mesh), len(mesh.vertices))
        split = plans[0].geoms[index].split
        if split is not None:  # each row's edge to its vertex's neighbour (rows < V: the vertices)
            neighbour = neighbour[split.row_vertex]
        arrays = [_arrays(plans[0].geoms[index], *first[index], neighbour)]
        for plan, result in zip(plans[1:], results[1:], strict=True):
            if index in plan.posed:
                geom = plan.geoms[index]
                arrays.append(_arrays(geom, *_in_frame(geom, plan.picks[index], result), neighbour))
        shaped[index] = _alike(arrays)
    return shaped


def _alike(arrays: list) -> list:
    rgb = any(a[0].ndim == 3 for a in arrays)
    bounced = any(a[1] is not None for a in arrays)
    for a in arrays:
        if rgb and a[0].ndim == 2:
            a[0] = np.repeat(a[0][:, :, None], 3, axis=2)
            a[1] = None if a[1] is None else np.repeat(a[1][:, :, None], 3, axis=2)
        if bounced and a[1] is None:
            a[1] = np.zeros_like(a[0])
    return arrays


def write(obj, arrays, plans, results, index) -> None:
    """Every shape's ``arrays`` of the object ``index`` beside the first's (which the
    one-shape write stored), the record of its shapes, and what its bake record says
    of them: channels, bounces, shadows if any shape's bake traced them."""
    mesh = obj.data
    transfer, bounced = arrays[0][0], arrays[0][1]
    rec = mesh.prt
    if transfer.ndim == 3 and rec.channels == 1 or (bounced is not None and not rec.bounces):
        mesh_io.write_transfer(mesh, transfer, mesh_io.read_vectors(mesh, mesh_io.ALBEDO_ATTRIBUTE), bounced,
                               arrays[0][2], plans[0].geoms[index].split)  # the first shape made as rich as the others
    for j, shape in enumerate(arrays):
        mesh_io.write_shape(mesh, j, *shape)
    own = [(p, r) for p, r in zip(plans, results, strict=True) if index in p.posed]
    rec.channels = 3 if transfer.ndim == 3 else 1
    rec.bounces = max(rec.bounces, 1 if bounced is not None else 0)
    rec.shadowed = rec.shadowed or any(r.shadowed for _, r in own)
    others = sorted({r.effects for _, r in own[1:]} - {rec.effects})
    if others:  # e.g. a flat basis needs no rays, its folded key does
        rec.effects = f"{rec.effects} (the first shape; the others: {', '.join(others)})"
    if isinstance(plans[0].sample, int):
        rec.shapes = shape_keys.frames_record([p.sample for p, _ in own])
    else:
        split = {(a, b): d for (i, a, b), d in plans[0].diagonals.items() if i == index}
        rec.shapes = shape_keys.record(mesh, [p.sample for p, _ in own[1:]], split)


def words(obj, plans, results, index) -> str:
    """The report of one mesh's shapes: how many and how long each took."""
    own = [(p, r) for p, r in zip(plans, results, strict=True) if index in p.posed]
    if isinstance(plans[0].sample, int):
        frames = [p.sample for p, _ in own]
        seconds = sum(r.seconds for _, r in own)
        return (f"{obj.name}: baked {len(frames)} frames ({', '.join(map(str, frames))}) in {seconds:.2f} s; the "
                "light follows the animation between them")
    blocks = shape_keys.key_blocks(obj.data)
    times = [f"{' + '.join(f'{blocks[k].name!r} at {v:.2f}' for k, v in p.sample)} {r.seconds:.2f} s"
             for p, r in own[1:]]
    paired = sum(1 for p, _ in own[1:] if len(p.sample) > 1)
    also = f" ({paired} of keys together)" if paired else ""
    return (f"{obj.name}: baked {len(times) + 1} shapes{also}, the basis ({results[0].seconds:.2f} s), then: "
            f"{', '.join(times)}; the light follows the keys' values live")


def relight(context, objects) -> list:
    """Relight the meshes just baked at several shapes for the shape shown; their problems."""
    with live.paused():
        context.view_layer.update()  # the bake's own writes, spent before the shapes relight
    return live.relight_objects(context.scene, objects)[1]
