"""Each BSDF against Mitsuba 3's own plugin (issue 24, item 4): the same model, so the same
numbers. Skipped where Mitsuba 3 (an optional peer, never a dependency) is not importable;
run with ``PYTHONPATH=<mitsuba packages> DRJIT_LIBLLVM_PATH=<libLLVM.so>``."""

from __future__ import annotations

import numpy as np
import pytest

from sim.render.bsdf import bsdf_of
from sim.render.scene import Material

mi = pytest.importorskip("mitsuba")
dr = pytest.importorskip("drjit")
try:
    mi.set_variant("llvm_ad_spectral")
except (ImportError, AttributeError) as error:  # no LLVM for Dr.Jit
    pytest.skip(f"mitsuba's llvm_ad_spectral variant: {error}", allow_module_level=True)

WAVELENGTHS_NM = (420, 550, 680)


def direction(theta, phi):
    theta, phi = np.asarray(theta, float), np.asarray(phi, float)
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi),
                     np.cos(theta)], axis=-1)


# (wo, wi) pairs in the local frame, wo towards the viewer
WO = direction([0.3, 1.0, 1.3, 0.7], [0.0, 0.5, 2.0, 4.0])
WI = direction([0.5, 0.9, 0.4, 1.2], [3.0, 3.5, 0.3, 1.0])


def interaction(wo, nm):
    si = dr.zeros(mi.SurfaceInteraction3f, len(wo))
    si.wi = mi.Vector3f(wo[:, 0], wo[:, 1], wo[:, 2])
    si.wavelengths = mi.UnpolarizedSpectrum(float(nm))
    si.n = mi.Normal3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(si.n)
    return si


def first_wavelength(value, n: int) -> np.ndarray:
    """(n,) the first of the 4 wavelengths (all set alike), a constant broadcast."""
    array = np.array(value)
    return np.broadcast_to(array[0] if array.ndim == 2 else array, (n,))


def mitsuba_eval(plugin: dict, wo, wi, nm, component=None) -> np.ndarray:
    bsdf = mi.load_dict(plugin)
    ctx = mi.BSDFContext()
    if component is not None:
        ctx.component = component
    return first_wavelength(bsdf.eval(ctx, interaction(wo, nm),
                                      mi.Vector3f(wi[:, 0], wi[:, 1], wi[:, 2])), len(wo))


def mitsuba_sample(plugin: dict, wo, nm, sample1):
    bsdf = mi.load_dict(plugin)
    bs, weight = bsdf.sample(mi.BSDFContext(), interaction(wo, nm),
                             mi.Float(np.full(len(wo), sample1)), mi.Point2f(0.5, 0.5))
    return (np.array(bs.wo).T.reshape(len(wo), 3), first_wavelength(weight, len(wo)),
            np.broadcast_to(np.array(bs.pdf), (len(wo),)))


@pytest.mark.parametrize("alpha", [0.1, 0.5])
def test_plastic_is_roughplastic(alpha):
    rho = 0.6
    plugin = {"type": "roughplastic", "distribution": "ggx", "alpha": alpha, "int_ior": 1.5,
              "ext_ior": 1.0, "nonlinear": False,
              "diffuse_reflectance": {"type": "uniform", "value": rho}}
    ours = bsdf_of(Material("p", rho, model="plastic", roughness=alpha))
    glossy = mitsuba_eval(plugin, WO, WI, 550, component=0)
    diffuse = mitsuba_eval(plugin, WO, WI, 550, component=1)
    np.testing.assert_allclose(ours.eval(WO, WI)[:, 550 - 380], glossy, rtol=2e-5)
    # Mitsuba tabulates its coating in single precision: 0.1 % between the two
    np.testing.assert_allclose(rho / np.pi * WI[:, 2] * ours.diffuse_weight(WO, WI), diffuse,
                               rtol=1e-3)


def test_smooth_plastic_is_plastic_up_to_its_fitted_internal_reflectance():
    rho = 0.6
    plugin = {"type": "plastic", "int_ior": 1.5, "ext_ior": 1.0, "nonlinear": False,
              "diffuse_reflectance": {"type": "uniform", "value": rho}}
    ours = bsdf_of(Material("p", rho, model="plastic"))
    diffuse = mitsuba_eval(plugin, WO, WI, 550, component=1)
    # Mitsuba's plastic fits 2 int F mu dmu by a polynomial; ours integrates it
    np.testing.assert_allclose(rho / np.pi * WI[:, 2] * ours.diffuse_weight(WO, WI), diffuse,
                               rtol=3e-3)
    _, weight, pdf = mitsuba_sample(plugin, WO, 550, 0.0)  # sample1 0: the coating
    (_, ours_weight), = ours.delta_lobes(WO)
    np.testing.assert_allclose(ours_weight[:, 0], weight * pdf, rtol=1e-5)


@pytest.mark.parametrize("metal", ["Al", "Ag", "Au", "Cu", "Cr"])
@pytest.mark.parametrize("alpha", [0.0, 0.2])
def test_conductor_is_conductor_or_roughconductor(metal, alpha):
    ours = bsdf_of(Material("c", model="conductor", metal=metal, roughness=alpha))
    for nm in WAVELENGTHS_NM:
        if alpha:
            plugin = {"type": "roughconductor", "distribution": "ggx", "alpha": alpha,
                      "material": metal}
            np.testing.assert_allclose(ours.eval(WO, WI)[:, nm - 380],
                                       mitsuba_eval(plugin, WO, WI, nm), rtol=1e-4)
        else:
            wi, weight, _ = mitsuba_sample({"type": "conductor", "material": metal}, WO, nm,
                                           0.5)
            ours_wi, ours_weight, _, _ = ours.sample(WO, np.full((len(WO), 3), 0.5))
            np.testing.assert_allclose(ours_wi, wi, atol=1e-6)
            np.testing.assert_allclose(ours_weight[:, nm - 380], weight, rtol=1e-4)


def test_mirror_is_a_conductor_of_material_none():
    ours = bsdf_of(Material("m", 0.8, model="mirror"))
    plugin = {"type": "conductor", "material": "none",
              "specular_reflectance": {"type": "uniform", "value": 0.8}}
    wi, weight, _ = mitsuba_sample(plugin, WO, 550, 0.5)
    ours_wi, ours_weight, _, _ = ours.sample(WO, np.full((len(WO), 3), 0.5))
    np.testing.assert_allclose(ours_wi, wi, atol=1e-6)
    np.testing.assert_allclose(ours_weight[:, 170], weight, rtol=1e-6)


@pytest.mark.parametrize("thin", [False, True])
def test_glass_is_dielectric_or_thindielectric(thin):
    ours = bsdf_of(Material("g", model="glass", ior=1.5, thin=thin))
    plugin = {"type": "thindielectric" if thin else "dielectric", "int_ior": 1.5,
              "ext_ior": 1.0}
    for sample1 in (0.0, 0.999):  # the reflection, then the transmission
        wi, weight, pdf = mitsuba_sample(plugin, WO, 550, sample1)
        ours_wi, ours_weight, ours_pdf, delta = ours.sample(WO, np.full((len(WO), 3), sample1))
        np.testing.assert_allclose(ours_wi, wi, atol=1e-6)
        np.testing.assert_allclose(ours_weight[:, 170], weight, rtol=1e-5)
        np.testing.assert_allclose(ours_pdf, pdf, rtol=1e-5)
        assert delta.all()
