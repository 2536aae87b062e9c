"""The README's first command stays true: the demo writes a baked .blend, a .glb with
COLOR_0 and the transfer, and a picture. Run in a subprocess, as `make demo` runs it."""

import json
import pathlib
import struct
import subprocess
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _glb_json(path: pathlib.Path) -> dict:
    data = path.read_bytes()
    magic, version, _ = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2
    length, kind = struct.unpack_from("<I4s", data, 12)
    assert kind == b"JSON"
    return json.loads(data[20:20 + length])


def test_demo_writes_blend_glb_and_png(tmp_path):
    cmd = [sys.executable, str(ROOT / "tests/scripts/demo.py"), "--output", str(tmp_path),
           "--subdivisions", "1", "--samples", "2", "--resolution", "64"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "bake PRT" in run.stdout and "done in" in run.stdout
    for name in ("demo.blend", "demo.glb", "demo.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert (tmp_path / "demo.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    gltf = _glb_json(tmp_path / "demo.glb")
    attributes = gltf["meshes"][0]["primitives"][0]["attributes"]
    assert {"COLOR_0", "POSITION", "_PRT_000", "_PRT_024"} <= set(attributes)
    prt = gltf["nodes"][0]["extras"]["prt"]
    assert prt["format"] == "prt-bake" and prt["order"] == 5 and len(prt["light"]["local"]) == 25


def test_demo_blend_keeps_the_bake(tmp_path):
    """The saved .blend, opened in a fresh Blender, still holds transfer and colours."""
    subprocess.run([sys.executable, str(ROOT / "tests/scripts/demo.py"), "--output", str(tmp_path),
                    "--subdivisions", "0", "--samples", "1", "--resolution", "32"],
                   check=True, capture_output=True, timeout=600)
    probe = (
        "import bpy, numpy as np\n"
        f"bpy.ops.wm.open_mainfile(filepath={str(tmp_path / 'demo.blend')!r})\n"
        "m = bpy.data.objects['Suzanne'].data\n"
        "names = [a.name for a in m.attributes if a.name.startswith('_prt_')]\n"
        "c = np.empty(len(m.vertices) * 4, np.float32); m.color_attributes['PRT'].data.foreach_get('color', c)\n"
        "print('COEFFS', len(names), 'FINITE', bool(np.isfinite(c).all()), 'MEAN', float(c.reshape(-1, 4)[:, :3].mean()))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    line = next(l for l in out.stdout.splitlines() if l.startswith("COEFFS"))
    words = line.split()
    assert words[1] == "25" and words[3] == "True" and float(words[5]) > 0.1
