"""The BSDFs (issue 24, items 2 and 4) against closed forms and independent integrals.

Each test states the formula it checks. Spectral results are reduced to one band
(``MEAN``: equal weights over 380-780 nm) where the spectrum does not matter, so
the quadratures stay small.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.colour.grid import CANONICAL_GRID
from sim.errors import SceneError
from sim.render.bsdf import bsdf_of
from sim.render.fresnel import fresnel_conductor, fresnel_dielectric, thin_pane_reflectance
from sim.render.scene import Material

W = CANONICAL_GRID.size
MEAN = np.full((1, W), 1.0 / W)
WHITE_METAL = dict(model="conductor", eta=np.full(W, 1.0), k=np.full(W, 1e4))
"""|N| = 1e4: F = 1 - O(1e-4) at every angle (a white conductor for the furnace)."""


def direction(theta, phi=0.0):
    theta, phi = np.broadcast_arrays(np.asarray(theta, float), np.asarray(phi, float))
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi),
                     np.cos(theta)], axis=-1).reshape(-1, 3)


def hemisphere_integral(function, wo, nodes_mu=160, nodes_phi=320):
    """Integral of ``function(wo, wi)`` (n, S) over the upper hemisphere of ``wi`` for each
    single ``wo`` (1, 3): Gauss-Legendre in cos(theta_i), the midpoint rule in phi. An
    integration independent of the BSDFs' own sampling."""
    mu, w_mu = np.polynomial.legendre.leggauss(nodes_mu)
    mu, w_mu = 0.5 * (mu + 1.0), 0.5 * w_mu
    phi = (np.arange(nodes_phi) + 0.5) * 2.0 * np.pi / nodes_phi
    mu_g, phi_g = np.meshgrid(mu, phi, indexing="ij")
    sin = np.sqrt(1.0 - mu_g ** 2)
    wi = np.stack([sin * np.cos(phi_g), sin * np.sin(phi_g), mu_g], axis=-1).reshape(-1, 3)
    values = function(np.repeat(wo, len(wi), axis=0), wi)
    weights = (w_mu[:, None] * np.full(nodes_phi, 2.0 * np.pi / nodes_phi)).ravel()
    return np.einsum("ns,n->s", values.reshape(len(wi), -1), weights)


# --- Fresnel -------------------------------------------------------------------------------

@pytest.mark.parametrize("n", [1.33, 1.5, 1.9])
def test_glass_reflects_the_normal_incidence_fresnel_and_conserves_energy(n):
    # R = ((n - 1) / (n + 1))^2 at normal incidence, R + T = 1
    glass = bsdf_of(Material("g", model="glass", ior=n))
    (_, r), (wt, t) = glass.delta_lobes(direction([0.0]))
    assert r[0, 0] == pytest.approx(((n - 1) / (n + 1)) ** 2, rel=1e-12)
    # the radiance weight of the refraction carries (n_i / n_t)^2
    assert t[0, 0] * n * n == pytest.approx(1 - ((n - 1) / (n + 1)) ** 2, rel=1e-12)
    np.testing.assert_allclose(wt, [[0.0, 0.0, -1.0]], atol=1e-15)
    assert glass.albedo(direction([0.0, 0.7, 1.4]))[:, 0] == pytest.approx(1.0, abs=1e-12)


def test_refraction_follows_snell_and_total_internal_reflection_inside():
    n = 1.5
    glass = bsdf_of(Material("g", model="glass", ior=n), spectral=MEAN)
    theta = np.array([0.3, 0.9, 1.4])
    (_, _), (wt, _) = glass.delta_lobes(direction(theta, 0.4))
    sin_t = np.hypot(wt[:, 0], wt[:, 1])
    np.testing.assert_allclose(sin_t, np.sin(theta) / n, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(wt, axis=1), 1.0, rtol=1e-12)
    # from inside, beyond the critical angle asin(1/n) = 41.8 deg: all is reflected
    inside = np.ones(3, dtype=bool)
    wo = direction([np.radians(30), np.radians(45), np.radians(80)])
    (_, r), (_, t) = glass.delta_lobes(wo, inside=inside)
    assert r[0, 0] < 1 and t[0, 0] > 0
    np.testing.assert_array_equal(r[1:, 0], 1.0)
    np.testing.assert_array_equal(t[1:, 0], 0.0)
    # from inside at 30 deg: the outgoing ray leaves at asin(n sin 30 deg) = 48.6 deg
    u = np.zeros((3, 3)) + 0.999
    wi, weight, _, delta = glass.sample(wo, u, inside=inside)
    assert np.degrees(np.arcsin(np.hypot(*wi[0, :2]))) == pytest.approx(48.5904, abs=1e-4)
    assert weight[0, 0] == pytest.approx(n * n)  # (n_i / n_t)^2 from inside
    assert np.all(delta) and np.all(wi[1:, 2] > 0)  # TIR: reflected whatever u says


@pytest.mark.parametrize("n", [1.5, 1.7])
def test_thin_pane_transmits_2n_over_n2_plus_1_and_sums_its_reflections(n):
    pane = bsdf_of(Material("w", model="glass", ior=n, thin=True), spectral=MEAN)
    (wr, r), (wt, t) = pane.delta_lobes(direction([0.0]))
    assert t[0, 0] == pytest.approx(2 * n / (n * n + 1), rel=1e-12)
    # oblique: R1 + T1^2 R1 sum_k R1^(2k), summed explicitly
    theta = 1.1
    r1 = float(fresnel_dielectric(np.cos(theta), n)[0])
    series = r1 + (1 - r1) ** 2 * r1 * sum(r1 ** (2 * k) for k in range(200))
    assert float(thin_pane_reflectance(np.cos(theta), n)) == pytest.approx(series, rel=1e-12)
    # a pane does not deviate what it transmits
    wo = direction([theta], [0.3])
    (_, _), (wt, _) = pane.delta_lobes(wo)
    np.testing.assert_allclose(wt, -wo, atol=1e-15)


def test_conductor_fresnel_at_k_zero_is_the_dielectric_one():
    # the complex formula with k = 0 is the dielectric Fresnel equation, at every angle
    cos = np.cos(np.linspace(0, np.pi / 2, 50))
    np.testing.assert_allclose(fresnel_conductor(cos, 1.7, 0.0),
                               fresnel_dielectric(cos, 1.7)[0], rtol=1e-12, atol=1e-15)
    # normal incidence: |(N - 1) / (N + 1)|^2
    assert float(fresnel_conductor(1.0, 1.2, 7.0)) == pytest.approx(
        (0.2 ** 2 + 49) / (2.2 ** 2 + 49), rel=1e-12)
    # grazing incidence reflects everything
    assert float(fresnel_conductor(0.0, 1.2, 7.0)) == pytest.approx(1.0, abs=1e-12)


# --- the rough lobes against independent integrals ------------------------------------------

@pytest.mark.parametrize("alpha", [0.3, 1.0])
@pytest.mark.parametrize("theta", [0.0, 1.2])
def test_white_rough_conductor_albedo_equals_the_hemisphere_integral_of_eval(alpha, theta):
    # the furnace: a white conductor keeps only what GGX single scattering keeps,
    # albedo = integral of f |cos_i| dw_i = 1 - (multiple-scattering loss)
    metal = bsdf_of(Material("w", **WHITE_METAL, roughness=alpha), spectral=MEAN)
    wo = direction([theta])
    by_sampling = metal.albedo(wo)[0, 0]
    by_integral = hemisphere_integral(metal.eval, wo)[0]
    assert by_sampling == pytest.approx(by_integral, rel=2e-3)
    assert by_sampling <= 1.0
    # the loss grows with roughness and at grazing angles
    if alpha == 1.0:
        smoother = bsdf_of(Material("w", **WHITE_METAL, roughness=0.3), spectral=MEAN)
        assert by_sampling < smoother.albedo(wo)[0, 0] - 0.02


def test_smooth_white_conductor_loses_nothing_and_small_alpha_nearly_nothing():
    wo = direction([0.0, 0.8, 1.3])
    smooth = bsdf_of(Material("w", **WHITE_METAL), spectral=MEAN)
    np.testing.assert_allclose(smooth.albedo(wo)[:, 0], 1.0, atol=1e-3)
    rough = bsdf_of(Material("w", **WHITE_METAL, roughness=0.02), spectral=MEAN)
    np.testing.assert_allclose(rough.albedo(wo[:2])[:, 0], 1.0, atol=2e-4)
    # at grazing angles even a nearly smooth GGX surface masks some of its reflection
    assert 0.99 < rough.albedo(wo[2:])[0, 0] < 0.9995


@pytest.mark.parametrize("model", ["plastic", "conductor"])
def test_sample_weight_and_pdf_are_consistent_with_eval(model):
    material = (Material("p", 0.5, model="plastic", roughness=0.4) if model == "plastic" else
                Material("c", model="conductor", eta=np.full(W, 0.3), k=np.full(W, 3.0),
                         roughness=0.4))
    bsdf = bsdf_of(material, spectral=MEAN)
    rng = np.random.default_rng(7)
    wo = np.repeat(direction([0.9], [0.2]), 2000, axis=0)
    wi, weight, pdf, delta = bsdf.sample(wo, rng.random((2000, 3)))
    ok = weight[:, 0] > 0
    assert not delta.any() and ok.mean() > 0.8
    # weight = eval / pdf and pdf() agrees with sample()'s pdf
    np.testing.assert_allclose(bsdf.pdf(wo[ok], wi[ok]), pdf[ok], rtol=1e-10)
    np.testing.assert_allclose(weight[ok, 0], bsdf.eval(wo[ok], wi[ok])[:, 0] / pdf[ok],
                               rtol=1e-10)
    # the pdf integrates to at most 1: what is missing is the share of samples that fail
    # (reflected below the horizon), 4 standard errors of the 2000 samples allowed
    total = hemisphere_integral(lambda o, i: bsdf.pdf(o, i)[:, None], wo[:1])[0]
    assert total <= 1.0 + 1e-3
    assert total == pytest.approx(ok.mean(), abs=4 * np.sqrt(0.25 / 2000))
    # E[weight] by quadrature equals the integral of eval
    assert bsdf.albedo(wo[:1])[0, 0] == pytest.approx(
        hemisphere_integral(bsdf.eval, wo[:1])[0], rel=2e-3)


@functools.cache
def reciprocity_bsdf(model, alpha):
    return bsdf_of(Material("p", 0.5, model="plastic", roughness=alpha) if model == "plastic"
                   else Material("c", model="conductor", metal="Au", roughness=alpha))


@settings(max_examples=30, deadline=None)
@given(theta_o=st.floats(0.0, 1.5), theta_i=st.floats(0.0, 1.5), phi=st.floats(0, 6.28),
       alpha=st.sampled_from([0.5, 1.0]), model=st.sampled_from(["plastic", "conductor"]))
def test_reflection_is_reciprocal(theta_o, theta_i, phi, alpha, model):
    # f(wo, wi) = f(wi, wo), and eval = f |cos_i|
    bsdf = reciprocity_bsdf(model, alpha)
    wo, wi = direction([theta_o]), direction([theta_i], [phi])
    forward = bsdf.eval(wo, wi) * wo[:, 2]
    backward = bsdf.eval(wi, wo) * wi[:, 2]
    np.testing.assert_allclose(forward, backward, rtol=1e-9, atol=1e-300)


# --- plastic -----------------------------------------------------------------------------------

def white_plastic_albedo(alpha, wo):
    """Glossy albedo plus the integral of the diffuse part rho/pi |cos_i| w(wo, wi), rho = 1."""
    plastic = bsdf_of(Material("p", 1.0, model="plastic", roughness=alpha), spectral=MEAN)
    diffuse = np.array([hemisphere_integral(
        lambda o, i: (i[:, 2] / np.pi * plastic.diffuse_weight(o, i))[:, None], w[None],
        nodes_mu=64, nodes_phi=16)[0] for w in wo])  # smooth, and independent of phi
    return plastic.albedo(wo)[:, 0] + diffuse


def test_white_plastic_reflects_at_most_what_it_receives():
    wo = direction([0.0, 0.7, 1.2])
    smooth, rough, rougher = (white_plastic_albedo(a, wo) for a in (0.0, 0.1, 0.5))
    # smooth: F + (1 - F) (2 int (1 - F) mu dmu) / (eta^2 (1 - R_int)) = 1 exactly
    np.testing.assert_allclose(smooth, 1.0, atol=2e-4)
    # rough: roughplastic (nonlinear = false) keeps single scattering in the coating only,
    # and loses more the rougher it is
    assert np.all(rougher < rough) and np.all(rough < 1.0)
    assert np.all(rougher > 0.4)


def test_smooth_plastic_diffuse_part_is_the_smooth_coating_formula():
    # w = (1 - F(cos_o)) (1 - F(cos_i)) / (eta^2 (1 - R_int)), R_int = 2 int F(mu; 1/eta) mu dmu
    eta = 1.5
    plastic = bsdf_of(Material("p", 0.5, model="plastic", ior=eta))
    grid = np.linspace(0, 1, 200001)
    r_int = 2 * np.trapezoid(fresnel_dielectric(grid, 1 / eta)[0] * grid, grid)
    assert plastic.internal_reflectance == pytest.approx(r_int, abs=1e-6)
    # Stokes: 1 - R_int = (1 - R_ext) / n^2, R_ext = 0.0918 the external diffuse reflectance
    assert r_int == pytest.approx(1 - (1 - 0.0918) / eta ** 2, abs=1e-4)
    wo, wi = direction([0.2, 1.0]), direction([0.9, 0.4], [2.0, 1.0])
    f_o, f_i = fresnel_dielectric(wo[:, 2], eta)[0], fresnel_dielectric(wi[:, 2], eta)[0]
    np.testing.assert_allclose(plastic.diffuse_weight(wo, wi),
                               (1 - f_o) * (1 - f_i) / (eta ** 2 * (1 - r_int)), rtol=1e-5)
    # diffuse_albedo_scale: (2 int t mu dmu)^2 / (eta^2 (1 - R_int))
    t_mean = 2 * np.trapezoid((1 - fresnel_dielectric(grid, eta)[0]) * grid, grid)
    assert plastic.diffuse_albedo_scale() == pytest.approx(
        t_mean ** 2 / (eta ** 2 * (1 - r_int)), rel=1e-5)


def test_rough_plastic_tables_are_roughplastics():
    # t at normal incidence tends to 1 - F(1) as alpha -> 0; R_int = 2 mean(R(mu; 1/eta) mu)
    # over the 64 cosines, whose smooth limit is that sum of the Fresnel factor
    eta = 1.5
    near_smooth = bsdf_of(Material("p", 0.5, model="plastic", roughness=1e-3))
    assert near_smooth.transmittance(np.array([1.0]))[0] == pytest.approx(0.96, abs=1e-5)
    mu = np.maximum(np.linspace(0, 1, 64), 1e-6)
    riemann = 2 * np.mean(fresnel_dielectric(mu, 1 / eta)[0] * mu)
    assert near_smooth.internal_reflectance == pytest.approx(riemann, abs=2e-3)


# --- mirror, metals, bands ---------------------------------------------------------------------

def test_mirror_reflects_its_reflectance_in_the_mirror_direction():
    rho = np.linspace(0.5, 0.9, W)
    mirror = bsdf_of(Material("m", rho, model="mirror"))
    wo = direction([0.4], [1.0])
    wi, weight, _, delta = mirror.sample(wo, np.zeros((1, 3)))
    np.testing.assert_allclose(wi, wo * [-1, -1, 1])
    np.testing.assert_allclose(weight[0], rho)
    assert delta[0] and mirror.delta
    assert mirror.eval(wo, wi).sum() == 0 and mirror.pdf(wo, wi).sum() == 0


@pytest.mark.parametrize(("metal", "at_550", "low", "high"), [
    ("Al", 0.9210, 0.91, 0.925), ("Ag", 0.9598, 0.955, 0.98)])
def test_named_metal_normal_incidence_reflectance(metal, at_550, low, high):
    # published values: Al 0.91-0.92 and Ag about 0.96 at 550 nm
    conductor = bsdf_of(Material("c", model="conductor", metal=metal))
    r = conductor.albedo(direction([0.0]))[0]
    assert low <= r[550 - 380] <= high
    assert r[550 - 380] == pytest.approx(at_550, abs=1e-4)


def test_gold_is_yellow_and_copper_red():
    at = {nm: nm - 380 for nm in (450, 550, 650)}
    gold = bsdf_of(Material("c", model="conductor", metal="Au")).albedo(direction([0.0]))[0]
    copper = bsdf_of(Material("c", model="conductor", metal="Cu")).albedo(direction([0.0]))[0]
    assert gold[at[450]] < 0.45 < 0.9 < gold[at[650]]
    assert copper[at[450]] < copper[at[550]] < copper[at[650]]
    assert copper[at[650]] - copper[at[450]] > 0.3


def test_band_means_are_means_of_the_1nm_fresnel_factor():
    bands = np.zeros((2, W))
    bands[0, :200], bands[1, 200:] = 1 / 200, 1 / 201
    material = Material("c", model="conductor", metal="Cu", roughness=0.3)
    fine, coarse = bsdf_of(material), bsdf_of(material, spectral=bands)
    wo, wi = direction([0.5]), direction([0.7], [3.0])
    np.testing.assert_allclose(coarse.eval(wo, wi), fine.eval(wo, wi) @ bands.T, rtol=1e-12)
    assert coarse.samples == 2 and fine.samples == W


# --- Material validation -------------------------------------------------------------------

@pytest.mark.parametrize(("kwargs", "message"), [
    (dict(model="velvet"), "model 'velvet'; allowed are diffuse, plastic, conductor"),
    (dict(model="glass", roughness=0.1), "roughness does not apply to a glass material"),
    (dict(model="conductor"), "a conductor needs a metal (one of Ag, Al, Au, Cr, Cu)"),
    (dict(model="conductor", metal="Zn"), "metal 'Zn': allowed are Ag, Al, Au, Cr, Cu"),
    (dict(model="plastic", roughness=1.5), "roughness 1.5; allowed is a GGX alpha in 0..1"),
    (dict(model="glass", ior=1.0), "ior 1.0; allowed is an index > 1 and <= 4"),
    (dict(model="diffuse", thin=True), "thin does not apply to a diffuse material"),
    (dict(model="conductor", eta=np.ones(W)), "needs both eta and k"),
    (dict(model="conductor", eta=np.ones(W), k=-np.ones(W)), "k has a value outside"),
])
def test_material_errors_are_one_line_and_name_the_allowed(kwargs, message):
    with pytest.raises(SceneError) as error:
        Material("m", **kwargs)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_material_keeps_its_three_argument_form_and_is_diffuse_by_default():
    material = Material("wall", 0.5, None)
    assert material.is_diffuse and material.model == "diffuse"
    assert not bsdf_of(material).has_glossy
    assert bsdf_of(material).diffuse_albedo_scale() == 1.0


@pytest.mark.parametrize("metal", ["Al", "Cr"])
def test_the_tabulated_metal_fresnel_factor_is_the_exact_one(metal):
    conductor = bsdf_of(Material("c", model="conductor", metal=metal, roughness=0.1))
    cos = np.concatenate([np.random.default_rng(3).random(2000), [0.0, 1e-9, 1.0]])
    np.testing.assert_allclose(conductor.fresnel(cos), conductor.fresnel_exact(cos),
                               rtol=0, atol=2e-6)
    exact = fresnel_conductor(cos[:, None], conductor.material.eta, conductor.material.k)
    np.testing.assert_allclose(conductor.fresnel_exact(cos), exact, rtol=1e-12)


def test_glass_sampling_picks_each_lobe_with_its_probability():
    # over u0 in [0, 1), the mean weight is R * 1 + T * (n_i/n_t)^2: E[weight] is the lobes' sum
    n = 1.5
    glass = bsdf_of(Material("g", model="glass", ior=n), spectral=MEAN)
    wo = np.repeat(direction([1.0]), 10000, axis=0)
    u = np.zeros((10000, 3))
    u[:, 0] = (np.arange(10000) + 0.5) / 10000
    wi, weight, pdf, _ = glass.sample(wo, u)
    (_, r), (_, t) = glass.delta_lobes(wo[:1])
    assert weight[:, 0].mean() == pytest.approx(r[0, 0] + t[0, 0], abs=1e-4)
    reflected = wi[:, 2] > 0
    assert reflected.mean() == pytest.approx(r[0, 0], abs=1e-4)
    np.testing.assert_allclose(pdf[reflected], r[0, 0])
