"""``[materials.NAME]`` with a model (issue 24, item 2): each key checked, one-line errors
naming the file, the key and what is allowed."""

from __future__ import annotations

import numpy as np
import pytest

from rig.config.scenes import load_scene
from rig.errors import InputError
from sim.render.metals import metal_eta_k
from tests.render.test_scene_files import BASE, write


def scene_with(tmp_path, material: str):
    return load_scene(write(tmp_path, BASE.replace("reflectance = 0.5", material)))


def test_each_model_reads_its_keys(tmp_path):
    plastic = scene_with(tmp_path, 'model = "plastic"\nreflectance = 0.3\nroughness = 0.1\n'
                                   'ior = 1.49').materials[0]
    assert (plastic.model, plastic.roughness, plastic.ior) == ("plastic", 0.1, 1.49)
    assert plastic.reflectance[0] == 0.3 and not plastic.is_diffuse
    gold = scene_with(tmp_path, 'model = "conductor"\nmetal = "Au"\nroughness = 0.2') \
        .materials[0]
    np.testing.assert_array_equal(gold.eta, metal_eta_k("Au")[0])
    assert gold.metal == "Au" and gold.roughness == 0.2
    mirror = scene_with(tmp_path, 'model = "mirror"').materials[0]
    assert np.all(mirror.reflectance == 1.0)  # Mitsuba's default specular_reflectance
    pane = scene_with(tmp_path, 'model = "glass"\nthin = true').materials[0]
    assert pane.thin and pane.ior == 1.5
    diffuse = scene_with(tmp_path, "reflectance = 0.5").materials[0]
    assert diffuse.is_diffuse and diffuse.model == "diffuse"


def test_a_conductor_from_eta_and_k_tables_joined_like_reflectance_tables(tmp_path):
    metal = scene_with(tmp_path, 'model = "conductor"\n'
                                 'eta = { wavelength_nm = [380, 780], value = [0.2, 0.6] }\n'
                                 'k = 3.5\ninterpolation = "linear"').materials[0]
    assert metal.eta[200] == pytest.approx(0.4)  # 580 nm, half way
    assert np.all(metal.k == 3.5) and metal.metal is None


@pytest.mark.parametrize(("material", "message"), [
    ('model = "velvet"', r"key 'materials.white.model': 'velvet' is not allowed; allowed "
                         r"values: 'diffuse', 'plastic', 'conductor', 'mirror', 'glass'"),
    ('model = "glass"\nroughness = 0.1', r"key 'materials.white.roughness': does not apply to "
                                         r"model 'glass'; a glass material takes model, ior, "
                                         r"thin"),
    ('reflectance = 0.5\nthin = true', r"key 'materials.white.thin': does not apply to model "
                                       r"'diffuse'"),
    ('model = "conductor"\nreflectance = 0.5', r"'materials.white.reflectance': does not apply"),
    ('model = "conductor"', r"key 'materials.white': a conductor needs 'metal' \(allowed "
                            r"values: 'Ag', 'Al', 'Au', 'Cr', 'Cu'\) or 'eta' and 'k'"),
    ('model = "conductor"\nmetal = "Zn"', r"key 'materials.white.metal': 'Zn' is not allowed; "
                                          r"allowed values: 'Ag', 'Al'"),
    ('model = "conductor"\nmetal = "Al"\neta = 1', r"'materials.white.eta': not allowed beside "
                                                   r"'metal'"),
    ('model = "conductor"\neta = 1', r"missing key 'materials.white.k'"),
    ('model = "conductor"\neta = "D65"\nk = 1', r"'materials.white.eta': 'D65' is not allowed; "
                                                r"expected a number, a CSV path or an inline"),
    ('model = "conductor"\neta = 0\nk = 1', r"'materials.white.eta': a value outside the "
                                            r"allowed range; allowed are values > 0"),
    ('model = "plastic"\nreflectance = 0.5\nroughness = 2', r"'materials.white.roughness': 2 "
                                                           r"is not allowed; expected a number "
                                                           r">= 0 and <= 1"),
    ('model = "glass"\nior = 1', r"'materials.white.ior': 1 is not allowed; expected a number "
                                 r"> 1 and <= 4"),
    ('model = "glass"\nthin = "yes"', r"'materials.white.thin': 'yes' is not allowed; expected "
                                      r"true or false"),
    ('model = "plastic"\nroughness = 0.1', r"missing key 'materials.white.reflectance'"),
    ('model = "glass"\ninterpolation = "linear"', r"'materials.white.interpolation': only "
                                                  r"allowed beside a tabulated spectrum"),
    ('reflectance = 0.5\nshine = 1', r"unknown key 'materials.white.shine'; allowed keys in "
                                     r"\[materials.white\]: model, reflectance"),
])
def test_material_mistakes_are_one_line_naming_file_key_and_allowed(tmp_path, material,
                                                                     message):
    path = write(tmp_path, BASE.replace("reflectance = 0.5", material))
    with pytest.raises(InputError, match=message) as caught:
        load_scene(path)
    assert str(caught.value).startswith(str(path)) and "\n" not in str(caught.value)


def test_the_transport_key_of_a_diffuse_scene_is_todays(monkeypatch):
    # the key of the Cornell box with the code digest held fixed, as main computed it before
    # materials had models (commit 20bac83): diffuse scenes keep their cached transports
    # wherever the code is unchanged
    from dataclasses import replace

    from sim.render import cache_key
    from sim.render.cache_key import transport_key
    from sim.render.light_transport import transport_settings

    monkeypatch.setattr(cache_key, "code_digest", lambda: "fixed")
    scene = load_scene("fixtures/scenes/cornell-box.toml")
    settings, keep = transport_settings("draft"), np.arange(3)
    assert transport_key(scene, settings, keep) == \
        "16ab59a01b6710db50dc1c177ec26dedb8fab1980963867c0fc7832142bba845"
    # a non-diffuse material keys its model and parameters
    white = scene.materials[0]
    keys = {transport_key(replace(scene, materials=(m,) + scene.materials[1:]), settings, keep)
            for m in (white, replace(white, model="plastic", roughness=0.1),
                      replace(white, model="plastic", roughness=0.2),
                      replace(white, model="plastic", roughness=0.2, ior=1.6))}
    assert len(keys) == 4


def test_the_materials_example_of_docs_scenes_md_loads(tmp_path):
    import re
    from pathlib import Path

    text = (Path(__file__).parents[2] / "docs" / "scenes.md").read_text()
    section = text[text.index("`[materials.NAME]`"):text.index("`[[surfaces]]`")]
    example = re.findall(r"```toml\n(.*?)```", section, flags=re.S)[0]
    scene = load_scene(write(tmp_path, BASE.replace("[materials.white]\nreflectance = 0.5",
                                                    "[materials.white]\nreflectance = 0.5\n"
                                                    + example)))
    assert [m.model for m in scene.materials] == ["diffuse", "plastic", "conductor", "glass"]
