"""Issue 33's aim against Cycles: after a move, every receiver of the group is held to a
fresh bake of the layout shown (the floor): within 0.5 points of its median error and 3
points of its p95, against Cycles' diffuse bake of that layout.

Two layouts: a box slid 1 m across a floor and turned; a ball lifted off it. Order 6,
256 rays, under forest.exr: shadows against Cycles' direct light (512 samples), and
shadows with one bounce against Cycles' direct and indirect light with one diffuse
bounce (1,024 samples)."""

import bpy
import numpy as np
import pytest

import scenes

pytestmark = pytest.mark.slow

SHADOWS = {"order": 6, "rays": 256, "effects": "SHADOWED", "bounces": 0}
ONE_BOUNCE = {"order": 6, "rays": 256, "effects": "INTERREFLECTED", "bounces": 1}


def _floor(scene):
    scenes.world_with_hdri(scene, "forest")
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=40, y_subdivisions=40, size=4.0)
    floor = bpy.context.active_object
    floor.name = "Floor"
    scenes.white_diffuse(floor, (0.8, 0.8, 0.8))
    return floor


def _errors(objects, cycles):
    err = np.concatenate([scenes.relative_error(scenes.colors(o.data), c) for o, c in zip(objects, cycles,
                                                                                          strict=True)])
    return float(np.median(err)), float(np.percentile(err, 95))


def _cycles(scene, obj, bounced):
    """Cycles' diffuse bake of ``obj``: direct light (512 samples), or with one diffuse
    bounce (1,024 samples)."""
    if not bounced:
        return scenes.cycles_diffuse_bake(scene, obj, samples=512)
    scene.cycles.max_bounces = scene.cycles.diffuse_bounces = 1
    return scenes.cycles_diffuse_bake(scene, obj, samples=1024, passes=("DIRECT", "INDIRECT", "COLOR"))


def _against_cycles(scene, objects, move, settings):
    """(errors of the followed light, of a fresh bake, of the bake's light not followed)
    after ``move()``, median and p95."""
    import sys
    live_moves = sys.modules[scenes.MODULE].operators.live.moves
    rest = [o.matrix_world.copy() for o in objects]
    scenes.select_only(*objects)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}
    live_moves.forget()  # as before issue 33: the light the bake left
    move()
    bpy.context.view_layer.update()
    stale = [scenes.colors(o.data).copy() for o in objects]
    for o, m in zip(objects, rest, strict=True):
        o.matrix_world = m
    bpy.context.view_layer.update()
    scenes.select_only(*objects)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}
    move()
    bpy.context.view_layer.update()  # followed
    followed = [scenes.colors(o.data).copy() for o in objects]
    cycles = [_cycles(scene, o, settings["bounces"] > 0) for o in objects]
    scenes.select_only(*objects)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}  # fresh, where they stand
    fresh = _errors(objects, cycles)
    figures = []
    for shown in (followed, stale):
        err = np.concatenate([scenes.relative_error(f, c) for f, c in zip(shown, cycles, strict=True)])
        figures.append((float(np.median(err)), float(np.percentile(err, 95))))
    return figures[0], fresh, figures[1]


@pytest.mark.parametrize("light", ["shadows", "one bounce"])
@pytest.mark.parametrize("layout", ["box slid and turned", "ball lifted"])
def test_the_followed_light_is_held_to_a_fresh_bake_against_cycles(scene, layout, light):
    floor = _floor(scene)
    if layout == "box slid and turned":
        bpy.ops.mesh.primitive_cube_add(size=0.8, location=(-0.5, 0.0, 0.4))
        mover = bpy.context.active_object
        mover.data.shade_smooth()  # one colour per vertex, as Cycles bakes POINT colours

        def move():
            mover.location.x += 1.0
            mover.rotation_euler.z = 0.6
    else:
        bpy.ops.mesh.primitive_uv_sphere_add(radius=0.4, location=(0.2, 0.1, 0.4), segments=32, ring_count=16)
        mover = bpy.context.active_object
        mover.data.shade_smooth()

        def move():
            mover.location.z += 0.5
    scenes.white_diffuse(mover, (0.8, 0.8, 0.8))
    followed, fresh, stale = _against_cycles(scene, [floor, mover], move,
                                             SHADOWS if light == "shadows" else ONE_BOUNCE)
    print(f"{layout}, {light}: followed median {followed[0]:.2%}, p95 {followed[1]:.2%}; fresh bake median "
          f"{fresh[0]:.2%}, p95 {fresh[1]:.2%}; not followed (the bake's light) median {stale[0]:.2%}, "
          f"p95 {stale[1]:.2%}")
    assert followed[0] <= fresh[0] + 0.005 and followed[1] <= fresh[1] + 0.03, (followed, fresh)
    assert stale[1] > followed[1] + 0.05, (stale, followed)  # what following buys


def test_texels_followed_are_held_to_a_fresh_bake_against_cycles(scene):
    """Per texel: the cube on the 4-vertex floor, both baked per texel (64 x 64, Adaptive
    Texels off), the cube slid 1 m and turned; the floor's light image against Cycles'
    direct image bake (512 samples) of the layout shown, outside the cube's new
    footprint, the error over the mean radiance."""
    import sys
    live_moves = sys.modules[scenes.MODULE].operators.live.moves
    res = 64
    floor, cube = scenes.cube_on_floor(scene, "forest", res)
    settings = dict(SHADOWS, target="TEXELS", resolution=res, adaptive=False)
    rest = cube.matrix_world.copy()

    def move():
        cube.location.x += 1.0
        cube.rotation_euler.z = 0.6
        bpy.context.view_layer.update()

    def image():
        return scenes.image_rgb(floor.data.prt.image)

    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}
    live_moves.forget()  # as before issue 33: the light the bake left
    move()
    stale = image()
    cube.matrix_world = rest
    bpy.context.view_layer.update()
    scenes.select_only(floor, cube)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}
    move()  # followed
    followed = image()
    cycles = scenes.cycles_image_bake(scene, floor, res, samples=512, direct_only=True)
    scenes.select_only(floor, cube)
    assert bpy.ops.prt.bake(**settings) == {"FINISHED"}  # fresh, where it stands
    fresh = image()
    centre = (np.arange(res) + 0.5) / res * 4.0 - 2.0
    x, y = np.meshgrid(centre, centre)
    outside = np.hypot(x - 1.0, y) > 0.75 + 4.0 / res

    def errors(ours):
        error = np.abs(ours - cycles).mean(axis=2)[outside] / cycles.mean(axis=2)[outside].mean()
        return float(np.median(error)), float(np.percentile(error, 95))

    got, want, left = errors(followed), errors(fresh), errors(stale)
    print(f"texels, cube slid and turned: followed median {got[0]:.2%}, p95 {got[1]:.2%}; fresh bake median "
          f"{want[0]:.2%}, p95 {want[1]:.2%}; not followed median {left[0]:.2%}, p95 {left[1]:.2%}")
    assert got[0] <= want[0] + 0.005 and got[1] <= want[1] + 0.03, (got, want)
    assert left[1] > got[1] + 0.05, (left, got)
