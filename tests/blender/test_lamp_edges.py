"""Point, Spot and Area lamps at their edges (issue 19's "Edge cases"): a lamp of no
power, a lamp inside the object's bounds and one inside the mesh, vertices inside a
sphere lamp, 10,000 lamps (the probes take them, memory bounded), a lamp parented to
the object, a lamp keyframed over frames, a lamp moved after a bake with a bounce, and
``Scene.prt.max_lamps`` at its edges (and the panel saying so)."""

import math
import resource
import time
import tracemalloc

import bpy
import numpy as np
import pytest
from mathutils import Vector
from mathutils.bvhtree import BVHTree

import layout_recorder
import scenes

BESIDE_THE_CHEEK = (0.9, -0.3, 0.0)  # inside Suzanne's bounds (between her head and her ear), outside her mesh


def _bake(capfd=None, **settings):
    """Bake the selected objects (order 3 with shadows and 16 rays unless told); the
    operator's report when ``capfd`` is given."""
    options = {"order": 3, "effects": "SHADOWED", "rays": 16} | settings
    if capfd is not None:
        capfd.readouterr()
    assert bpy.ops.prt.bake(**options) == {"FINISHED"}
    return capfd.readouterr().out if capfd is not None else None


def _world_vertices(obj) -> np.ndarray:
    """(V, 3) the vertices' world positions."""
    m = np.array(obj.matrix_world, dtype=np.float64)
    return scenes.positions(obj.data) @ m[:3, :3].T + m[:3, 3]


def _relit() -> None:
    bpy.context.view_layer.update()  # the depsgraph handler relights


def test_a_lamp_of_no_power_changes_nothing(scene, capfd):
    """Lamps of energy 0 (and one of black colour) light nothing: the bake, the live
    relight when they are added and the probes that take them (``max_lamps`` 1) all
    give the colours of the bake without them."""
    scenes.uniform_world(scene, strength=0.2)
    obj = scenes.suzanne(levels=1, albedo=0.8)
    scenes.lamp(scene, "POINT", (1.2, -1.0, 0.9), energy=30.0, shadow_soft_size=0.0)
    _bake()
    without = scenes.colors(obj.data)
    assert without.max() > 0.5  # the lamp that has power lights her
    scenes.lamp(scene, "POINT", BESIDE_THE_CHEEK, energy=0.0, shadow_soft_size=0.1)
    scenes.lamp(scene, "SPOT", (0.0, -2.0, 0.5), energy=0.0, spot_size=math.radians(40.0), spot_blend=0.2)
    scenes.lamp(scene, "AREA", (-1.0, -1.0, 1.0), energy=0.0, size=0.5)
    scenes.lamp(scene, "AREA", (0.0, -1.5, -1.0), energy=50.0, color=(0.0, 0.0, 0.0), shape="DISK", size=0.4)
    _relit()
    np.testing.assert_allclose(scenes.colors(obj.data), without, rtol=0, atol=1e-6)
    out = _bake(capfd)
    assert "5 lamps exact" in out, out
    np.testing.assert_allclose(scenes.colors(obj.data), without, rtol=0, atol=1e-6)
    scene.prt.max_lamps = 1  # the lamp with power exact, the four without through the probes
    out = _bake(capfd)
    assert "1 lamp exact, 4 through" in out, out
    colors = scenes.colors(obj.data)
    assert np.all(np.isfinite(colors))
    np.testing.assert_allclose(colors, without, rtol=0, atol=1e-6)


def _inside(tree, point) -> bool:
    """Whether ``point`` is inside the mesh of ``tree`` (an odd number of crossings)."""
    origin, direction, crossings = Vector(point), Vector((0.123, 0.456, 0.879)).normalized(), 0
    while (hit := tree.ray_cast(origin, direction)[0]) is not None:
        crossings += 1
        origin = hit + 1e-5 * direction
    return crossings % 2 == 1


def test_a_lamp_inside_the_bounds_is_cycles_and_one_inside_the_mesh_gives_nothing(scene):
    """A point lamp beside the cheek, inside Suzanne's bounding box but outside her mesh,
    against Cycles' direct light; lamps at her centre (inside the mesh: radius 0, and a
    10 cm sphere) light no vertex, as the bake without them."""
    scenes.uniform_world(scene, strength=0.0)
    obj = scenes.suzanne(levels=1, albedo=0.8)
    tree = BVHTree.FromObject(obj, bpy.context.evaluated_depsgraph_get())
    lo, hi = np.array(obj.bound_box[0]), np.array(obj.bound_box[6])
    assert np.all(lo < BESIDE_THE_CHEEK) and np.all(np.array(BESIDE_THE_CHEEK) < hi)
    assert not _inside(tree, BESIDE_THE_CHEEK) and _inside(tree, (0.0, 0.0, 0.0))
    beside = scenes.lamp(scene, "POINT", BESIDE_THE_CHEEK, energy=5.0, shadow_soft_size=0.0)
    _bake()
    ours = scenes.colors(obj.data)
    assert np.all(np.isfinite(ours)) and ours.max() > 0.1
    started = time.perf_counter()
    cycles = scenes.cycles_diffuse_bake(scene, obj, samples=64)
    err = scenes.relative_error(ours, cycles)
    median, p95 = float(np.median(err)), float(np.percentile(err, 95))
    print(f"\nlamp in the bounds against Cycles (64 samples, {time.perf_counter() - started:.1f} s): "
          f"median {median:.2%}, p95 {p95:.2%} (mean radiance {cycles.mean():.3g})")
    assert median <= 0.01 and p95 <= 0.05, (median, p95)

    beside.data.energy = 0.0
    scenes.lamp(scene, "AREA", (1.5, -1.5, 1.5), energy=40.0, size=0.5)  # something to see
    _bake()
    without = scenes.colors(obj.data)
    for radius in (0.0, 0.1):
        centre = scenes.lamp(scene, "POINT", (0.0, 0.0, 0.0), target=(0.0, -1.0, 0.0), energy=100.0,
                             shadow_soft_size=radius, use_soft_falloff=False)
        _bake()
        within = scenes.colors(obj.data)
        assert np.all(np.isfinite(within))
        np.testing.assert_allclose(within, without, rtol=0, atol=1e-6, err_msg=f"radius {radius}")
        bpy.data.objects.remove(centre)


def test_a_lamp_on_a_vertex_gives_finite_colours(scene):
    """A lamp exactly at one of Suzanne's vertices (d = 0 there): radius 0, a 10 cm soft
    disk and a 10 cm sphere, baked with shadows and with a bounce, and through the probes
    (``max_lamps`` 0): every colour finite, the rest of her lit."""
    scenes.uniform_world(scene, strength=0.0)
    obj = scenes.suzanne(levels=1, albedo=0.8)
    vertex = _world_vertices(obj)[100]
    for radius, soft in ((0.0, True), (0.1, True), (0.1, False)):
        lamp = scenes.lamp(scene, "POINT", tuple(vertex), target=(0.0, -1.0, 0.0), energy=10.0,
                           shadow_soft_size=radius, use_soft_falloff=soft)
        for settings in ({}, {"effects": "INTERREFLECTED", "bounces": 1}):
            scene.prt.max_lamps = 8
            scenes.select_only(obj)
            _bake(**settings)
            for limit in (8, 0):
                scene.prt.max_lamps = limit  # relights live
                colors = scenes.colors(obj.data)
                assert np.all(np.isfinite(colors)) and colors.max() > 0.1, (radius, soft, settings, limit)
        bpy.data.objects.remove(lamp)


SPHERE = {"energy": 50.0, "shadow_soft_size": 0.6, "use_soft_falloff": False}  # radius 0.6 m, 10 cm over the plane


def _plane_in_a_sphere_lamp(scene, box: bool):
    """A 2 x 2 m grid (21 x 21 vertices, albedo 0.8) under a sphere lamp whose centre is
    10 cm above it and whose radius (0.6 m) holds the grid's middle; ``box``: a 20 cm
    cube standing on the grid inside the sphere, baked with it. Returns the grid, the
    vertices' distances to the lamp's centre, and albedo / pi x pi L."""
    scenes.uniform_world(scene, strength=0.0)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=20, y_subdivisions=20, size=2.0)
    plane = bpy.context.active_object
    scenes.white_diffuse(plane, (0.8, 0.8, 0.8))
    chosen = [plane]
    if box:
        bpy.ops.mesh.primitive_cube_add(size=0.2, location=(0.3, 0.0, 0.1))
        chosen.append(bpy.context.active_object)
        scenes.white_diffuse(chosen[-1], (0.8, 0.8, 0.8))
    where = np.array([0.0, 0.0, 0.1])
    scenes.lamp(scene, "POINT", tuple(where), target=(0.0, 0.0, -1.0), **SPHERE)
    scenes.select_only(*chosen)
    radiance = SPHERE["energy"] / (4.0 * math.pi ** 2 * SPHERE["shadow_soft_size"] ** 2)  # P / (4 pi^2 r^2)
    distance = np.linalg.norm(_world_vertices(plane) - where, axis=1)
    return plane, distance, 0.8 / math.pi * math.pi * radiance


def test_vertices_inside_a_sphere_lamp_get_its_radiance(scene):
    """A point lamp with a radius and no soft falloff is a sphere of radiance
    L = P / (4 pi^2 r^2): a vertex inside it with nothing in the way sees it all around,
    E = pi L, so its colour is albedo / pi x pi L (to 1e-5); outside it, less; every
    colour finite, with soft falloff (a disk, finite at d = 0) too, and less inside."""
    plane, distance, want = _plane_in_a_sphere_lamp(scene, box=False)
    radius = SPHERE["shadow_soft_size"]
    inside = distance < 0.98 * radius
    assert inside.sum() >= 100, inside.sum()
    _bake()
    colors = scenes.colors(plane.data)
    assert np.all(np.isfinite(colors))
    print(f"\n{inside.sum()} vertices inside the sphere: colour {colors[inside].mean():.6g}, formula {want:.6g}")
    np.testing.assert_allclose(colors[inside], want, rtol=1e-5)
    assert np.all(colors[distance > 1.02 * radius] < want)  # a sphere seen from outside: less than all around
    bpy.data.objects["Point"].data.use_soft_falloff = True
    _relit()
    assert np.all(np.isfinite(scenes.colors(plane.data)))
    _bake()
    soft = scenes.colors(plane.data)
    assert np.all(np.isfinite(soft)) and np.all(soft[inside] < want)  # a disk of the same radiance: less


def test_what_stands_inside_a_sphere_lamp_shadows_the_vertices_inside_it(scene):
    """A cube standing inside the sphere hides part of the sphere from the grid's
    vertices beside it, as in Cycles (which gives the unobstructed ones pi L, the
    formula above): those vertices are darker than albedo / pi x pi L. Against Cycles
    (512 samples), the error over pi L at the vertices inside the sphere (off the cube's
    footprint): median <= 2 %, p95 <= 5 %, at most 6 % beside the cube."""
    plane, distance, want = _plane_in_a_sphere_lamp(scene, box=True)
    _bake()
    ours = scenes.colors(plane.data)[:, 0]
    cycles = scenes.cycles_diffuse_bake(scene, plane, samples=512)[:, 0]
    xy = _world_vertices(plane)[:, :2]
    under = np.all(np.abs(xy - [0.3, 0.0]) <= 0.11, axis=1)  # the cube's footprint (Cycles: its bottom face)
    inside = (distance < 0.98 * SPHERE["shadow_soft_size"]) & ~under
    beside = inside & (np.linalg.norm(xy - [0.3, 0.0], axis=1) < 0.25)
    assert beside.sum() >= 4, beside.sum()
    print(f"\nbeside the cube inside the sphere ({beside.sum()} vertices): ours {ours[beside].mean():.4g}, "
          f"Cycles {cycles[beside].mean():.4g}, unobstructed {want:.4g}")
    assert cycles[beside].max() < 0.97 * want  # Cycles: the cube hides part of the sphere
    error = np.abs(ours - cycles) / want
    median, p95 = float(np.median(error[inside])), float(np.percentile(error[inside], 95))
    print(f"inside the sphere against Cycles: median {median:.2%}, p95 {p95:.2%}; beside the cube: max "
          f"{error[beside].max():.2%}")
    assert median <= 0.02 and p95 <= 0.05 and error[beside].max() <= 0.06, (median, p95, ours[beside])


def _fibonacci_sphere(count: int) -> np.ndarray:
    """(count, 3) unit directions spread evenly over the sphere."""
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    ring = np.sqrt(1.0 - z * z)
    return np.stack([ring * np.cos(phi), ring * np.sin(phi), z], axis=1)


LAMPS = 10_000


def test_ten_thousand_lamps_go_through_probes_within_bounded_memory(scene, capfd):
    """10,000 small point lamps (one Light shared by all) spread evenly on a sphere of
    10 m around Suzanne: the bake finishes, the report says 8 are exact and 9,992 go
    through probes, the bake's Python allocations (numpy's included) peak under 2 GiB, and
    the colours are finite, positive and those of a uniform World of the same light:
    N lamps of power p at distance R are, seen from near the centre, radiance
    N p / (16 pi^2 R^2) from every direction (to second order in the offset over R)."""
    scenes.uniform_world(scene, strength=0.0)
    obj = scenes.suzanne(levels=1, albedo=0.8)
    power, distance = 0.5, 10.0
    data = bpy.data.lights.new("Tiny", "POINT")
    data.energy, data.shadow_soft_size = power, 0.0
    started = time.perf_counter()
    for k, where in enumerate(_fibonacci_sphere(LAMPS) * distance):
        lamp = bpy.data.objects.new(f"Tiny {k}", data)
        lamp.location = tuple(where)
        scene.collection.objects.link(lamp)
    bpy.context.view_layer.update()
    made = time.perf_counter() - started
    scenes.select_only(obj)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    started = time.perf_counter()
    try:
        out = _bake(capfd)
        seconds = time.perf_counter() - started
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss  # KiB
    print(f"\n{LAMPS:,} lamps made in {made:.2f} s, baked in {seconds:.2f} s; traced peak {peak / 2 ** 20:.0f} MiB, "
          f"peak RSS grew {grown / 2 ** 10:.0f} MiB")
    assert f"8 lamps exact, {LAMPS - 8} through" in out, out
    print(out.strip().splitlines()[0])
    assert peak < 2 * 2 ** 30 and grown < 2 * 2 ** 20
    lit = scenes.colors(obj.data)
    # Positive but for the order-3 SH's ringing in a crease (the World's bake has it too)
    assert np.all(np.isfinite(lit)) and lit.min() > -1e-3 * lit.mean() and np.median(lit) > 0.0
    started = time.perf_counter()
    bpy.data.objects["Tiny 0"].location.x += 0.01
    _relit()
    print(f"a lamp moved: relit in {time.perf_counter() - started:.2f} s")
    assert np.abs(scenes.colors(obj.data) - lit).max() < 1e-3
    scene.prt.use_lamps = False
    scenes.uniform_world(scene, strength=LAMPS * power / (16.0 * math.pi ** 2 * distance ** 2))
    _bake()
    world = scenes.colors(obj.data)
    err = scenes.relative_error(lit, world)
    median, p95 = float(np.median(err)), float(np.percentile(err, 95))
    print(f"against the uniform World of their light: median {median:.2%}, p95 {p95:.2%} "
          f"(mean {world.mean():.3g}; least {lit.min():.3g}, the World's {world.min():.3g})")
    assert median <= 0.02 and p95 <= 0.05, (median, p95)


TURN = (0.3, -0.2, 1.1)  # Euler XYZ, radians


def test_a_lamp_parented_to_the_object_turns_with_it(scene):
    """Lamps parented to Suzanne (a point lamp and an area lamp) keep their place
    relative to her: turning her relights to the same colours (1e-5). An unparented lamp
    stays where it is, so turning her changes them, to a fresh bake's of the turned pose
    (1e-5: a lamp of radius 0 under a black World, so no sampling differs)."""
    scenes.uniform_world(scene, strength=0.0)
    obj = scenes.suzanne(levels=1, albedo=0.8)
    point = scenes.lamp(scene, "POINT", (1.2, -1.0, 0.9), energy=30.0, shadow_soft_size=0.0)
    area = scenes.lamp(scene, "AREA", (-1.0, -1.5, 0.5), energy=40.0, size=0.5)
    for lamp in (point, area):
        lamp.parent = obj  # its parent inverse is the identity: its place is in her frame
    scenes.select_only(obj)
    _bake()
    before = scenes.colors(obj.data)
    obj.rotation_euler = TURN
    _relit()
    assert np.linalg.norm(np.array(point.matrix_world.translation) - (1.2, -1.0, 0.9)) > 0.5  # it turned
    turned = scenes.colors(obj.data)
    print(f"\nparented: turning her changed the colours by {np.abs(turned - before).max():.3g}")
    np.testing.assert_allclose(turned, before, rtol=0, atol=1e-5)

    bpy.data.objects.remove(area)
    point.parent = None  # back where it was, in the world
    obj.rotation_euler = (0.0, 0.0, 0.0)
    _relit()
    _bake()
    before = scenes.colors(obj.data)
    obj.rotation_euler = TURN
    _relit()
    turned = scenes.colors(obj.data)
    change = np.abs(turned - before).max()
    print(f"unparented: turning her changed the colours by {change:.3g}")
    assert change > 0.05
    _bake()
    np.testing.assert_allclose(turned, scenes.colors(obj.data), rtol=0, atol=1e-5)


def test_a_keyframed_lamp_relights_on_every_frame_as_a_fresh_bake(scene):
    """A lamp whose location is keyframed at frames 1 and 10: baked at frame 1, going to
    frame 10 relights (the colours change) to a fresh bake's there (1e-5), frame 5 is
    between, and frame 1 again gives the bake's colours back."""
    scenes.uniform_world(scene, strength=0.0)
    obj = scenes.suzanne(levels=1, albedo=0.8)
    lamp = scenes.lamp(scene, "SPOT", (1.2, -1.5, 0.9), energy=100.0, shadow_soft_size=0.05,
                       spot_size=math.radians(60.0), spot_blend=0.3)
    lamp.keyframe_insert("location", frame=1)
    lamp.location = (-1.0, -1.5, 0.2)
    lamp.keyframe_insert("location", frame=10)
    scene.frame_set(1)
    scenes.select_only(obj)
    _bake()
    first = scenes.colors(obj.data)
    scene.frame_set(10)
    assert tuple(lamp.location) == pytest.approx((-1.0, -1.5, 0.2))
    tenth = scenes.colors(obj.data)
    assert np.abs(tenth - first).max() > 0.05
    scene.frame_set(5)
    fifth = scenes.colors(obj.data)
    assert np.abs(fifth - first).max() > 0.01 and np.abs(fifth - tenth).max() > 0.01
    scene.frame_set(1)
    np.testing.assert_allclose(scenes.colors(obj.data), first, rtol=0, atol=1e-5)
    scene.frame_set(10)
    np.testing.assert_allclose(scenes.colors(obj.data), tenth, rtol=0, atol=1e-6)
    _bake()
    np.testing.assert_allclose(tenth, scenes.colors(obj.data), rtol=0, atol=1e-5)


def test_moving_a_lamp_after_a_bake_with_a_bounce_is_a_fresh_bake(scene):
    """Suzanne over a floor, baked in one group with one bounce (the lamps' bounces
    measured through the bake's transport): moving the lamp relights both to what a
    fresh bake gives (1e-5), their bounced light included."""
    scenes.uniform_world(scene, strength=0.05)
    obj = scenes.suzanne(levels=1, albedo=0.8)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=12, y_subdivisions=12, size=4.0, location=(0.0, 0.0, -1.0))
    floor = bpy.context.active_object
    scenes.white_diffuse(floor, (0.8, 0.8, 0.8))
    lamp = scenes.lamp(scene, "POINT", (1.2, -1.0, 0.9), energy=60.0, shadow_soft_size=0.1)
    scenes.select_only(obj, floor)
    bake = {"effects": "INTERREFLECTED", "bounces": 1, "rays": 32}
    _bake(**bake)
    before = [scenes.colors(o.data) for o in (obj, floor)]
    lamp.location = (-1.0, -1.2, 0.5)
    _relit()
    moved = [scenes.colors(o.data) for o in (obj, floor)]
    assert all(np.abs(m - b).max() > 0.01 for m, b in zip(moved, before, strict=True))
    scenes.select_only(obj, floor)
    _bake(**bake)
    for o, live in zip((obj, floor), moved, strict=True):
        np.testing.assert_allclose(live, scenes.colors(o.data), rtol=0, atol=1e-5, err_msg=o.name)


def _lighting_labels(obj) -> list:
    bpy.context.view_layer.objects.active = obj
    return layout_recorder.draw(bpy.types.PRT_PT_lighting).labels()


def test_max_lamps_at_its_edges_and_the_panel_says_how_many(scene, capfd):
    """Five lamps with ``max_lamps`` 8, 2 and 0: each bake works (0: every lamp through
    probes) and its report and then the panel say how many were exact and how many went
    through probes ("2 lamps exact, 3 through ..."); changing it relights live to the
    bake's colours, and the panel follows; in another file opened after, the panel says
    nothing of these lamps."""
    scenes.uniform_world(scene, strength=0.1)
    obj = scenes.suzanne(levels=1, albedo=0.8)
    for k, where in enumerate([(1.5, -1.5, 1.0), (-1.5, -1.5, 1.0), (0.0, -2.0, -0.5), (0.0, 2.0, 1.0),
                               (2.0, 0.5, 0.0)]):
        scenes.lamp(scene, "AREA" if k == 1 else "POINT", where, energy=20.0 + 10.0 * k, shadow_soft_size=0.05)
    scenes.select_only(obj)
    colors, panel = {}, {}
    for limit in (8, 2, 0):
        scene.prt.max_lamps = limit
        out = _bake(capfd)
        colors[limit] = scenes.colors(obj.data)
        assert np.all(np.isfinite(colors[limit])) and colors[limit].max() > 0.1
        words = "5 lamps exact" if limit == 8 else f"{limit} lamps exact, {5 - limit} through"
        assert words in out, out
        panel[f"after the bake at {limit}"] = (words, [t for t in _lighting_labels(obj) if t.startswith("Lamps:")])
    assert np.abs(colors[8] - colors[0]).max() > 1e-3  # the probes are not the exact lamps
    scene.prt.max_lamps = 2  # relights live: the bake's colours at 2
    np.testing.assert_allclose(scenes.colors(obj.data), colors[2], rtol=0, atol=1e-5)
    panel["after the live relight at 2"] = ("2 lamps exact, 3 through",
                                           [t for t in _lighting_labels(obj) if t.startswith("Lamps:")])
    # Another file opened: its Suzanne, not baked, has no lamp light to tell of.
    bpy.ops.wm.read_homefile(use_empty=True)
    other = scenes.suzanne(levels=0)
    panel["another file's unbaked Suzanne"] = ("", [t for t in _lighting_labels(other) if t.startswith("Lamps:")])
    wrong = {when: drawn for when, (words, drawn) in panel.items()
             if (len(drawn) != 1 or words not in drawn[0] if words else drawn)}
    assert not wrong, wrong  # the panel says what the bake (or the last relight) did, and only for this file
