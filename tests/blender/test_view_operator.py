"""bpy.ops.prt.view: the viewer bundled in the extension (viewer/site/ of the installed
zip) served on 127.0.0.1 with the baked meshes' export, read back over HTTP, refused
outside the bundle, stopped when idle, and opened in headless Chromium with nothing
but the bundle's files (tests/gltf/viewer.mjs, its server swapped for this one)."""

import http.client
import re
import socket
import subprocess
import sys
import time
import urllib.request
import zipfile

import addon_utils
import bpy
import pygltflib
import pytest

import bundle_viewer
import scenes
from gltf_readers import NODE_DIR, browser_viewer
from installed import MODULE, ROOT, zip_path

REPORT = re.compile(r"PRT viewer: (http://127\.0\.0\.1:(\d+)/\?file=model\.glb) \(stops after ([\d.]+) min idle\)")


def _server_module():
    return sys.modules[MODULE].operators.viewer.viewer_server


@pytest.fixture
def baked(scene):
    """A sphere baked under forest.exr (the SH path alone), selected."""
    scenes.world_with_hdri(scene, "forest")
    scene.prt.light_extraction = "NONE"
    obj = scenes.smooth_sphere(segments=24, rings=12)
    scenes.select_only(obj)
    assert bpy.ops.prt.bake(order=3, effects="UNSHADOWED") == {"FINISHED"}
    return obj


def _view(capfd, **options) -> str:
    """The URL bpy.ops.prt.view reports."""
    capfd.readouterr()
    assert bpy.ops.prt.view(open_browser=False, **options) == {"FINISHED"}
    found = REPORT.search(capfd.readouterr().out)
    assert found, "no 'PRT viewer: <url>' report"
    return found.group(1)


def _get(url: str, path: str, host: str | None = None) -> tuple[int, dict, bytes]:
    """(status, headers, body) of GET ``path`` sent as it is (no client-side normalising)."""
    port = int(url.split(":")[2].split("/")[0])
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.request("GET", path, headers={"Host": host} if host else {})
    response = conn.getresponse()
    body = response.read()
    conn.close()
    return response.status, dict(response.getheaders()), body


def test_the_zip_carries_the_bundle_and_not_the_checkouts_viewer(tmp_path):
    package = zipfile.ZipFile(zip_path())
    names = [n for n in package.namelist() if n.startswith("viewer/") and not n.endswith("/")]
    assert names and all(n.startswith("viewer/site/") for n in names), names
    site = sorted(n.removeprefix("viewer/site/") for n in names)
    package.extractall(tmp_path, members=names)  # the page as the zip holds it, not the checkout's viewer/
    loaded = bundle_viewer.page_files(tmp_path / "viewer" / "site")
    assert site == loaded, "the zip's bundle is not exactly the files its own page loads"
    for needed in ("index.html", "src/main.js", "src/viewer.js", "src/relight.wasm", "node_modules/three/LICENSE",
                   "node_modules/three/build/three.module.js", "node_modules/three/build/three.core.js",
                   "node_modules/three/examples/jsm/loaders/GLTFLoader.js",
                   "node_modules/three/examples/jsm/utils/BufferGeometryUtils.js",
                   "node_modules/three/examples/jsm/libs/meshopt_decoder.module.js",
                   "node_modules/three/examples/jsm/libs/draco/draco_decoder.wasm",
                   "node_modules/three/examples/jsm/libs/draco/draco_wasm_wrapper.js"):
        assert needed in site
    assert not [n for n in site if n.endswith((".mjs", ".wat", "package.json", "package-lock.json"))]
    assert not [n for n in site if n.startswith("node_modules/") and not n.startswith("node_modules/three/")]


def test_the_served_folder_is_the_installed_extensions_bundle(addon):
    site = _server_module().SITE
    assert site.is_relative_to(bundle_viewer.pathlib.Path(addon.__file__).parent), site
    assert not site.is_relative_to(ROOT)


def test_view_serves_the_page_its_modules_and_the_export_with_its_transfer(baked, capfd, tmp_path):
    capfd.readouterr()
    assert bpy.ops.prt.view(open_browser=False) == {"FINISHED"}
    url, port, minutes = REPORT.search(capfd.readouterr().out).groups()
    assert int(port) == _server_module().current().port and minutes == "30"
    status, headers, page = _get(url, "/?file=model.glb")
    assert status == 200 and headers["Content-Type"].startswith("text/html") and b"importmap" in page
    assert headers["Cache-Control"] == "no-store"
    site = _server_module().SITE
    files = bundle_viewer.page_files(site)  # every module the page imports, found from the served copy
    assert len(files) > 15
    for name in files:
        status, headers, body = _get(url, "/" + name)
        assert status == 200, name
        assert body == (site / name).read_bytes()
        if name.endswith(".js"):
            assert headers["Content-Type"].startswith("text/javascript"), name
        if name.endswith(".wasm"):
            assert headers["Content-Type"] == "application/wasm", name
    with urllib.request.urlopen(url.split("?")[0] + "model.glb", timeout=10) as response:
        assert response.headers["Content-Type"] == "model/gltf-binary"
        (tmp_path / "got.glb").write_bytes(response.read())
    document = sys.modules[MODULE].prt.gltf.read_glb_json(str(tmp_path / "got.glb"))
    pygltflib.GLTF2().load(str(tmp_path / "got.glb"))  # an independent reader takes it too
    prt = [n["extras"]["prt"] for n in document["nodes"] if "prt" in n.get("extras", {})]
    assert len(prt) == 1 and prt[0]["format"] == "prt-bake" and prt[0]["order"] == 3
    attributes = document["meshes"][0]["primitives"][0]["attributes"]
    assert [a for a in attributes if a.startswith("_PRT_")], attributes


@pytest.mark.parametrize("path", ["/../blender_manifest.toml", "/%2e%2e/blender_manifest.toml",
                                  "/%2e%2e%2fblender_manifest.toml", "/src/../../blender_manifest.toml",
                                  "/..%5cblender_manifest.toml", "/.hidden", "/%ff", "/nothing.js", "/src/"])
def test_nothing_outside_the_bundle_is_served(baked, capfd, path):
    url = _view(capfd)
    status, _, body = _get(url, path)
    assert status == 404 and b"[build]" not in body


def test_another_host_name_is_refused(baked, capfd):
    status, _, _ = _get(_view(capfd), "/index.html", host="attacker.example:80")
    assert status == 403


def test_it_listens_on_the_loopback_only(baked, capfd):
    url = _view(capfd)
    server = _server_module().current()
    assert server._http.server_address[0] == "127.0.0.1"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:  # this machine's outward address, if any
        try:
            probe.connect(("192.0.2.1", 9))  # TEST-NET-1: nothing is sent
            outward = probe.getsockname()[0]
        except OSError:
            outward = None
    if outward and not outward.startswith("127."):
        with pytest.raises(OSError):
            socket.create_connection((outward, server.port), timeout=2).close()
    assert _get(url, "/")[0] == 200


def test_a_second_view_reuses_the_server_and_swaps_the_file(baked, capfd, tmp_path):
    first = _view(capfd)
    given = tmp_path / "given.glb"
    assert bpy.ops.prt.export_gltf(filepath=str(given), include_transfer=True) == {"FINISHED"}
    second = _view(capfd, filepath=str(given))
    assert second == first
    assert _get(second, "/model.glb")[2] == given.read_bytes()


def test_it_stops_after_the_idle_time(baked, capfd, monkeypatch):
    server_module = _server_module()
    server_module.stop()
    monkeypatch.setattr(server_module, "IDLE_SECONDS", 0.6)
    url = _view(capfd)
    assert _get(url, "/")[0] == 200
    time.sleep(0.3)
    assert _get(url, "/")[0] == 200  # a request keeps it up
    time.sleep(2.0)
    assert server_module.current() is None
    with pytest.raises(OSError):
        _get(url, "/")
    server_module.stop()


@pytest.mark.parametrize("name, content, message", [
    ("missing.glb", None, "no such file"),
    ("notes.txt", b"hello", "not a .glb file"),
    ("fake.glb", b"not a glb at all", "is not a binary glTF"),
])
def test_a_bad_file_path_is_a_clear_error_and_writes_nothing(scene, tmp_path, name, content, message):
    if content is not None:
        (tmp_path / name).write_bytes(content)
    before = sorted(p.name for p in tmp_path.iterdir())
    served = _server_module().current()
    served_files = dict(served.files) if served else {}
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.prt.view(filepath=str(tmp_path / name), open_browser=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert (dict(served.files) if served else {}) == served_files


def test_nothing_baked_says_to_bake(scene):
    bpy.ops.mesh.primitive_cube_add()
    with pytest.raises(RuntimeError, match="bake"):
        bpy.ops.prt.view(open_browser=False)


def test_the_page_relights_from_the_bundle_alone_in_chromium(baked, capfd, tmp_path):
    """tests/gltf/viewer.mjs as the other viewer tests run it, but its server module
    (viewer/serve.mjs, which serves the checkout's viewer/) resolved to a stand-in that
    hands it this server's URL: the page, three.js and the decoders come from the
    installed bundle only. The export, and its Draco and meshopt versions, each relight."""
    url = _view(capfd)
    glb = _server_module().current().files["/model.glb"]
    transform = NODE_DIR / "node_modules" / ".bin" / "gltf-transform"
    files = [glb]
    for name, args in (("draco", ["draco"]), ("meshopt", ["meshopt"])):
        files.append(tmp_path / f"{name}.glb")
        subprocess.run([str(transform), args[0], str(glb), str(files[-1]), *args[1:]], check=True,
                       capture_output=True, timeout=300)
    server = _server_module().current()
    for i, path in enumerate(files):
        server.files[f"/files/{i}.glb"] = path  # the driver's URL for its i-th load
    report = browser_viewer({"loads": [{"file": p, "angles": [0.0, 1.5]} for p in files]}, tmp_path, served_at=url)
    for path, load in zip(files, report["loads"], strict=True):
        assert not load.get("error") and load["errors"] == [], (path.name, load.get("error"), load["errors"])
        mesh = load["meshes"][0]
        assert mesh["prt"], path.name
        first, turned = mesh["colors"]
        assert len(first) == len(turned) > 0
        assert max(abs(a - b) for a, b in zip(first, turned, strict=True)) > 1e-3, f"{path.name}: not relit"


def test_disabling_the_addon_stops_the_server_and_removes_its_export(baked, capfd):
    """Unregister (as Blender quitting runs, through atexit) closes the port and removes
    the temporary .glb the view exported."""
    url = _view(capfd)
    port = int(url.split(":")[2].split("/")[0])
    exported = _server_module().current().files["/model.glb"]
    assert exported.is_file()
    addon_utils.disable(MODULE, default_set=True)
    try:
        with pytest.raises(ConnectionRefusedError):
            socket.create_connection(("127.0.0.1", port), timeout=2).close()
        assert not exported.exists()
    finally:
        addon_utils.enable(MODULE, default_set=True)
    assert hasattr(bpy.types, "PRT_OT_view")


def test_a_view_after_the_idle_stop_gets_a_server_that_runs(addon, tmp_path):
    """A stopped server takes no file (``serve`` is False under the lock its idle stop
    holds), so ``view`` starts another rather than report a URL no one serves."""
    module = _server_module()
    glb = tmp_path / "any.glb"
    glb.write_bytes(b"glTF")
    first = module.view(glb)
    first.stop()
    assert first.serve(glb) is False
    second = module.view(glb)
    try:
        assert second is not first and second.running and module.current() is second
        assert second.files["/model.glb"] == glb.resolve()
    finally:
        module.stop()
