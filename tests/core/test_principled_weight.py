"""prt.principled against independent integrals: Cycles' quantities at normal incidence
integrated by scipy over the reflected direction (where the module integrates over the
visible normals), the Fresnel term from Snell's law, and the layers' composition."""

import math

import numpy as np
import pytest
from scipy import integrate

from prt import principled as p


def _fresnel_snell(cos_i, eta):
    """Unpolarised Fresnel reflectance from Snell's law, s and p apart."""
    sin_t = math.sqrt(max(0.0, 1.0 - cos_i ** 2)) / eta
    if sin_t >= 1.0:
        return 1.0
    cos_t = math.sqrt(1.0 - sin_t ** 2)
    rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    return 0.5 * (rs * rs + rp * rp)


def _ggx(alpha2, cos_h):
    return alpha2 / (math.pi * (cos_h ** 2 * (alpha2 - 1.0) + 1.0) ** 2)


def _smith_lambda(alpha2, cos_t):
    tan2 = (1.0 - cos_t ** 2) / cos_t ** 2
    return 0.5 * (math.sqrt(1.0 + alpha2 * tan2) - 1.0)


def _over_reflections(alpha2, integrand):
    """The integral over the reflected direction wo (upper hemisphere) of the density of
    the GGX visible-normal samples seen along the normal, D(h) / 4 (isotropic: over the
    polar angle, 2 pi sin), times ``integrand(cos_h, cos_o)``."""
    def f(theta_o):
        cos_h = math.cos(theta_o / 2.0)
        return 2.0 * math.pi * math.sin(theta_o) * _ggx(alpha2, cos_h) / 4.0 * integrand(cos_h, math.cos(theta_o))
    return integrate.quad(f, 0.0, math.pi / 2.0, epsabs=1e-11, epsrel=1e-9, limit=400)[0]


@pytest.mark.parametrize("cos_i, eta", [(1.0, 1.5), (0.7, 1.5), (0.2, 1.33), (0.05, 2.4), (0.9, 1 / 1.5),
                                        (0.5, 1 / 1.5)])
def test_fresnel_is_snells(cos_i, eta):
    assert float(p.fresnel_dielectric(cos_i, eta)) == pytest.approx(_fresnel_snell(cos_i, eta), abs=1e-12)


@pytest.mark.parametrize("eta", [1.0, 1.33, 1.5, 2.42, 1 / 1.5])
def test_the_mean_fresnel_is_its_cosine_weighted_integral(eta):
    want = integrate.quad(lambda mu: 2.0 * mu * _fresnel_snell(mu, eta), 0.0, 1.0, limit=200,
                          points=[math.sqrt(max(0.0, 1.0 - eta ** 2))] if eta < 1.0 else None)[0]
    assert float(p.mean_fresnel(eta)) == pytest.approx(want, abs=1e-9)


@pytest.mark.parametrize("size", [16, 32])
@pytest.mark.parametrize("i_rough, i_ior", [(3, 5), (8, 5), (15, 2), (10, 12), (15, 15)])
def test_the_fresnel_interpolation_table_is_the_integral_over_reflections(size, i_rough, i_ior):
    """Cycles' ``s`` at a node of its grid: the mean over visible normals of how far the
    Fresnel term lies from F0 towards 1, 0 where the reflection goes below the surface."""
    i_rough, i_ior = i_rough * (size - 1) // 15, i_ior * (size - 1) // 15
    rough = max(i_rough / (size - 1), 1e-4)
    z = min(max(i_ior / (size - 1), 1e-4), 0.99)
    eta = (1.0 + z * z) / (1.0 - z * z)  # F0 = z^4
    f0 = ((eta - 1.0) / (eta + 1.0)) ** 2
    want = _over_reflections(rough ** 4, lambda cos_h, _: min(max((_fresnel_snell(cos_h, eta) - f0) / (1.0 - f0),
                                                                  0.0), 1.0))
    assert float(p._interpolation_table(size)[i_ior, i_rough]) == pytest.approx(want, abs=2e-6)
    got = float(p.fresnel_interpolation(rough, eta, p.CYCLES_4_5 if size == 16 else p.CYCLES_5_3))
    assert got == pytest.approx(want, abs=2e-6)  # read at a node: the node


@pytest.mark.parametrize("rough", [0.1, 0.5, 0.8, 1.0])
def test_the_ggx_albedo_along_the_normal_is_the_integral_over_reflections(rough):
    rough = round(rough * 31) / 31  # a node
    a2 = rough ** 4
    want = _over_reflections(a2, lambda _, cos_o: 1.0 / (1.0 + _smith_lambda(a2, cos_o)) if cos_o > 1e-12 else 0.0)
    assert float(p.ggx_albedo(rough)) == pytest.approx(want, abs=2e-6)


@pytest.mark.parametrize("node", [19, 31])
def test_the_mean_ggx_albedo_is_the_brdf_integrated_over_both_directions(node):
    """``2 int mu E(mu) dmu`` with E(mu) the GGX BRDF (D G2 / (4 mu mu_o)) integrated
    over the outgoing hemisphere: scipy over (mu, theta_o, phi_o)."""
    rough = node / 31
    a2 = rough ** 4

    def brdf_cos(phi, theta_o, mu):
        wi = np.array([math.sqrt(1 - mu * mu), 0.0, mu])
        wo = np.array([math.sin(theta_o) * math.cos(phi), math.sin(theta_o) * math.sin(phi), math.cos(theta_o)])
        h = wi + wo
        h /= np.linalg.norm(h)
        g2 = 1.0 / (1.0 + _smith_lambda(a2, mu) + _smith_lambda(a2, wo[2]))
        return _ggx(a2, h[2]) * g2 / (4.0 * mu) * math.sin(theta_o) * 2.0 * mu

    want = 2.0 * integrate.tplquad(brdf_cos, 1e-6, 1.0, 0.0, math.pi / 2 - 1e-9, 0.0, math.pi,
                                   epsabs=1e-6, epsrel=1e-5)[0]  # phi over half the circle, twice
    assert float(p.ggx_mean_albedo(rough)) == pytest.approx(want, abs=3e-4)


def test_tables_read_as_cycles_reads_them():
    """Linear between nodes, clamped outside [0, 1]."""
    table = np.array([0.0, 1.0, 4.0])
    np.testing.assert_allclose(p._read(table, np.array([-1.0, 0.0, 0.25, 0.5, 0.75, 1.0, 2.0])),
                               [0.0, 0.0, 0.5, 1.0, 2.5, 4.0, 4.0])


def test_the_defaults_and_the_table_of_rows():
    """Base Color 0.8 as Cycles' DIFFUSE COLOR pass has it on Suzanne (both models)."""
    for generation in (p.CYCLES_4_5, p.CYCLES_5_3):
        rows = {"defaults": p.Principled(), "metallic 0.5": p.Principled(metallic=0.5),
                "metallic 1": p.Principled(metallic=1.0), "coat 1": p.Principled(coat_weight=1.0),
                "transmission 1": p.Principled(transmission=1.0)}
        got = {k: round(float(p.diffuse_albedo(np.full(3, 0.8), v, generation).mean()), 3) for k, v in rows.items()}
        assert got == {"defaults": 0.770, "metallic 0.5": 0.385, "metallic 1": 0.0, "coat 1": 0.739,
                       "transmission 1": 0.0}


def test_the_layers_compose():
    base = p.diffuse_weight(p.Principled())
    mixed = p.diffuse_weight(p.Principled(metallic=0.3, transmission=0.4))
    np.testing.assert_allclose(mixed, base * 0.7 * 0.6, rtol=1e-12)
    np.testing.assert_allclose(p.diffuse_weight(p.Principled(specular_ior_level=0.0)), 1.0)  # no specular layer
    np.testing.assert_allclose(p.diffuse_weight(p.Principled(ior=1.0)), 1.0)
    # a black coat tint: nothing reaches the base under a full coat
    np.testing.assert_allclose(p.diffuse_weight(p.Principled(coat_weight=1.0, coat_tint=(0.0, 0.0, 0.0))), 0.0)
    # GGX adds no energy back, so its layer reflects more than Multiscatter GGX's darkened one
    assert (p.diffuse_weight(p.Principled(multiscatter=False)) < base).all()


def test_the_generations_differ_where_cycles_does():
    """A tinted specular layer: 5.3 keeps each channel's own share of the layer's weight,
    before it every channel keeps the share of the largest; the same untinted."""
    tinted = p.Principled(specular_ior_level=1.0, specular_tint=(1.0, 0.2, 0.2))
    old, new = p.diffuse_weight(tinted, p.CYCLES_4_5), p.diffuse_weight(tinted, p.CYCLES_5_3)
    assert old[0] == old[1] == old[2]
    assert not np.allclose(old, new)
    plain = p.Principled(roughness=0.3)
    np.testing.assert_allclose(p.diffuse_weight(plain, p.CYCLES_4_5), p.diffuse_weight(plain, p.CYCLES_5_3),
                               atol=2e-4)  # the grids alone
    with pytest.raises(ValueError, match="generation"):
        p.diffuse_weight(plain, "4.2")


def test_subsurface_clamps_its_share_of_a_bright_base():
    bsdf = p.Principled(subsurface_weight=0.5, ior=1.0)  # no specular layer: the weight is 1
    np.testing.assert_allclose(p.diffuse_albedo([2.0, 0.5, 0.0], bsdf), [1.5, 0.5, 0.0])
