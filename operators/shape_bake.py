"""The bake of a mesh at several shapes: which shapes (each shape key alone, with
in-betweens where a key turns the surface far; or frames of an animation), reading the
selection in each, running the bakes one after another, and writing every shape's
arrays beside the first's.

The operator reads the selection once per shape into a plan (``_Plan`` in
``bake_operator``); each plan gets ``posed`` (the objects, by index, whose shape it
gives) and ``sample`` (a key plan: (key index, value); a frame plan: the frame). The
first plan is the basis (keys) or the first frame, and its arrays are written as a
one-shape bake's are; the others after it (``mesh_io.write_shape``).
"""

import numpy as np

from ..prt import bake, sh, shapes
from . import live, mesh_io, shape_keys

MAX_TURN = 30.0  # degrees of a key's turn of the normals one baked shape spans; more gets in-betweens
MAX_STEPS = 6  # shapes baked per key at most
TURN_SLACK = 1.0  # degrees: a key turning 30.4 deg (a 30 deg fold, rounded) needs no in-between


class Chain:
    """The bakes of several groups (one per shape), one after another, as one job: its
    steps' progress runs over all of them; ``results`` in order."""

    def __init__(self, groups, settings):
        self.groups, self.settings = groups, settings
        self.results: list = []
        self.rays_traced, self.ray_seconds = 0, 0.0

    def steps(self):
        for i, group in enumerate(self.groups):
            job = bake.Bake(group, self.settings)
            rays, seconds = self.rays_traced, self.ray_seconds
            for fraction in job.steps():
                self.rays_traced, self.ray_seconds = rays + job.rays_traced, seconds + job.ray_seconds
                yield (i + fraction) / len(self.groups)
            self.rays_traced, self.ray_seconds = rays + job.rays_traced, seconds + job.ray_seconds
            self.results.append(job.result)


# ------------------------------------------------------------------- which shapes

def key_plans(context, read, objects, keyed) -> tuple[list, list]:
    """Plans for ``keyed`` objects' shape keys: the basis (every keyed object at its
    basis), each key alone at 1, then in-betweens where a key turns far; ``read()``
    reads the selection as shown into (plan, notes). Returns (plans, the first plan's
    notes and what was chosen, in words)."""
    poses = [(-1, 0, 0.0)] + [(objects.index(o), k, 1.0) for o in keyed
                              for k in range(1, len(shape_keys.key_blocks(o.data)))]
    plans, notes = _posed_plans(context, read, objects, keyed, poses)
    between, words = in_betweens(plans)
    plans += _posed_plans(context, read, objects, keyed, between)[0]
    plans[1:] = sorted(plans[1:], key=lambda p: (p.posed, p.sample))
    plans[0].posed = tuple(sorted({i for p in plans[1:] for i in p.posed}))
    return plans, notes + words


def _posed_plans(context, read, objects, keyed, poses) -> tuple[list, list]:
    """A plan per pose (object index, key index, value: that key alone at that value on
    that object, every other keyed object at its basis; index -1: all at their basis),
    and the first one's notes."""
    plans, notes = [], []
    with live.paused():
        try:
            for index, key, value in poses:
                pose = {o: (0, 0.0) for o in keyed}
                if index >= 0:
                    pose[objects[index]] = (key, value)
                with shape_keys.posed(pose) as held:
                    context.view_layer.update()
                    plan, more = read()
                plan.posed = (index,) if index >= 0 else ()
                plan.sample = (key, held[objects[index]]) if index >= 0 else None
                plans.append(plan)
                notes += more if len(plans) == 1 else []
        finally:
            context.view_layer.update()  # the keys as they were, before the live relight wakes
    return plans, notes


def in_betweens(plans) -> tuple[list, list]:
    """The poses to bake between the basis and each key at 1 where the key turns the
    surface far: one shape per ``MAX_TURN`` of its normals' turn (99th percentile over
    the vertices), at most ``MAX_STEPS`` per key; and the words that say so."""
    poses, words = [], []
    for plan in plans[1:]:
        index, key = plan.posed[0], plan.sample[0]
        basis, keyed = plans[0].geoms[index], plan.geoms[index]
        usable = basis.valid[basis.rows] & keyed.valid[keyed.rows]
        cosine = np.einsum("vi,vi->v", basis.normals[basis.rows][usable], keyed.normals[keyed.rows][usable])
        turn = float(np.degrees(np.percentile(np.arccos(np.clip(cosine, -1.0, 1.0)), 99))) if cosine.size else 0.0
        steps = int(min(MAX_STEPS, max(1, np.ceil((turn - TURN_SLACK) / MAX_TURN))))
        if steps > 1:
            name = f"'{shape_keys.key_blocks(plan.objects[index].data)[key].name}'"
            poses += [(index, key, i / steps) for i in range(1, steps)]
            words.append(f"{name} turns the surface by up to {turn:.0f} deg: baked at "
                         f"{', '.join(f'{i / steps:.2f}' for i in range(1, steps))} too (a shape per {MAX_TURN:.0f} "
                         "deg of turn)")
    return poses, words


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
                               arrays[0][2])  # the first shape made as rich as the others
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
        rec.shapes = shape_keys.record(mesh, [p.sample for p, _ in own[1:]])


def words(obj, plans, results, index) -> str:
    """The report of one mesh's shapes: how many and how long each took."""
    own = [(p, r) for p, r in zip(plans, results, strict=True) if index in p.posed]
    if isinstance(plans[0].sample, int):
        frames = [p.sample for p, _ in own]
        seconds = sum(r.seconds for _, r in own)
        return (f"{obj.name}: baked {len(frames)} frames ({', '.join(map(str, frames))}) in {seconds:.2f} s; the "
                "light follows the animation between them")
    blocks = shape_keys.key_blocks(obj.data)
    times = [f"'{blocks[p.sample[0]].name}' at {p.sample[1]:.2f} {r.seconds:.2f} s" for p, r in own[1:]]
    return (f"{obj.name}: baked {len(times) + 1} shapes, the basis ({results[0].seconds:.2f} s) and each shape key "
            f"alone: {', '.join(times)}; the light follows the keys' values live")


def relight(context, objects) -> list:
    """Relight the meshes just baked at several shapes for the shape shown; their problems."""
    with live.paused():
        context.view_layer.update()  # the bake's own writes, spent before the shapes relight
    return live.relight_objects(context.scene, objects)[1]
