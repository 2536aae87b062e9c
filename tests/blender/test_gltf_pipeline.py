"""The glTF pipeline people use (issue 21), on the demo's .glb (tests/scripts/demo.py,
small): gltf-transform's `optimize` without compression keeps the transfer and the extras,
and the browser viewer relights what is left bit for bit as the original; with its default
meshopt compression (EXT_meshopt_compression, KHR_mesh_quantization) and with Draco
(gltf-transform's `draco`) the viewer reads the file, and the relit colours' error against
the float file is measured (docs/gltf_pipeline.md)."""

import subprocess
import sys

import bpy
import io_scene_gltf2
import numpy as np
import pygltflib
import pytest

import scenes
from gltf_readers import NODE_DIR, browser_viewer, matched, validate
from installed import ROOT

ANGLES = (0.0, 1.2)
GLTF_TRANSFORM = NODE_DIR / "node_modules" / ".bin" / "gltf-transform"
# Each file as a user makes it: the command after `gltf-transform`, on demo.glb.
COMMANDS = {
    "optimized": ["optimize", "--compress", "false", "--texture-compress", "false"],
    "kept": ["optimize", "--compress", "false", "--texture-compress", "false", "--simplify", "false",
             "--prune-attributes", "false"],
    "meshopt": ["optimize", "--texture-compress", "false"],
    "quantized": ["optimize", "--compress", "quantize", "--texture-compress", "false", "--simplify", "false"],
    "draco": ["draco"],
    "draco16": ["draco", "--quantize-generic", "16"],
}


def _gltf_transform(args, src, dst):
    if not GLTF_TRANSFORM.exists():
        pytest.fail("tests/gltf/node_modules/.bin/gltf-transform is missing: run `npm ci --prefix tests/gltf`")
    run = subprocess.run([str(GLTF_TRANSFORM), args[0], str(src), str(dst), *args[1:]], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    return dst


@pytest.fixture(scope="module")
def piped(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pipeline")
    cmd = [sys.executable, str(ROOT / "tests/scripts/demo.py"), "--output", str(folder), "--subdivisions", "1",
           "--samples", "2", "--resolution", "96"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if run.returncode != 0:
        pytest.fail(f"the demo failed ({run.returncode}):\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}")
    files = {"float": folder / "demo.glb"}
    for name, args in COMMANDS.items():
        files[name] = _gltf_transform(args, files["float"], folder / f"{name}.glb")
    if _blender_draco(folder / "demo.blend", folder / "blender_draco.glb"):
        files["blender_draco"] = folder / "blender_draco.glb"
    loads = [{"file": path, "angles": list(ANGLES), "world": True} for path in files.values()]
    report = browser_viewer({"loads": loads}, folder)
    return {"files": files, "loads": dict(zip(files, report["loads"], strict=True))}


# Blender's glTF exporter says itself whether its Draco library is there: 4.5's and 5.0's
# modules have it, 4.2's and 5.1-5.3's look for it outside the wheel (a packaging bug; the
# Blender program has it). Where it is missing the export must say so.
NO_DRACO = not io_scene_gltf2.is_draco_available()


def _blender_draco(blend, glb):
    """The demo's scene exported again by PRT Bake's export with Draco Compression
    (Blender's own Draco option), in a Blender of its own as the demo ran; None where
    this Blender has no Draco library, after the export said so and wrote nothing."""
    script = ("import sys, bpy\n"
              f"sys.path.insert(0, {str(ROOT / 'tests' / 'scripts')!r})\n"
              "import demo\n"
              f"bpy.ops.wm.open_mainfile(filepath={str(blend)!r})\n"
              "demo.ensure_addon()\n"
              "try:\n"
              f"    result = bpy.ops.prt.export_gltf(filepath={str(glb)!r}, include_transfer=True, use_draco=True, "
              "use_selection=False)\n"
              "except RuntimeError as err:\n"
              "    print('REFUSED', err)\n"
              "    result = None\n"
              "demo.exit_module_safely(0 if result == {'FINISHED'} else 1)\n")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    said = run.stdout[-2000:] + run.stderr[-2000:]
    if NO_DRACO:
        assert "REFUSED" in run.stdout and "its Draco library is missing" in run.stdout and not glb.exists(), said
        return None
    assert run.returncode == 0 and glb.is_file(), said
    return glb


def _json(path):
    return pygltflib.GLTF2().load(str(path))


def _prt_node(gltf):
    (node,) = [n for n in gltf.nodes if (n.extras or {}).get("prt")]
    return node


def _attributes(gltf, node):
    (prim,) = gltf.meshes[node.mesh].primitives
    return {k: gltf.accessors[v] for k, v in vars(prim.attributes).items() if v is not None}


def _page(load):
    """The page's PRT mesh: world positions (glTF axes) and relit colours per angle."""
    assert "error" not in load and load["errors"] == [], (load.get("error"), load["errors"])
    (mesh,) = [m for m in load["meshes"] if m["prt"]]
    return np.array(mesh["world"]).reshape(-1, 3), [np.array(c).reshape(-1, 3) for c in mesh["colors"]]


def test_optimize_without_compression_keeps_the_transfer_and_the_extras(piped):
    """Every _PRT_* attribute survives, still float32, and the node's extras are the
    original's. prune drops NORMAL and TEXCOORD_0 (the material is unlit, so nothing uses
    them); --prune-attributes false keeps them. simplify drops vertices; --simplify false
    keeps them all."""
    original = _json(piped["files"]["float"])
    before = _attributes(original, _prt_node(original))
    for name in ("optimized", "kept"):
        gltf = _json(piped["files"][name])
        node = _prt_node(gltf)
        assert node.extras == _prt_node(original).extras
        after = _attributes(gltf, node)
        custom = {k for k in before if k.startswith("_PRT_")}
        assert custom <= set(after) and len(custom) > 25
        assert all(after[k].componentType == 5126 and not after[k].normalized for k in custom)
        kept = name == "kept"
        assert ("NORMAL" in after) == kept and ("TEXCOORD_0" in after) == kept
        count = after["POSITION"].count
        assert count == before["POSITION"].count if kept else count < before["POSITION"].count


@pytest.mark.parametrize("name", ["optimized", "kept", "meshopt"])
def test_the_viewer_relights_an_optimized_file_bit_for_bit(piped, name):
    """Each vertex of the optimized file (welded, joined, interleaved, pruned; meshopt's
    float attributes are lossless) relights to exactly the original's colours at its place,
    at both turns; the turns differ (the comparison can fail)."""
    positions, colors = _page(piped["loads"]["float"])
    there, theirs = _page(piped["loads"][name])
    assert piped["loads"][name]["info"]["exposure"] == piped["loads"]["float"]["info"]["exposure"]
    tol = 1e-6 if name != "meshopt" else 2e-4  # meshopt quantizes POSITION to 14 bits
    for k in range(len(ANGLES)):
        want = matched(there, theirs[k], positions, colors[k], tol=tol)
        if name == "meshopt":
            np.testing.assert_allclose(theirs[k], want, rtol=0, atol=1e-6 * np.abs(colors[k]).mean())
        else:
            assert np.array_equal(theirs[k], want)
    assert np.abs(colors[0] - colors[1]).max() > 0.05


def _error(piped, name):
    """The relit colours' error against the float file, per vertex the largest channel's,
    relative to the float file's mean colour: (median, max) over vertices and turns."""
    positions, colors = _page(piped["loads"]["float"])
    there, theirs = _page(piped["loads"][name])
    errors = []
    for k in range(len(ANGLES)):
        want = matched(there, theirs[k], positions, colors[k], tol=2e-4)
        errors.append(np.abs(theirs[k] - want).max(axis=1) / np.abs(colors[k]).mean())
    errors = np.concatenate(errors)
    return float(np.median(errors)), float(errors.max())


@pytest.mark.parametrize("name", ["meshopt", "quantized", "draco", "draco16", "blender_draco"])
def test_compressed_files_load_and_their_error_is_measured(piped, name):
    """meshopt (EXT_meshopt_compression + KHR_mesh_quantization), KHR_mesh_quantization alone
    and Draco load in the viewer with their extensions required; the relit colours' error
    against the float file (printed, in docs/gltf_pipeline.md): meshopt keeps the transfer
    float (no error), quantize and Draco at 12 bits quantize it."""
    if name not in piped["files"]:
        pytest.skip("this Blender as a module has no Draco library: the export said so, tested in the fixture")
    gltf = _json(piped["files"][name])
    required = set(gltf.extensionsRequired or [])
    draco = {"KHR_draco_mesh_compression"}
    assert required == {"meshopt": {"EXT_meshopt_compression", "KHR_mesh_quantization"},
                        "quantized": {"KHR_mesh_quantization"}, "draco": draco, "draco16": draco,
                        "blender_draco": draco}[name]
    median, worst = _error(piped, name)
    size = piped["files"][name].stat().st_size / piped["files"]["float"].stat().st_size
    print(f"{name}: {size:.0%} of the float file's size; relit colours' error / mean: "
          f"median {median:.2e}, max {worst:.2e}")
    if name == "meshopt":
        assert worst < 1e-6
    elif name == "draco16":
        assert worst < 2e-3
    elif name == "blender_draco":  # 1.6e-4 / 6.4e-4 at 32 % measured (docs/gltf_pipeline.md)
        assert 1e-5 < median and worst < 2e-3 and size < 0.5
    else:
        assert 1e-5 < median < 0.05 and worst < 0.2  # quantized: a real, bounded error


def test_blenders_own_draco_keeps_the_transfer_and_the_extras_and_validates(piped):
    """PRT Bake's export with Draco Compression (Blender's exporter's own Draco): every
    _PRT_* attribute inside the Draco primitive, the node's extras as the float file's,
    and no validator error."""
    if "blender_draco" not in piped["files"]:
        pytest.skip("this Blender as a module has no Draco library: the export said so, tested in the fixture")
    original, gltf = _json(piped["files"]["float"]), _json(piped["files"]["blender_draco"])
    assert _prt_node(gltf).extras == _prt_node(original).extras
    (prim,) = gltf.meshes[_prt_node(gltf).mesh].primitives
    compressed = prim.extensions["KHR_draco_mesh_compression"]["attributes"]
    custom = {k for k in _attributes(original, _prt_node(original)) if k.startswith("_PRT_")}
    assert custom <= set(compressed) and len(custom) > 25
    (report,) = validate(piped["files"]["blender_draco"])
    assert report["errors"] == 0, report


@pytest.mark.parametrize("kind", ["keys", "texels"])
def test_draco_refuses_shape_keys_and_texel_bakes_and_writes_nothing(scene, tmp_path, kind):
    """Their morph colours or lightmap layers are added to the written buffers afterwards,
    which Draco's compressed ones cannot take: the export says so, and names the way
    that works."""
    scenes.world_with_hdri(scene, "forest")
    if kind == "keys":
        obj, _ = scenes.fold_grid(60, name="Refused", size=9)
        scenes.select_only(obj)
        assert bpy.ops.prt.bake(order=3, rays=16) == {"FINISHED"}
    else:
        bpy.ops.mesh.primitive_plane_add()
        bpy.context.active_object.name = "Refused"
        assert bpy.ops.prt.lightmap_uv(resolution=32) == {"FINISHED"}
        assert bpy.ops.prt.bake(order=3, rays=16, target="TEXELS", resolution=32) == {"FINISHED"}
    path = tmp_path / "refused.glb"
    with pytest.raises(RuntimeError, match=r"Draco Compression cannot take Refused .*gltf-transform draco"):
        bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True, use_draco=True)
    assert not path.exists() and list(tmp_path.iterdir()) == []
