"""bpy.ops.prt.export_gltf(include_backdrop=True) (issue 21): the light's HDRI carried in
the .glb as a Radiance .hdr for the viewer's backdrop, checked by readers that share no
code with the export: the Khronos validator, the .hdr's bytes read here by hand against
an area average of the image's own pixels (read through bpy), and the browser viewer
decoding it with three.js's HDRLoader, its screenshot's corners against the HDRI in
those directions, at the page's exposure, turned as the light turns."""

import math
import re

import bpy
import numpy as np
import pytest
from matplotlib import image as mpimg

import scenes
from gltf_readers import Glb, browser_viewer, validate

MAPPING = 0.5  # the World Mapping's own turn about Z
TURN = 0.3  # Scene.prt.rotation about Z at export
VIEW = {"width": 640, "height": 400}
CAMERA = {"position": [0.0, 0.0, 6.0], "target": [0.0, 0.0, 0.0], "fov": 35.0}  # glTF axes: looking down -Z
REPORT = re.compile(r"backdrop: (\d+) x (\d+) Radiance HDR, ([\d.]+) MiB")


@pytest.fixture
def baked(scene):
    world = scenes.world_with_hdri(scene, "forest", rotation=(0.0, 0.0, MAPPING))
    scene.prt.light_extraction = "NONE"
    obj = scenes.suzanne(levels=0)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=3, effects="UNSHADOWED") == {"FINISHED"}
    scene.prt.rotation = (0.0, 0.0, TURN)
    scene.prt.exposure = -1.0
    return obj, world.node_tree.nodes["Environment Texture"].image


def _expected(image) -> np.ndarray:
    """The image's pixels (bpy), area-averaged to at most 1024 x 512 here: each output
    pixel the solid-angle-weighted mean of the whole block it covers; negatives as 0."""
    width, height = image.size
    flat = np.empty(width * height * image.channels, np.float32)
    image.pixels.foreach_get(flat)
    rgb = flat.reshape(height, width, image.channels)[:, :, :3].astype(np.float64)
    factor = max(1, math.ceil(height / 512), math.ceil(width / 1024))
    assert height % factor == 0 and width % factor == 0, "this test averages whole blocks only"
    edges = np.cos(np.pi * np.arange(height + 1) / height)
    weight = (edges[:-1] - edges[1:]).reshape(height // factor, factor)  # each row's solid angle
    blocks = np.clip(rgb, 0.0, None).reshape(height // factor, factor, width // factor, factor, 3)
    return np.einsum("rfcgk,rf->rck", blocks, weight) / (weight.sum(axis=1)[:, None, None] * factor)


def _read_hdr(data: bytes) -> np.ndarray:
    """A flat RGBE .hdr read by hand: (H, W, 3), row 0 at the bottom."""
    header, _, rest = data.partition(b"\n\n")
    assert header.startswith(b"#?RADIANCE") and b"FORMAT=32-bit_rle_rgbe" in header
    size, _, body = rest.partition(b"\n")
    height, width = (int(x) for x in re.fullmatch(rb"-Y (\d+) \+X (\d+)", size).groups())
    rgbe = np.frombuffer(body, np.uint8).reshape(height, width, 4).astype(np.float64)
    scale = np.where(rgbe[..., 3] > 0, 2.0 ** (rgbe[..., 3] - 136), 0.0)
    return (rgbe[..., :3] * scale[..., None])[::-1]


def _backdrop(path, node_name):
    glb = Glb(path)
    block = glb.extras(node_name)["prt"]["backdrop"]
    view = glb.gltf.bufferViews[block["bufferView"]]
    data = glb.blob[(view.byteOffset or 0):(view.byteOffset or 0) + view.byteLength]
    return block, data


def test_the_backdrop_is_the_downsized_hdri(baked, tmp_path, capfd):
    obj, image = baked
    path = tmp_path / "backdrop.glb"
    capfd.readouterr()
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True, include_backdrop=True) == {"FINISHED"}
    out = capfd.readouterr().out
    (report,) = validate(path)
    assert report["errors"] == 0, report["messages"]
    block, data = _backdrop(path, obj.name)
    assert block["mimeType"] == "image/vnd.radiance"
    # the view no accessor or image uses: the validator's one word on it is an info
    assert report["warnings"] == 0
    assert [m for m in report["messages"] if f"/bufferViews/{block['bufferView']}:" in m] == [
        f"info UNUSED_OBJECT /bufferViews/{block['bufferView']}: This object may be unused."]
    np.testing.assert_allclose(block["rotation"], [0.0, 0.0, TURN], atol=1e-6)
    np.testing.assert_allclose(block["mapping_rotation"], [[math.cos(MAPPING), -math.sin(MAPPING), 0.0],
                                                           [math.sin(MAPPING), math.cos(MAPPING), 0.0],
                                                           [0.0, 0.0, 1.0]], atol=1e-6)
    decoded, expected = _read_hdr(data), _expected(image)
    assert decoded.shape == expected.shape == (block["height"], block["width"], 3)
    assert block["width"] <= 1024 and block["height"] <= 512
    # RGBE: each channel within half a step of its exponent, at most 1/255.5 of its pixel's largest
    bound = expected.max(axis=2, keepdims=True) / 255.5 * (1 + 1e-4) + 1e-7
    bad = np.argwhere(np.abs(decoded - expected) > bound)
    assert not len(bad), [(tuple(i), decoded[tuple(i[:2])], expected[tuple(i[:2])]) for i in bad[:5]]
    found = REPORT.search(out)
    assert found, out
    assert (int(found[1]), int(found[2])) == (block["width"], block["height"])
    assert float(found[3]) == pytest.approx(len(data) / 2 ** 20, abs=0.05)


def test_without_the_transfer_nothing_is_written(baked, tmp_path):
    path = tmp_path / "refused.glb"
    with pytest.raises(RuntimeError, match="Include HDRI Backdrop needs Include Transfer"):
        bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=False, include_backdrop=True)
    assert not path.exists() and not list(tmp_path.iterdir())


def suzanne_exported(path, capfd, order=2):
    """A Suzanne baked unshadowed under the scene's World and exported to ``path`` with
    the backdrop: (the object, what the export printed)."""
    obj = scenes.suzanne(levels=0)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=order, effects="UNSHADOWED") == {"FINISHED"}
    capfd.readouterr()
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True, include_backdrop=True) == {"FINISHED"}
    return obj, capfd.readouterr().out


def test_a_flat_world_carries_none(scene, tmp_path, capfd):
    scenes.uniform_world(scene, (0.4, 0.5, 0.6))
    path = tmp_path / "flat.glb"
    obj, out = suzanne_exported(path, capfd)
    assert "one flat colour, with no image to show" in out
    assert Glb(path).extras(obj.name)["prt"]["backdrop"] is None


# --------------------------------------------------------------------- the viewer

def _srgb(linear):
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def _corner_patches(size=8, inset=6):
    """(row, column) slices of a patch in each corner of the screenshot."""
    h, w = VIEW["height"], VIEW["width"]
    return [(slice(r, r + size), slice(c, c + size))
            for r in (inset, h - inset - size) for c in (inset, w - inset - size)]


def _directions(rows, cols):
    """Blender world directions through the pixels (rows x cols) of CAMERA's view."""
    h, w = VIEW["height"], VIEW["width"]
    t = math.tan(math.radians(CAMERA["fov"]) / 2)
    y, x = np.meshgrid(np.arange(h)[rows] + 0.5, np.arange(w)[cols] + 0.5, indexing="ij")
    g = np.stack([(2 * x / w - 1) * t * w / h, (1 - 2 * y / h) * t, -np.ones_like(x)], axis=-1)  # glTF axes
    g /= np.linalg.norm(g, axis=-1, keepdims=True)
    return np.stack([g[..., 0], -g[..., 2], g[..., 1]], axis=-1)  # Blender (x, -z, y)


def _rz(t):
    return np.array([[math.cos(t), -math.sin(t), 0.0], [math.sin(t), math.cos(t), 0.0], [0.0, 0.0, 1.0]])


def _shown(expected, turn, stops, patch):
    """What the corner ``patch`` should show: the HDRI at each pixel's direction d =
    Mapping Rz(turn) w (Blender's), at the page's exposure, sRGB; the patch's mean."""
    d = _directions(*patch) @ (_rz(MAPPING) @ _rz(turn)).T
    u = 0.5 - np.arctan2(d[..., 1], d[..., 0]) / (2 * math.pi)
    v = 0.5 + np.arcsin(np.clip(d[..., 2], -1, 1)) / math.pi
    h, w = expected.shape[:2]
    rgb = expected[np.clip((v * h).astype(int), 0, h - 1), (u * w).astype(int) % w]
    return _srgb(rgb * 2.0 ** stops).mean(axis=(0, 1))


def test_the_viewer_opens_on_the_hdri(baked, tmp_path):
    obj, image = baked
    path = tmp_path / "backdrop.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(path), include_transfer=True, include_backdrop=True) == {"FINISHED"}
    turns = [TURN, TURN + 1.5]
    shots = [tmp_path / "turn0.png", tmp_path / "turn1.png"]
    job = {"loads": [{"file": path, "viewport": VIEW, "hidePanel": True, "camera": CAMERA, "angles": turns,
                      "screenshots": shots}]}
    (load,) = browser_viewer(job, tmp_path)["loads"]
    assert "error" not in load and load["errors"] == [], (load.get("error"), load["errors"])
    backdrop = load["opened"]["backdrop"]
    assert backdrop["mode"] == backdrop["shown"] == "hdri"
    block, _ = _backdrop(path, obj.name)
    assert backdrop["hdri"] == {"width": block["width"], "height": block["height"]}
    assert f"Backdrop: the file's HDRI, {block['width']} x {block['height']}" in load["status"]
    expected, stops = _expected(image), load["info"]["exposure"]
    pictured = []
    for turn, shot in zip(turns, shots, strict=True):
        rgb = mpimg.imread(str(shot))[:, :, :3].astype(np.float64)
        for patch in _corner_patches():
            want, got = _shown(expected, turn, stops, patch), rgb[patch].mean(axis=(0, 1))
            pictured.append((want, got))
            assert np.abs(want - got).max() < 0.1, (turn, patch, want, got)
    # a turn of the light turns the backdrop: the corners change, as the HDRI says they do
    (w0, g0), (w1, g1) = zip(*pictured[:4], strict=True), zip(*pictured[4:], strict=True)
    assert np.abs(np.array(g1) - np.array(g0)).max() > 0.05
    assert np.abs((np.array(g1) - np.array(g0)) - (np.array(w1) - np.array(w0))).max() < 0.1
