"""Blender's eight bundled HDRIs (suns up to 35,000) through the installed ``prt``: finite
coefficients at every order up to 30, the two lowest bands equal to closed-form pixel
integrals, bad pixels mended and counted exactly, every ringing window reducing the
negative light of the reconstruction, and float32 transfer relit within 1e-5.

Here and not in tests/core because only Blender reads the EXRs. References are the
test's own: closed-form integrals over each pixel's area for bands 0 and 1, scipy's SH
(tests/core/sh_reference) on an exact quadrature for the reconstruction. ``-s`` prints
the negative shares and the float32 errors."""

import glob
import math
import os

import bpy
import numpy as np
import pytest

import meshes  # independent helpers of the core tests, no prt inside
import scenes
import sh_reference as ref

DAMPING_WINDOWS = ("hanning", "lanczos", "sloan")
SUN = 1000.0  # an HDRI "with a sun" has a pixel brighter than this


@pytest.fixture(scope="module")
def prt(addon):
    return addon.prt


@pytest.fixture(scope="module")
def hdris(addon):
    """name -> (H, W, 3) float32 radiance, row 0 at the bottom, as Image.pixels holds it."""
    out = {}
    for name in scenes.HDRIS:
        image = bpy.data.images.load(scenes.hdri_path(name))
        width, height = image.size
        flat = np.empty(width * height * image.channels, dtype=np.float32)
        image.pixels.foreach_get(flat)
        out[name] = flat.reshape(height, width, image.channels)[:, :, :3].copy()
        bpy.data.images.remove(image)
    return out


def _mended(img):
    """What the projection must see: NaN, Inf and negative values as 0 (float64)."""
    img = np.array(img, dtype=np.float64)
    img[~np.isfinite(img) | (img < 0.0)] = 0.0
    return img


def _bad_pixel_count(img):
    return int(np.count_nonzero((~np.isfinite(img) | (img < 0.0)).any(axis=2)))


def _low_bands(img):
    """Bands 0 and 1 (4, C) of an image constant over each pixel, by closed-form
    integrals of 1, z, sqrt(1 - z^2) cos(phi), sqrt(1 - z^2) sin(phi) over each pixel."""
    height, width = img.shape[:2]
    z = -np.cos(math.pi * np.arange(height + 1) / height)  # row edges, bottom first
    z0, z1 = z[:-1], z[1:]
    g = lambda x: (x * np.sqrt(np.maximum(1.0 - x * x, 0.0)) + np.arcsin(x)) / 2.0  # noqa: E731
    half = math.pi / width
    phi = (0.5 - (np.arange(width) + 0.5) / width) * 2.0 * math.pi  # column centres
    k0, k1 = 1.0 / math.sqrt(4.0 * math.pi), math.sqrt(3.0 / (4.0 * math.pi))
    rows_cols = [
        (k0 * (z1 - z0), np.full(width, 2.0 * half)),                        # y_0^0
        (-k1 * (g(z1) - g(z0)), 2.0 * np.sin(phi) * math.sin(half)),         # y_1^-1 = -k1 y
        (k1 * (z1 ** 2 - z0 ** 2) / 2.0, np.full(width, 2.0 * half)),        # y_1^0  =  k1 z
        (-k1 * (g(z1) - g(z0)), 2.0 * np.cos(phi) * math.sin(half)),         # y_1^1  = -k1 x
    ]
    return np.stack([np.einsum("h,w,hwc->c", r, c, img) for r, c in rows_cols])


def test_the_bundled_hdris_are_all_here_with_their_suns(hdris):
    files = glob.glob(os.path.join(bpy.utils.system_resource("DATAFILES"), "studiolights", "world", "*.exr"))
    assert sorted(os.path.basename(f)[:-4] for f in files) == sorted(scenes.HDRIS)
    assert max(float(img.max()) for img in hdris.values()) > 30000.0
    assert sum(float(img.max()) > SUN for img in hdris.values()) >= 5


@pytest.mark.parametrize("name", scenes.HDRIS)
def test_every_hdri_projects_to_finite_coefficients(prt, hdris, name):
    img = hdris[name]
    reference = _low_bands(_mended(img))
    for order in (1, 2, 3, 5, 8, 12, 30):
        coeffs = prt.envmap.project_equirect(img, order)
        assert coeffs.shape == (order * order, 3) and np.all(np.isfinite(coeffs)), order
        for kind in DAMPING_WINDOWS:
            windowed = prt.envmap.project_equirect(img, order, window=prt.sh.window(order, kind))
            assert np.all(np.isfinite(windowed)), (order, kind)
        # band 0 (the mean) and band 1 against the closed-form pixel integrals
        low = min(order * order, 4)
        np.testing.assert_allclose(coeffs[:low], reference[:low], rtol=0, atol=1e-10 * np.abs(reference).max())


@pytest.mark.parametrize("name", scenes.HDRIS)
def test_bad_pixels_are_mended_and_counted(prt, hdris, name):
    clean = hdris[name]
    rng = np.random.default_rng(sum(map(ord, name)))
    height, width = clean.shape[:2]
    already = _bad_pixel_count(clean)  # a few bundled HDRIs hold tiny negative values
    good = np.flatnonzero(~(~np.isfinite(clean) | (clean < 0.0)).any(axis=2))
    picks = rng.choice(good, 40, replace=False)
    img = clean.copy()
    for flat in picks:
        i, j = divmod(int(flat), width)
        channels = rng.choice(3, int(rng.integers(1, 4)), replace=False)
        img[i, j, channels] = rng.choice([np.nan, np.inf, -np.inf, -1e-3, -35000.0, -1e-30], channels.size)
    img[rng.choice(good[~np.isin(good, picks)], 5, replace=False) // width, 0, 1] = -0.0  # zero, not bad
    before = img.copy()
    coeffs, mended = prt.envmap.project_equirect(img, 8, return_mended=True)
    assert mended.pixels == already + 40
    np.testing.assert_array_equal(img, before)  # the input is left alone (NaN == NaN here)
    assert np.all(np.isfinite(coeffs))
    np.testing.assert_allclose(coeffs, prt.envmap.project_equirect(_mended(img), 8), rtol=0,
                               atol=1e-12 * np.abs(coeffs).max())
    small, mended_small = prt.envmap.reduce_equirect(img, 128, return_mended=True)
    assert mended_small.pixels == already + 40
    assert small.shape[0] <= 128 and np.all(np.isfinite(small)) and small.min() >= 0.0


def test_the_lighting_note_counts_the_mended_pixels(addon, scene, hdris):
    # The operators' path (Scene.prt, image source) reads the pixels from a Blender image
    # and says how many it mended.
    img = hdris["sunrise"]
    height, width = img.shape[:2]
    rgba = np.ones((height, width, 4), dtype=np.float32)
    rgba[:, :, :3] = img
    rgba[10, 20, 0] = np.nan
    rgba[200, 300, 1:3] = np.inf
    rgba[400, 5, 2] = -7.0
    image = bpy.data.images.new("Injected", width, height, float_buffer=True)
    image.pixels.foreach_set(rgba.ravel())
    scene.prt.light_source = "IMAGE"
    scene.prt.image = image
    light = addon.operators.data.lighting.scene_light(scene, 5)
    assert np.all(np.isfinite(light.coefficients))
    assert (light.source, light.image) == ("IMAGE", "Injected")
    # NaN and Inf apart from the negatives (the bundled ones and the injected -7).
    assert (light.mended.nonfinite, light.mended.negative) == (2, _bad_pixel_count(img) + 1), light.mended
    problem = light.problem()  # NaN/Inf always matter
    assert problem.kind is addon.operators.problems.Kind.BAD_PIXELS
    assert "2 NaN/Inf pixels taken as 0" in problem.text, problem.text


@pytest.mark.parametrize("name", scenes.HDRIS)
def test_bundled_hdris_light_quietly(addon, scene, hdris, name):
    """Blender's own HDRIs hold slightly negative pixels (forest: hundreds, down to about
    -0.002); clamping them adds far less than NEGATIVE_SHARE_TOLERANCE of the light, so
    no warning, though every one is still counted."""
    image = bpy.data.images.load(scenes.hdri_path(name))
    scene.prt.light_source = "IMAGE"
    scene.prt.image = image
    light = addon.operators.data.lighting.scene_light(scene, 5)
    img = hdris[name]
    omega = addon.prt.envmap.row_solid_angles(*img.shape[:2])
    negative = np.where(np.isfinite(img) & (img < 0), -img, 0.0)
    share = np.einsum("hwc,h->", negative, omega) / np.einsum("hwc,h->", np.where(img > 0, img, 0.0), omega)
    assert light.mended.nonfinite == 0 and light.mended.negative == _bad_pixel_count(img)
    assert share < addon.prt.envmap.NEGATIVE_SHARE_TOLERANCE / 100  # far below it, measured independently
    assert light.problem() is None, light.problem()


def test_negative_light_that_matters_is_reported_with_its_share(addon, scene):
    """A quarter of the sky at -0.5 against 1 elsewhere: clamping it adds a sixth of the
    light that is left (0.5 over a quarter of the sphere against 1 over three quarters):
    reported, with how much."""
    width, height = 64, 32
    rgba = np.ones((height, width, 4), dtype=np.float32)
    rgba[:, : width // 4, :3] = -0.5  # a quarter of every row: a quarter of the sphere
    image = bpy.data.images.new("Negative", width, height, float_buffer=True)
    image.pixels.foreach_set(rgba.ravel())
    scene.prt.light_source = "IMAGE"
    scene.prt.image = image
    light = addon.operators.data.lighting.scene_light(scene, 4)
    assert light.mended.negative == height * width // 4 and light.mended.nonfinite == 0
    np.testing.assert_allclose(light.mended.negative_share, (0.5 * 0.25) / 0.75, rtol=1e-6)
    problem = light.problem()
    assert problem.kind is addon.operators.problems.Kind.BAD_PIXELS
    assert "clamped to 0 (adding 17 % of the light)" in problem.text, problem.text


@pytest.fixture(scope="module")
def sphere_rule():
    """Quadrature nodes and weights over the sphere with scipy's basis at order 8."""
    nodes, weights = ref.sphere_quadrature(96, 192)
    return ref.basis(nodes, 8), weights


def _negative_share(coeffs, rule):
    """Share of the reconstructed radiance that is negative: int max(-f, 0) / int |f|."""
    basis, weights = rule
    f = basis[:, :coeffs.shape[0]] @ coeffs[:, 0]
    return float(weights @ np.maximum(-f, 0.0) / (weights @ np.abs(f)))


@pytest.mark.parametrize("name", scenes.HDRIS)
def test_every_window_reduces_the_negative_light(prt, hdris, sphere_rule, name):
    img = hdris[name]
    grey = img.mean(axis=2)  # the panel's readout works on the mean of RGB too
    sun = float(img.max()) > SUN
    lines = []
    for order in (3, 5, 8):
        plain = prt.envmap.project_equirect(grey, order)
        shares = {"none": _negative_share(plain, sphere_rule)}
        for kind in DAMPING_WINDOWS:
            windowed = prt.envmap.project_equirect(grey, order, window=prt.sh.window(order, kind))
            shares[kind] = _negative_share(windowed, sphere_rule)
        lines.append(f"{name:9s}{' (sun)' if sun else '      '} order {order}: "
                     + ", ".join(f"{k} {v:6.2%}" for k, v in shares.items()))
        for kind in DAMPING_WINDOWS:
            if sun:
                assert shares[kind] < shares["none"], lines[-1]
            else:
                assert shares[kind] <= shares["none"] + 1e-12, lines[-1]
    print("\n" + "\n".join(lines))


def test_float32_transfer_relights_within_1e_5_under_every_hdri(prt, hdris):
    p, n, t = meshes.bowl(math.pi / 2.0, rings=6, segments=16)
    colour = np.tile([0.9, 0.5, 0.2], (len(p), 1))
    order = 8
    bake = prt.bake
    T = bake.Bake(bake.Group(p, n, t, colour), bake.Settings(order=order, rays=64, bounces=2,
                                                              effects="INTERREFLECTED")).run().transfer
    stored = T.astype(np.float32)
    lines = []
    for name, img in hdris.items():
        light = prt.envmap.project_equirect(img, order)
        exact = np.einsum("vjc,jc->vc", T, light)  # float64, not prt.relight
        storage = np.einsum("vjc,jc->vc", stored.astype(np.float64), light)
        live = prt.relight.radiance(stored, light.astype(np.float32)).astype(np.float64)
        mean = np.abs(exact).mean(axis=0)
        errors = [float(np.max(np.abs(x - exact) / mean)) for x in (storage, live)]
        lines.append(f"{name:9s} float32 storage {errors[0]:.2e}, live relight {errors[1]:.2e} of the mean")
        assert max(errors) < 1e-5, lines[-1]
    print("\n" + "\n".join(lines))
