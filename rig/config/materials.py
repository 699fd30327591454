"""``[materials.NAME]`` of a scene file: the model and the keys each model reads.

``model`` is one of :data:`sim.render.scene.MATERIAL_MODELS` (default
``diffuse``); each model reads only its keys (:data:`MODEL_KEYS`), and any other
key of the known ones is refused with the keys the model does read, so a
``roughness`` on a glass is a mistake named, not a number ignored. Spectra
(``reflectance``, a conductor's ``eta`` and ``k``) are numbers, CSV paths or
inline tables ``{wavelength_nm, value}``, joined onto the grid by the section's
``interpolation`` as every scene table is.
"""

from __future__ import annotations

import numpy as np

from rig.config.toml import TomlSection
from rig.errors import InputError
from sim.colour.grid import CANONICAL_GRID
from sim.errors import SimError
from sim.render.metals import METALS
from sim.render.scene import IOR_RANGE, MATERIAL_MODELS, MODEL_PARAMETERS, Material

INTERPOLATION_KEY = "interpolation"
MODEL_KEYS = {model: ("model",) + keys for model, keys in MODEL_PARAMETERS.items()}
"""The keys each model reads (``interpolation`` goes beside any tabulated spectrum)."""
ALL_KEYS = tuple(dict.fromkeys(k for keys in MODEL_KEYS.values() for k in keys)) \
    + (INTERPOLATION_KEY,)
INDEX_WHAT = "a number, a CSV path or an inline table {wavelength_nm, value}"


def read_material(reader, section: TomlSection, name: str) -> Material:
    """One ``[materials.NAME]`` table as a :class:`~sim.render.scene.Material`; ``reader``
    is the scene reader (its ``spectrum`` joins the tables)."""
    section.only(ALL_KEYS)
    model = section.choice("model", MATERIAL_MODELS, "diffuse")
    reads = MODEL_KEYS[model]
    for key in section.data:
        if key not in reads and key != INTERPOLATION_KEY:
            raise section.error(key, f"does not apply to model {model!r}; a {model} material "
                                     f"takes {', '.join(reads)}")
    fields = {"model": model}
    table = None
    if "reflectance" in reads and (section.has("reflectance") or model != "mirror"):
        # a mirror's reflectance defaults to 1 (Mitsuba's specular_reflectance)
        fields["reflectance"], table = reader.spectrum(section, "reflectance", reflectance=True)
    if "roughness" in reads:
        fields["roughness"] = section.number("roughness", 0.0, 0.0, high=1.0)
    if "ior" in reads:
        fields["ior"] = section.number("ior", IOR_RANGE[0], 1.5, low_open=True,
                                       high=IOR_RANGE[1])
    if "thin" in reads:
        fields["thin"] = section.boolean("thin", False)
    if model == "conductor":
        fields.update(_conductor_index(reader, section))
    if section.has(INTERPOLATION_KEY) and table is None and not _tabulated(section):
        raise section.error(INTERPOLATION_KEY, "only allowed beside a tabulated spectrum (a "
                                               "CSV path or an inline table)")
    try:
        return Material(name, table=table, **fields)
    except SimError as error:
        raise InputError(f"{section.source}: key {section.prefix!r}: {error}") from None


def _tabulated(section: TomlSection) -> bool:
    return any(isinstance(section.data.get(key), dict)
               or (isinstance(section.data.get(key), str)
                   and section.data[key].lower().endswith(".csv"))
               for key in ("reflectance", "eta", "k"))


def _conductor_index(reader, section: TomlSection) -> dict:
    """``metal``, or ``eta`` and ``k`` (each a number or a table), of a conductor."""
    if section.has("metal"):
        for key in ("eta", "k"):
            if section.has(key):
                raise section.error(key, "not allowed beside 'metal': give a named metal or "
                                         "eta and k tables")
        return {"metal": section.choice("metal", METALS)}
    if not (section.has("eta") and section.has("k")):
        missing = "k" if section.has("eta") else "eta"
        if section.has("eta") or section.has("k"):
            raise InputError(f"{section.source}: missing key {section.dotted(missing)!r}; a "
                             f"conductor with its own index needs eta and k, each {INDEX_WHAT}")
        raise InputError(f"{section.source}: key {section.prefix!r}: a conductor needs 'metal' "
                         f"(allowed values: {', '.join(map(repr, METALS))}) or 'eta' and 'k' "
                         f"({INDEX_WHAT})")
    index = {}
    for key, bound in (("eta", "> 0"), ("k", ">= 0")):
        value = section.data[key]
        if isinstance(value, bool) or not (isinstance(value, int | float | dict) or (
                isinstance(value, str) and value.lower().endswith(".csv"))):
            raise section.error(key, f"{value!r} is not allowed; expected {INDEX_WHAT}")
        if isinstance(value, int | float):
            array = np.full(CANONICAL_GRID.size, float(value))
        else:
            array, _ = reader.spectrum(section, key, reflectance=False)
        if not np.all(np.isfinite(array)) or (array.min() <= 0 if key == "eta"
                                              else array.min() < 0):
            raise section.error(key, f"a value outside the allowed range; allowed are "
                                     f"values {bound}")
        index[key] = array
    return index

