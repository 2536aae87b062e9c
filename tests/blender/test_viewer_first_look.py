"""The browser viewer's first look at the demo (issue 21), at 1280 x 800 in headless
Chromium: the exposure it opens at (the file's when the relit colours fit under it, else
the brightest 1 % of the vertices at 0.9, as tests/scripts/demo.py chooses), checked
against an independent relight of the file (tests/gltf/relight.mjs); the mesh's pixels a
real spread of tones, not clipped; the default backdrop a neutral grey; the SH sky,
Hanning-windowed as prt/sh.py windows, without the unwindowed sky's negative lobes."""

import math
import subprocess
import sys

import numpy as np
import pygltflib
import pytest
from matplotlib import image as mpimg
from scipy import ndimage

from prt import sh

from gltf_readers import browser_viewer, node_relight
from installed import ROOT

VIEW = {"width": 1280, "height": 800}


def _demo(folder):
    """tests/scripts/demo.py, small and fast (as test_demo runs it): its demo.glb."""
    cmd = [sys.executable, str(ROOT / "tests/scripts/demo.py"), "--output", str(folder), "--subdivisions", "1",
           "--samples", "2", "--resolution", "96"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if run.returncode != 0:
        pytest.fail(f"the demo failed ({run.returncode}):\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}")
    return folder / "demo.glb"


def _with_exposure(src, dst, stops):
    """A copy of ``src`` whose extras.prt.exposure is ``stops``, or none (None)."""
    gltf = pygltflib.GLTF2().load(str(src))
    for node in gltf.nodes:
        prt = (node.extras or {}).get("prt")
        if prt:
            prt.pop("exposure")
            if stops is not None:
                prt["exposure"] = stops
    gltf.save_binary(str(dst))
    return dst


@pytest.fixture(scope="module")
def looked(tmp_path_factory):
    folder = tmp_path_factory.mktemp("first_look")
    demo = _demo(folder)
    files = {"demo": demo, "none": _with_exposure(demo, folder / "none.glb", None),
             "bright": _with_exposure(demo, folder / "bright.glb", 2.0)}
    shot = {"viewport": VIEW, "hidePanel": True, "angles": [0.0]}
    loads = [{**shot, "file": demo, "screenshot": folder / "neutral.png",
              "backdrops": [{"mode": "sky", "screenshot": folder / "sky.png"},
                            {"mode": "sky-unwindowed", "screenshot": folder / "raw.png"}]},
             {**shot, "file": demo, "exposure": 0.0, "screenshot": folder / "exposure0.png"},
             {"file": files["none"], "angles": [0.0]}, {"file": files["bright"], "angles": [0.0]}]
    report = browser_viewer({"loads": loads}, folder)
    for load in report["loads"]:
        assert "error" not in load and load["errors"] == [], (load.get("error"), load["errors"])
    loads = dict(zip(["demo", "exposure0", "none", "bright"], report["loads"], strict=True))
    return {"folder": folder, "files": files, "loads": loads}


def _rgb(png):
    return mpimg.imread(str(png))[:, :, :3].astype(np.float64)


def _mesh_mask(rgb):
    """The pixels that are not the neutral backdrop: it is grey, the same across each row
    (its value read at the row's left and right ends), so the mesh is where a pixel differs
    from its row's grey; widened by 3 pixels to take in the antialiased edge."""
    grey = np.median(np.concatenate([rgb[:, :40], rgb[:, -40:]], axis=1), axis=1)  # (H, 3)
    differs = np.abs(rgb - grey[:, None, :]).max(axis=2) > 2.5 / 255
    return ndimage.binary_dilation(differs, iterations=3), differs


def _gain_and_exposure(path):
    """The file's gain (2^exposure: relight.mjs's colours are after it) and its exposure."""
    gltf = pygltflib.GLTF2().load(str(path))
    (prt,) = [n.extras["prt"] for n in gltf.nodes if (n.extras or {}).get("prt")]
    return prt["gain"], prt.get("exposure")


# ---------------------------------------------------------------- the exposure

@pytest.mark.parametrize("case", ["demo", "none", "bright"])
def test_the_page_opens_at_an_exposure_that_keeps_the_mesh_out_of_clipping(looked, case, tmp_path):
    """The demo's own -0.91 stops fit (the brightest 1 % below 1): the page keeps it. A copy
    without extras.prt.exposure, and one at +2 stops (which clips), open at the exposure
    that puts the brightest 1 % of the vertices at 0.9, from relight.mjs's colours."""
    gain, file_stops = _gain_and_exposure(looked["files"][case])
    # An independent relight from the file (the SH light, the lights' unshadowed cosine term, their bounce).
    relit = np.concatenate([rgb for _, _, rgb in node_relight(looked["files"][case], 0.0, tmp_path).values()])
    top = float(np.percentile((relit / gain).max(axis=1), 99))
    choice = looked["loads"][case]["opened"]["exposureChoice"]
    assert looked["loads"][case]["opened"]["exposure"] == choice["stops"]
    assert choice["top"] == pytest.approx(top, rel=0.01)
    if case == "demo":
        assert top * 2.0 ** file_stops <= 1.0  # the file's fits
        assert choice["source"] == "file" and choice["stops"] == pytest.approx(file_stops, abs=1e-6)
        assert "the file's" in choice["why"]
    else:
        assert choice["source"] == "chosen" and "chosen" in choice["why"]
        assert choice["stops"] == pytest.approx(math.log2(0.9 / top), abs=0.02)
        assert ("gives none" if case == "none" else "would clip") in choice["why"]
    if case == "bright":
        assert choice["clipped"] > 0.05  # +2 stops clip a real share of the vertices


def test_an_exposure_set_explicitly_is_the_one_shown(looked):
    assert looked["loads"]["exposure0"]["info"]["exposure"] == 0.0
    assert looked["loads"]["exposure0"]["opened"]["exposure"] != 0.0


def test_the_mesh_shows_a_spread_of_tones_not_white(looked):
    """At the exposure the page opens at, few of the mesh's pixels are at 255 in any channel
    and its tones spread; at exposure 0 (what the page showed before) many are clipped
    (47 % under Blender 5.0's demo, 20 % under 4.2's; held above 10 %, five times the limit)."""
    rgb = _rgb(looked["folder"] / "neutral.png")
    _, mesh = _mesh_mask(rgb)
    assert mesh.mean() > 0.05  # the head fills a good part of the view
    pixels = rgb[mesh]
    clipped = (pixels >= 254.5 / 255).any(axis=1).mean()
    luminance = pixels @ [0.2126, 0.7152, 0.0722]
    spread = np.percentile(luminance, 95) - np.percentile(luminance, 5)
    white = _rgb(looked["folder"] / "exposure0.png")[mesh]
    white_clipped = (white >= 254.5 / 255).any(axis=1).mean()
    print(f"mesh pixels {mesh.sum()}: at 255 {clipped:.2%} (exposure 0: {white_clipped:.2%}), "
          f"5-95 % luminance spread {spread:.3f}")
    assert clipped < 0.02 and spread > 0.15
    assert white_clipped > 0.1  # the check can fail: exposure 0 is the near-white head


# ---------------------------------------------------------------- the backdrop

def test_the_default_backdrop_is_a_neutral_grey(looked):
    """Behind the mesh: grey (no saturation), neither black nor white, lighter at the top."""
    rgb = _rgb(looked["folder"] / "neutral.png")
    assert looked["loads"]["demo"]["opened"]["backdrop"]["shown"] == "neutral"
    around = ~_mesh_mask(rgb)[0]
    back = rgb[around]
    assert (back.max(axis=1) - back.min(axis=1)).max() <= 1.5 / 255
    assert back.min() > 0.1 and back.max() < 0.4
    assert rgb[:20, :40].mean() > rgb[-20:, :40].mean() + 0.1  # lighter at the top


def _sky_pixels(looked, png):
    rgb = _rgb(looked["folder"] / png)
    return rgb[~_mesh_mask(_rgb(looked["folder"] / "neutral.png"))[0]]


def test_the_windowed_sky_has_no_black_or_negative_blotches(looked):
    """The unwindowed sky at order 5 swings below zero (a channel drawn at 0: the red and
    black blotches) over a good part of the view; Hanning-windowed, no pixel has a channel
    at 0, and the sky is not flat."""
    raw, windowed = _sky_pixels(looked, "raw.png"), _sky_pixels(looked, "sky.png")
    at_zero = (raw <= 0.5 / 255).any(axis=1).mean()
    print(f"backdrop pixels with a channel at 0: unwindowed {at_zero:.1%}, windowed "
          f"{(windowed <= 0.5 / 255).any(axis=1).mean():.1%}; windowed min {windowed.min() * 255:.1f}/255")
    assert at_zero > 0.05
    assert windowed.min() >= 2.0 / 255
    assert windowed.std(axis=0).max() > 0.01  # a sky, not a flat fill
    assert [b["shown"] for b in looked["loads"]["demo"]["backdrops"]] == ["sky", "sky-unwindowed"]


def test_the_sky_window_is_the_add_ons_hanning_and_lifts_the_minimum_to_zero(looked):
    """The page's window against prt/sh.py: its Hanning factors are sh.window(order,
    "hanning"), and the file's environment, windowed by the page's factors, evaluated by
    prt.sh on 100,000 random directions, is nowhere below zero beyond 1 % of its mean, where
    unwindowed it dips below a fifth of it."""
    window = looked["loads"]["demo"]["opened"]["backdrop"]["window"]
    order = len(window["bands"])
    np.testing.assert_allclose(window["hanning"], sh.window(order, "hanning"), atol=1e-12)
    gltf = pygltflib.GLTF2().load(str(looked["files"]["demo"]))
    (prt,) = [n.extras["prt"] for n in gltf.nodes if (n.extras or {}).get("prt")]
    env = np.array(prt["light"]["environment"])[: order * order]
    dirs = np.random.default_rng(7).normal(size=(100_000, 3))
    basis = sh.basis(dirs / np.linalg.norm(dirs, axis=1)[:, None], order)
    mean = env[0] * 0.5 / math.sqrt(math.pi)  # band 0: the sky's mean
    windowed = basis @ (env * sh.per_coefficient(np.array(window["bands"]), order)[:, None])
    unwindowed = basis @ env
    assert (windowed.min(axis=0) > -0.01 * mean).all(), windowed.min(axis=0)
    assert (unwindowed.min(axis=0) < -0.2 * mean).any()
    assert 0.5 < window["lift"] <= 1.0
