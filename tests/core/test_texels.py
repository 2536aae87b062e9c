"""prt.texels against references written here: which texels a triangle covers (exact
polygon clipping of the triangle by each texel's square), where each samples the surface
(the centre, or the triangle's nearest point by a dense search), what makes a UV map
unfit, and gutters (every texel's source against the true nearest covered texel)."""

import itertools

import numpy as np
import pytest

from prt import texels


def _clip_area(triangle, x, y):
    """Area of the triangle (3, 2), texel units, inside the square [x, x+1] x [y, y+1]
    (Sutherland-Hodgman against the four sides)."""
    poly = [tuple(p) for p in triangle]
    for axis, bound, keep_below in ((0, x, False), (0, x + 1, True), (1, y, False), (1, y + 1, True)):
        out = []
        for a, b in zip(poly, poly[1:] + poly[:1], strict=True):
            a_in = a[axis] <= bound if keep_below else a[axis] >= bound
            b_in = b[axis] <= bound if keep_below else b[axis] >= bound
            if a_in:
                out.append(a)
            if a_in != b_in:
                t = (bound - a[axis]) / (b[axis] - a[axis])
                out.append((a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])))
        poly = out
        if not poly:
            return 0.0
    xs, ys = np.array(poly).T
    return 0.5 * abs(np.dot(xs, np.roll(ys, -1)) - np.dot(ys, np.roll(xs, -1)))


def _square(lo, hi):
    """Two triangles covering the UV box lo..hi, one chart."""
    (a, b), (c, d) = lo, hi
    return np.array([[[a, b], [c, b], [c, d]], [[a, b], [c, d], [a, d]]])


def test_a_full_square_samples_every_texel_at_its_centre():
    s = texels.sample(_square((0, 0), (1, 1)), 8)
    assert s.texels.tolist() == list(range(64)) and s.inside.all()
    centres = (np.stack(np.unravel_index(s.texels, (8, 8))[::-1], axis=1) + 0.5) / 8  # (x, y)
    np.testing.assert_allclose(s.interpolate(_square((0, 0), (1, 1))), centres, atol=1e-12)
    assert s.covered().all()


@pytest.mark.parametrize("seed", range(6))
def test_covered_texels_are_those_the_triangle_overlaps(seed):
    rng = np.random.default_rng(seed)
    res = 12
    tri = rng.uniform(0.05, 0.95, (1, 3, 2))
    s = texels.sample(tri, res)
    want = {y * res + x for x, y in itertools.product(range(res), range(res))
            if _clip_area(tri[0] * res, x, y) > 1e-9}
    assert set(s.texels.tolist()) == want
    points = s.interpolate(tri) * res
    centres = np.stack([s.texels % res, s.texels // res], axis=1) + 0.5
    np.testing.assert_allclose(points[s.inside], centres[s.inside], atol=1e-9)
    assert np.all(s.barycentric >= 0.0) and np.allclose(s.barycentric.sum(axis=1), 1.0)
    # A rim texel samples the triangle's point nearest its centre (dense search).
    w = np.array([(i, j, 400 - i - j) for i in range(401) for j in range(401 - i)]) / 400.0
    dense = w @ (tri[0] * res)
    for point, centre in zip(points[~s.inside], centres[~s.inside], strict=True):
        best = np.sqrt(((dense - centre) ** 2).sum(axis=1)).min()
        assert np.linalg.norm(point - centre) <= best + 1e-9


def test_batches_of_any_size_give_the_same_samples(monkeypatch):
    rng = np.random.default_rng(3)
    uv = rng.uniform(0.0, 1.0, (40, 3, 2))
    whole = texels.sample(uv, 32)
    monkeypatch.setattr(texels, "MAX_CANDIDATES", 50)
    split = texels.sample(uv, 32)
    for field in ("texels", "triangles", "barycentric", "inside"):
        np.testing.assert_array_equal(getattr(whole, field), getattr(split, field))


def test_two_charts_a_gutter_apart_fit_and_closer_ones_do_not():
    res = 16  # a texel is 1/16
    left = _square((0.0, 0.0), (0.4, 1.0))
    assert texels.chart_labels(np.concatenate([left, _square((0.55, 0.0), (1.0, 1.0))])).tolist() == [0, 0, 2, 2]
    assert texels.check_uv(np.concatenate([left, _square((0.55, 0.0), (1.0, 1.0))]), res) is None
    close = texels.check_uv(np.concatenate([left, _square((0.45, 0.0), (1.0, 1.0))]), res)
    assert close is not None and "closer than one texel" in close
    assert texels.check_uv(np.concatenate([left, _square((0.45, 0.0), (1.0, 1.0))]), 64) is None


@pytest.mark.parametrize("case, words", [
    ("overlap", "overlaps itself"),
    ("outside", "outside [0, 1]"),
    ("flat", "no area"),
    ("nan", "NaN"),
    ("empty", "no triangles"),
])
def test_unfit_uv_maps_are_named(case, words):
    square = _square((0.1, 0.1), (0.9, 0.9))
    uv = {"overlap": np.concatenate([square, _square((0.3, 0.3), (0.6, 0.6))]),
          "outside": _square((0.5, 0.5), (1.2, 0.9)),
          "flat": np.concatenate([square, [[[0.0, 0.0], [0.05, 0.05], [0.02, 0.02]]]]),
          "nan": np.where(np.arange(12).reshape(2, 3, 2) == 0, np.nan, square),
          "empty": np.zeros((0, 3, 2))}[case]
    message = texels.check_uv(uv, 32)
    assert message is not None and words in message and "PRT > Make Lightmap UV at Resolution 32" in message


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="uv must be"):
        texels.sample(np.zeros((2, 3)), 8)
    with pytest.raises(ValueError, match="resolution"):
        texels.sample(np.zeros((1, 3, 2)), 0)
    with pytest.raises(ValueError, match="2-D"):
        texels.gutter_sources(np.zeros(5, dtype=bool))


@pytest.mark.parametrize("seed", range(3))
def test_every_texel_copies_a_covered_one_nearly_nearest(seed):
    rng = np.random.default_rng(seed)
    covered = np.zeros((40, 37), dtype=bool)
    for _ in range(4):  # a few blobs, like charts
        y, x = rng.integers(0, 40), rng.integers(0, 37)
        covered[max(0, y - 3):y + 4, max(0, x - 5):x + 2] = True
    source = texels.gutter_sources(covered)
    assert covered.ravel()[source.ravel()].all()
    flat = np.flatnonzero(covered)
    ys, xs = np.mgrid[0:40, 0:37]
    true = np.sqrt(((xs.ravel()[:, None] - flat[None, :] % 37) ** 2
                    + (ys.ravel()[:, None] - flat[None, :] // 37) ** 2).min(axis=1))
    got = np.sqrt((xs.ravel() - source.ravel() % 37) ** 2 + (ys.ravel() - source.ravel() // 37) ** 2)
    assert np.all(got[covered.ravel()] == 0)
    near = true <= 2.0  # the rings bilinear and the first mip levels read: exactly nearest
    np.testing.assert_allclose(got[near], true[near])
    assert np.all(got <= true + 1.5)
    assert np.all(texels.gutter_sources(np.zeros((4, 4), dtype=bool)) == -1)


@pytest.mark.parametrize("batch", [None, 7])
def test_charts_sharing_a_texel_are_refused_however_the_work_is_cut(monkeypatch, batch):
    if batch:
        monkeypatch.setattr(texels, "MAX_CANDIDATES", batch)
    left = _square((0.0, 0.0), (0.4, 1.0))
    shared = texels.check_uv(np.concatenate([left, _square((0.41, 0.0), (1.0, 1.0))]), 16)
    assert shared is not None and "closer than one texel" in shared
    assert texels.check_uv(np.concatenate([left, _square((0.55, 0.0), (1.0, 1.0))]), 16) is None
