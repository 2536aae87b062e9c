"""Independent readers of the exported .glb for the export tests: pygltflib in Python,
the Khronos validator and a @gltf-transform relight in Node (tests/gltf)."""

import json
import os
import pathlib
import shutil
import subprocess

import numpy as np
import pygltflib
import pytest
from scipy.spatial import cKDTree

import model_files
from installed import ROOT

NODE_DIR = ROOT / "tests" / "gltf"
VIEWER_DIR = ROOT / "viewer"

# glTF (x, y, z) = Blender (x, z, -y): Blender (x, y, z) = glTF (x, -z, y).
GLTF_TO_BLENDER = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def model(name: str) -> pathlib.Path:
    try:
        return model_files.path(name)
    except FileNotFoundError as err:
        pytest.fail(str(err))


def _packages() -> list:
    """(folder as `make` names it, folder now, the packages the tests need there)."""
    return [("tests/gltf", NODE_DIR, ("gltf-validator", "@gltf-transform/core", "@gltf-transform/extensions",
                                      "puppeteer-core")),
            ("viewer", VIEWER_DIR, ("three",))]


def node(script: str, *args, timeout: float = 300, env: dict | None = None) -> str:
    """stdout of ``node tests/gltf/<script> args``; fails (never skips) without the
    Node packages, which `make test` installs."""
    if shutil.which("node") is None:
        pytest.fail("node is not on PATH: install Node.js 18 or later, then run `make test`")
    for where, folder, packages in _packages():
        for package in packages:
            if not (folder / "node_modules" / package).is_dir():
                pytest.fail(f"{where}/node_modules/{package} is missing: run `make test` "
                            f"(it runs `npm ci --prefix {where}`)")
    run = subprocess.run(["node", str(NODE_DIR / script), *map(str, args)], capture_output=True, text=True,
                         timeout=timeout, env=env)
    assert run.returncode == 0, run.stderr[-3000:]
    return run.stdout


def browser_viewer(job: dict, tmp_path, served_at: str = "") -> dict:
    """tests/gltf/viewer.mjs: ``job``'s files opened in the browser viewer (viewer/) in
    headless Chromium; its report (see the script). Fails when Chromium is missing.
    ``served_at``: the URL of a viewer already served (the extension's own server),
    which serves each load's file at /files/<i>.glb: the driver's server module
    (viewer/serve.mjs) is resolved, through a Node loader hook, to a stand-in handing it
    that URL, so the page and everything it loads come from that server alone."""
    job_path, out = tmp_path / "viewer-job.json", tmp_path / "viewer-out.json"
    job_path.write_text(json.dumps(job, default=str))
    node("viewer.mjs", job_path, out, timeout=900, env=_served_by(served_at, tmp_path) if served_at else None)
    if served_at:
        assert _marker(tmp_path).is_file(), "the driver did not take the stand-in server: it served viewer/"
    return json.loads(out.read_text())


def _marker(tmp_path) -> pathlib.Path:
    return tmp_path / "stand-in-used"


def _served_by(url: str, tmp_path) -> dict:
    """The environment under which viewer.mjs's ``startServer`` returns ``url``."""
    stand_in = tmp_path / "serve-stand-in.mjs"
    stand_in.write_text(f"import {{ writeFileSync }} from 'node:fs';\n"
                        f"export async function startServer() {{ writeFileSync({str(_marker(tmp_path))!r}, 'yes');\n"
                        f"  return {{ server: {{ close() {{}} }}, url: {url!r} }}; }}\n")
    hooks = tmp_path / "hooks.mjs"
    hooks.write_text("export async function resolve(specifier, context, next) {\n"
                     "  if (specifier.endsWith('/viewer/serve.mjs'))\n"
                     f"    return {{ url: {stand_in.as_uri()!r}, shortCircuit: true }};\n"
                     "  return next(specifier, context);\n}\n")
    register = tmp_path / "register.mjs"
    register.write_text(f"import {{ register }} from 'node:module';\nregister({hooks.as_uri()!r});\n")
    return dict(os.environ, NODE_OPTIONS=f"--import={register.as_uri()}")


def not_blank(png) -> bool:
    """A screenshot with something in it: the middle (where the viewer frames the file)
    differs from the top and bottom edges, and shows a spread of values."""
    from matplotlib import image as mpimg
    rgb = mpimg.imread(str(png))[:, :, :3].astype(np.float64)
    h, w = rgb.shape[:2]
    middle = rgb[h // 3: 2 * h // 3, w // 3: 2 * w // 3]
    border = np.concatenate([rgb[:8].reshape(-1, 3), rgb[-8:].reshape(-1, 3)])
    return bool(np.abs(middle.mean(axis=(0, 1)) - border.mean(axis=0)).max() > 0.02 and middle.std() > 0.01)


def validate(*paths) -> list:
    """The Khronos glTF-Validator's report of each file: errors, warnings, messages."""
    return json.loads(node("validate.mjs", *paths))


def node_relight(path, angle: float, tmp_path) -> dict:
    """tests/gltf/relight.mjs: per node name, (glTF positions, COLOR_0, relit RGB)."""
    out = tmp_path / "relit.json"
    node("relight.mjs", path, angle, out)
    result = {}
    for n in json.loads(out.read_text())["nodes"]:
        parts = [[np.array(p[k], dtype=np.float64).reshape(-1, 3) for k in ("positions", "color0", "relit")]
                 for p in n["primitives"]]
        result[n["name"]] = tuple(np.concatenate(cols) for cols in zip(*parts, strict=True))
    return result


class Glb:
    """A .glb read with pygltflib: accessors as numpy arrays, by node name."""

    def __init__(self, path):
        self.gltf = pygltflib.GLTF2().load(str(path))
        self.blob = self.gltf.binary_blob()

    _COMPONENTS = {5126: np.float32, 5123: np.uint16, 5121: np.uint8, 5125: np.uint32}
    _WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}

    def accessor(self, index: int) -> np.ndarray:
        acc = self.gltf.accessors[index]
        view = self.gltf.bufferViews[acc.bufferView]
        dtype = np.dtype(self._COMPONENTS[acc.componentType])
        width = self._WIDTH[acc.type]
        stride = view.byteStride or dtype.itemsize * width
        start = (view.byteOffset or 0) + (acc.byteOffset or 0)
        raw = np.frombuffer(self.blob, dtype=np.uint8, count=stride * (acc.count - 1) + dtype.itemsize * width,
                            offset=start)
        rows = np.lib.stride_tricks.as_strided(raw, shape=(acc.count, dtype.itemsize * width), strides=(stride, 1))
        values = np.ascontiguousarray(rows).view(dtype).reshape(acc.count, width).astype(np.float64)
        if acc.normalized:
            values /= np.iinfo(dtype).max
        return values

    def nodes(self) -> dict:
        return {n.name: n for n in self.gltf.nodes if n.mesh is not None}

    def attribute(self, node_name: str, name: str) -> np.ndarray:
        """One attribute of every primitive of the node's mesh, stacked."""
        mesh = self.gltf.meshes[self.nodes()[node_name].mesh]
        return np.concatenate([self.accessor(vars(p.attributes)[name]) for p in mesh.primitives])

    def custom_attributes(self, node_name: str) -> set:
        mesh = self.gltf.meshes[self.nodes()[node_name].mesh]
        return {k for p in mesh.primitives for k, v in vars(p.attributes).items()
                if k.startswith("_") and v is not None}

    def extras(self, node_name: str) -> dict:
        return self.nodes()[node_name].extras or {}


def to_blender(gltf_vectors: np.ndarray) -> np.ndarray:
    return gltf_vectors @ GLTF_TO_BLENDER.T


def matched(positions, values, blender_positions, blender_values, tol: float = 1e-5) -> np.ndarray:
    """Blender's values for each vertex of a file, by position (both object-local in
    Blender's axes: convert glTF positions with ``to_blender``): glTF splits vertices at
    seams, so several map to one. Where Blender has more than one vertex at a position
    (Suzanne does), the one closest in value."""
    positions = np.asarray(positions, dtype=np.float64)
    k = min(4, len(blender_positions))
    dist, index = cKDTree(blender_positions).query(positions, k=k)
    dist, index = dist.reshape(len(positions), k), index.reshape(len(positions), k)
    reach = tol * max(np.abs(blender_positions).max(), 1e-9)
    assert dist[:, 0].max() <= reach, f"a vertex of the file is {dist[:, 0].max():.3g} from every Blender vertex"
    candidates = np.asarray(blender_values)[index]  # (N, k, C)
    gap = np.abs(candidates - np.asarray(values)[:, None, :]).max(axis=2)
    gap[dist > reach] = np.inf
    return candidates[np.arange(len(positions)), gap.argmin(axis=1)]
