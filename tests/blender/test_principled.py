"""A Principled BSDF's albedo against Cycles' own DIFFUSE COLOR pass at the vertices (its
bake into a POINT colour attribute, COLOR alone, looking along the normal as Cycles'
bake does by default): the specular layer, metal, coat, transmission and the rest
weighed from plain values (prt.principled), an image-textured Metallic and a sheen
through Cycles' bake, and a metal or glass baking black with the report saying why."""

import bpy
import numpy as np
import pytest

import scenes

MEDIAN, P95 = 0.005, 0.02  # relative error per vertex; absolute where Cycles' colour is 0

# Base Color 0.8 and these inputs (the node's defaults otherwise).
ROWS = {
    "defaults": {},
    "metallic 0.5": {"Metallic": 0.5},
    "metallic 1": {"Metallic": 1.0},
    "coat 1": {"Coat Weight": 1.0},
    "transmission 1": {"Transmission Weight": 1.0},
    "smooth, water": {"Roughness": 0.05, "IOR": 1.33},
    "rough, diamond": {"Roughness": 1.0, "IOR": 2.42},
    "ior level 1, tinted": {"Specular IOR Level": 1.0, "Specular Tint": (1.0, 0.5, 0.2, 1.0), "Roughness": 0.3},
    "ior level 0": {"Specular IOR Level": 0.0},
    "tinted coat": {"Coat Weight": 0.6, "Coat IOR": 1.8, "Coat Roughness": 0.4, "Coat Tint": (0.9, 0.6, 0.3, 1.0)},
    "subsurface, some metal, some glass": {"Subsurface Weight": 0.5, "Metallic": 0.2, "Transmission Weight": 0.3},
    "ggx": {"Roughness": 0.7, "distribution": "GGX"},
}
ZERO = {"metallic 1", "transmission 1"}


def _principled(obj, name="Principled", base=(0.8, 0.8, 0.8), **inputs):
    mat = bpy.data.materials.new(name)
    scenes._use_nodes(mat)
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*base, 1.0)
    for socket, value in inputs.items():
        if socket == "distribution":
            bsdf.distribution = value
        else:
            bsdf.inputs[socket].default_value = value
    obj.data.materials.clear()
    obj.data.materials.append(mat)
    return mat, bsdf


def _suzanne():
    obj = scenes.suzanne(levels=1)
    obj.rotation_euler = (0.3, 0.0, 0.5)  # no face along an axis
    return obj


def _ours_and_cycles(scene, obj):
    """(PRT Bake's albedo, Cycles' DIFFUSE COLOR) per vertex, (V, 3) each."""
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
    ours = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.attributes["_prt_albedo"].data.foreach_get("vector", ours)
    cycles = scenes.cycles_diffuse_bake(scene, obj, samples=1, passes=("COLOR",))
    return ours.reshape(-1, 3).astype(np.float64), cycles


def _errors(ours, cycles) -> tuple[float, float]:
    """(median, p95) of the per-vertex error: mean |difference| over RGB over Cycles'
    own mean there."""
    error = np.abs(ours - cycles).mean(axis=1) / np.maximum(cycles.mean(axis=1), 1e-9)
    return float(np.median(error)), float(np.percentile(error, 95))


@pytest.mark.parametrize("row", ROWS)
def test_the_albedo_is_cycles_diffuse_colour(scene, row):
    scenes.uniform_world(scene)
    obj = _suzanne()
    _principled(obj, **ROWS[row])
    ours, cycles = _ours_and_cycles(scene, obj)
    if row in ZERO:
        assert np.abs(cycles).max() == 0.0  # the reference: Cycles' diffuse colour is black
        assert np.abs(ours).max() == 0.0
        return
    median, p95 = _errors(ours, cycles)
    assert median <= MEDIAN and p95 <= P95, (row, median, p95, ours.mean(axis=0), cycles.mean(axis=0))


def test_the_five_rows_of_the_table(scene):
    """Suzanne's mean diffuse albedo (Base Color 0.8) as Cycles' DIFFUSE COLOR pass has it."""
    scenes.uniform_world(scene)
    obj = _suzanne()
    means = {}
    for row in ("defaults", "metallic 0.5", "metallic 1", "coat 1", "transmission 1"):
        _principled(obj, **ROWS[row])
        scenes.select_only(obj)
        assert bpy.ops.prt.bake(order=2, effects="UNSHADOWED") == {"FINISHED"}
        albedo = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
        obj.data.attributes["_prt_albedo"].data.foreach_get("vector", albedo)
        means[row] = round(float(albedo.mean()), 3)
    assert means == {"defaults": 0.770, "metallic 0.5": 0.385, "metallic 1": 0.0, "coat 1": 0.739,
                     "transmission 1": 0.0}


def test_an_image_textured_metallic_goes_through_cycles(scene):
    scenes.uniform_world(scene)
    obj = _suzanne()
    mat, bsdf = _principled(obj)
    metal = scenes.image("Metal", 128, 128, scenes.smooth_rgb()[:, :, :1] * np.ones(3), colorspace="Non-Color")
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = metal
    mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Metallic"])
    ours, cycles = _ours_and_cycles(scene, obj)
    median, p95 = _errors(ours, cycles)
    assert median <= MEDIAN and p95 <= P95, (median, p95)
    assert ours.std() > 0.05  # the texture is there, not one value


def test_a_sheen_goes_through_cycles(scene):
    scenes.uniform_world(scene)
    obj = _suzanne()
    _principled(obj, **{"Sheen Weight": 0.8, "Sheen Tint": (0.9, 0.5, 0.2, 1.0)})
    ours, cycles = _ours_and_cycles(scene, obj)
    median, p95 = _errors(ours, cycles)
    assert median <= MEDIAN and p95 <= P95, (median, p95)


def test_an_image_base_colour_under_a_coat_is_weighed(scene):
    """The Base Color read from its texture (averaged around each vertex), weighed by
    the coat and specular layer: within the texture's own 2 % of Cycles' point sample."""
    scenes.uniform_world(scene)
    obj = _suzanne()
    mat, bsdf = _principled(obj, **{"Coat Weight": 1.0, "Metallic": 0.3})
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = scenes.image("Smooth", 128, 128, scenes.smooth_rgb())
    mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    ours, cycles = _ours_and_cycles(scene, obj)
    median, _ = _errors(ours, cycles)
    assert median <= 0.02, median


@pytest.mark.parametrize("kind", ["principled", "metallic bsdf"])
def test_a_metal_bakes_black_and_the_report_says_why(scene, capfd, kind):
    """A gold metal wired straight to the output: its diffuse colour is black in Cycles,
    so the bake is black, and the report names the material and why."""
    scenes.uniform_world(scene)
    obj = _suzanne()
    gold = (1.0, 0.766, 0.336)
    if kind == "principled":
        _principled(obj, name="Gold", base=gold, Metallic=1.0)
        why = "(Metallic 1)"
    else:
        mat, _ = _principled(obj, name="Gold")
        tree = mat.node_tree
        tree.nodes.remove(tree.nodes["Principled BSDF"])
        metal = tree.nodes.new("ShaderNodeBsdfMetallic")
        metal.inputs["Base Color"].default_value = (*gold, 1.0)
        tree.links.new(metal.outputs[0], tree.nodes["Material Output"].inputs["Surface"])
        why = ("(Cycles' diffuse colour pass is black on it: a metal, glass, an emission or another shader that "
               "reflects no diffuse light)")
    capfd.readouterr()
    ours, cycles = _ours_and_cycles(scene, obj)
    assert np.abs(cycles).max() == 0.0 and np.abs(ours).max() == 0.0
    assert np.abs(scenes.colors(obj.data)).max() == 0.0  # the relit colours too
    out = capfd.readouterr().out
    assert f"{obj.name}: material 'Gold' gives no diffuse light {why}, so it bakes black" in out, out
    assert "glossy reflections and refraction are a later capability" in out
