"""Materials written for the peers (issue 24): each model as its Mitsuba 3 plugin, and for
Radiance the diffuse one, the others refused in one line."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rig.bench.peers import mitsuba_bsdf
from sim.colour.datasets import illuminant_on
from sim.colour.grid import CANONICAL_GRID
from sim.errors import RenderError
from sim.render.radiance import scene_to_radiance
from sim.render.scene import Emission, Material

W = CANONICAL_GRID.size
MATERIALS = {
    "diffuse": Material("d", 0.5),
    "plastic": Material("p", 0.5, model="plastic", roughness=0.2, ior=1.49),
    "smooth plastic": Material("s", 0.5, model="plastic"),
    "conductor": Material("c", model="conductor", metal="Au", roughness=0.3),
    "own index": Material("o", model="conductor", eta=np.full(W, 0.5), k=np.full(W, 3.0)),
    "mirror": Material("m", 0.8, model="mirror"),
    "glass": Material("g", model="glass", ior=1.5),
    "pane": Material("w", model="glass", thin=True),
}


def test_each_model_is_its_mitsuba_plugin():
    plugins = {name: mitsuba_bsdf(m, two_sided=True) for name, m in MATERIALS.items()}
    inner = {name: p.get("material", p) for name, p in plugins.items()}
    assert inner["plastic"] == {**inner["plastic"], "type": "roughplastic",
                                "distribution": "ggx", "alpha": 0.2, "int_ior": 1.49,
                                "ext_ior": 1.0, "nonlinear": False}
    assert inner["smooth plastic"]["type"] == "plastic"
    assert inner["conductor"] == {"type": "roughconductor", "distribution": "ggx",
                                  "alpha": 0.3, "material": "Au"}
    assert inner["own index"]["type"] == "conductor" and "eta" in inner["own index"]
    assert inner["mirror"]["material"] == "none"
    assert plugins["glass"] == {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0}
    assert plugins["pane"]["type"] == "thindielectric"
    # two-sided surfaces are wrapped, except glass; a one-sided one is not, but a diffuse
    # material is always wrapped (as it was before materials had models)
    assert {name for name, p in plugins.items() if p["type"] == "twosided"} == \
        set(MATERIALS) - {"glass", "pane"}
    assert mitsuba_bsdf(MATERIALS["plastic"], two_sided=False)["type"] == "roughplastic"
    assert mitsuba_bsdf(MATERIALS["diffuse"], two_sided=False)["type"] == "twosided"


@pytest.mark.parametrize("name", ["plastic", "conductor", "own index", "mirror", "pane"])
def test_the_exported_plugin_evaluates_as_ours(name):
    mi = pytest.importorskip("mitsuba", reason="make bench-peers installs Mitsuba 3")
    from sim.render.bsdf import bsdf_of
    from tests.render.test_bsdf_mitsuba import WI, WO, mitsuba_eval, mitsuba_sample

    del mi
    material = MATERIALS[name]
    ours, plugin = bsdf_of(material), mitsuba_bsdf(material, two_sided=True)
    if name in ("plastic", "conductor"):
        np.testing.assert_allclose(ours.eval(WO, WI)[:, 170],
                                   mitsuba_eval(plugin, WO, WI, 550, component=0), rtol=1e-4)
    else:
        _, weight, pdf = mitsuba_sample(plugin, WO, 550, 0.0)
        _, our_weight, our_pdf, _ = ours.sample(WO, np.zeros((len(WO), 3)))
        np.testing.assert_allclose(our_weight[:, 170] * our_pdf, weight * pdf, rtol=1e-5)


def test_radiance_refuses_non_diffuse_materials_in_one_line():
    from tests.render.scenes import cornell_box

    scene = cornell_box(8, 8, Emission(illuminant_on("D65"), ("luminance_cd_m2", 100.0)))
    spectra = [illuminant_on("D65")]
    assert scene_to_radiance(scene, spectra, 3)  # diffuse: written as before
    for name in ("plastic", "conductor", "mirror", "glass"):
        glossy = replace(scene, materials=(MATERIALS[name],) + scene.materials[1:])
        with pytest.raises(RenderError, match=rf"material '{MATERIALS[name].name}': model "
                                              rf"'{MATERIALS[name].model}' is not written for "
                                              r"Radiance \(.*\); allowed models: diffuse$"):
            scene_to_radiance(glossy, spectra, 3)
