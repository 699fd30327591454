"""Scene files: TOML plus optional meshes, read into :mod:`sim.render.scene` objects.

The format is documented in ``docs/scenes.md``. Every mistake is one
:class:`~rig.errors.InputError` line naming the file, the dotted key (or the
mesh file) and what is allowed; paths inside a scene (CSV spectra, meshes)
are relative to the scene file. A luminaire's ``photometry`` file (IES or EULUMDAT)
gives its light distribution, oriented by ``aim`` and ``rotate_deg`` as
:func:`sim.render.distribution.photometric_frame` says.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rig.config.materials import read_material
from rig.config.meshes import MESH_KEYS, mesh_surface
from rig.config.toml import TomlSection, read_toml
from rig.errors import InputError
from sim.colour.grid import CANONICAL_GRID, check_wavelengths
from sim.colour.tables import (
    DEFAULT_TABLE_INTERPOLATION,
    TABLE_INTERPOLATIONS,
    SpectralTable,
    applicable_rules,
    rule_problem,
)
from sim.errors import SimError
from sim.photometry import read_photometry
from sim.render import meshing
from sim.render.camera import PinholeCamera
from sim.render.distribution import PhotometricDistribution, photometric_frame
from sim.render.scene import (
    CHANNELS_SPECTRUM,
    SCALE_KINDS,
    AreaLuminaire,
    Emission,
    PointLuminaire,
    Scene,
    Sensor,
)

INTERPOLATION_KEY = "interpolation"
FIXTURE_KEY = "fixture"
"""Beside ``spectrum = "channels"``: the rig luminaire (its name) whose levels it takes."""
"""Beside a tabulated ``reflectance`` or ``spectrum``: how its points are joined."""
SHAPES = ("box", "cube", "quad", "sphere", "mesh")
LUMINAIRE_KINDS = ("area", "point")
PHOTOMETRIC_SUFFIXES = (".ies", ".ldt")
SHAPE_KEYS = {
    "box": ("min", "max", "faces"),
    "cube": ("center", "size", "rotate_y_deg"),
    "quad": ("corners",),
    "sphere": ("center", "radius", "subdivisions", "inside"),
    "mesh": MESH_KEYS,
}


class _Reader:
    def __init__(self, path: Path):
        self.path = path
        self.folder = path.parent

    def vector(self, section: TomlSection, key: str, shape=(3,), default=None) -> np.ndarray:
        if not section.has(key):
            if default is not None:
                return np.asarray(default, dtype=np.float64)
            raise InputError(f"{self.path}: missing key {section.dotted(key)!r}; expected "
                             f"numbers of shape {list(shape)}")
        value = section.data[key]
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            array = None
        if array is None or array.shape != tuple(shape) or not np.all(np.isfinite(array)):
            raise section.error(key, f"{value!r} is not allowed; expected finite numbers of "
                                     f"shape {list(shape)}")
        return array

    def photometry(self, section: TomlSection, kind: str):
        """``(IntensityTable, rotate_deg)`` of a luminaire's ``photometry`` file (relative to
        the scene), or None without one; ``aim`` and ``rotate_deg`` only come with it."""
        if not section.has("photometry"):
            for key in ("aim", "rotate_deg"):
                if section.has(key):
                    raise section.error(key, "only allowed with 'photometry' (it orients a "
                                             "photometric file's I(C, gamma))")
            return None
        if section.has("axis"):
            raise section.error("axis", "not allowed with 'photometry': a photometric "
                                        "luminaire is oriented by 'aim' (its nadir, default "
                                        "[0, -1, 0]) and 'rotate_deg'")
        if kind == "area" and section.has("aim"):
            raise section.error("aim", "not allowed for kind = 'area': its photometric axis "
                                       "is its 'normal'")
        file = section.string("photometry")
        if Path(file).suffix.lower() not in PHOTOMETRIC_SUFFIXES:
            raise section.error("photometry", f"{file!r} is not allowed; expected an IES "
                                              "(.ies) or EULUMDAT (.ldt) file")
        location = (self.folder / file).resolve()
        if not location.is_file():
            raise section.error("photometry", f"{file!r}: no such file ({location})")
        try:
            table = read_photometry(location)
        except SimError as error:
            raise section.error("photometry", f"{file!r} does not load: {error}") from None
        if not table.axis_intensity_cd > 0:
            raise section.error("photometry", f"{file!r} has no light on its axis "
                                              "(gamma = 0); its shape is normalised there")
        return table, float(self.number(section, "rotate_deg", 0.0))

    def number(self, section: TomlSection, key: str, default=None, low=None, low_open=False):
        if not section.has(key) and default is not None:
            return default
        return section.number(key, -np.inf if low is None else low, low_open=low_open)

    def spectrum(self, section: TomlSection, key: str, *, reflectance: bool,
                 allow_channels: bool = False):
        """``(spectrum, table)``: a (W,) spectrum from a number, a CSV path, an illuminant
        name or an inline table, and the :class:`SpectralTable` a CSV or inline table gave
        (joined by the section's ``interpolation``), else None."""
        value = section.data.get(key)
        what = ("a number in 0..1, a CSV path or an inline table {wavelength_nm, value}"
                if reflectance else f"{CHANNELS_SPECTRUM!r}, a CIE illuminant name (D65, A, ...),"
                " a CSV path or an inline table {wavelength_nm, value}")
        if value is None:
            raise InputError(f"{self.path}: missing key {section.dotted(key)!r}; expected {what}")
        tabulated = isinstance(value, dict) or (isinstance(value, str)
                                                and value.lower().endswith(".csv"))
        if section.has(INTERPOLATION_KEY) and not tabulated:
            raise section.error(INTERPOLATION_KEY, f"only allowed with a tabulated {key} (a "
                                                   "CSV path or an inline table {wavelength_nm,"
                                                   f" value}}); {value!r} is not one")
        if reflectance and isinstance(value, int | float) and not isinstance(value, bool):
            values = np.full(CANONICAL_GRID.size, float(value))
            self._check_reflectance(section, key, values, values)
            return values, None
        if isinstance(value, str):
            if allow_channels and value == CHANNELS_SPECTRUM:
                return CHANNELS_SPECTRUM, None
            if value.lower().endswith(".csv"):
                return self._csv_spectrum(section, key, value, reflectance)
            if reflectance:
                raise section.error(key, f"{value!r} is not allowed; expected {what}")
            from sim.colour.datasets import illuminant_on

            try:
                return np.asarray(illuminant_on(value), dtype=np.float64), None
            except SimError as error:
                raise section.error(key, f"{error}; or give {what}") from None
        if isinstance(value, dict):
            table = section.table(key)
            table.only(("wavelength_nm", "value"))
            try:
                wl = np.asarray(table.data.get("wavelength_nm"), dtype=np.float64)
                raw = np.asarray(table.data.get("value"), dtype=np.float64)
            except (TypeError, ValueError):
                raise section.error(key, "wavelength_nm and value must be lists of numbers") \
                    from None
            if wl.ndim != 1 or raw.shape != wl.shape or wl.size < 2:
                raise section.error(key, f"wavelength_nm ({wl.size}) and value ({raw.size}) "
                                         "must be lists of the same length, at least 2")
            return self._joined(section, key, wl, raw, reflectance)
        raise section.error(key, f"{value!r} is not allowed; expected {what}")

    def _csv_spectrum(self, section, key, value, reflectance):
        from rig.io.tables import read_spectra_csv

        path = (self.folder / value).resolve()
        try:
            names, wl, values = read_spectra_csv(path)
        except InputError as error:
            raise section.error(key, f"the CSV {value!r} does not load: {error}") from None
        if len(names) != 1:
            raise section.error(key, f"the CSV {value!r} has {len(names)} spectrum columns "
                                     f"({', '.join(names[:4])}); expected exactly one")
        return self._joined(section, key, wl, values[0], reflectance)

    def _joined(self, section, key, wl, raw, reflectance):
        """A scene table joined by its section's ``interpolation`` (default linear)."""
        rule = section.choice(INTERPOLATION_KEY, TABLE_INTERPOLATIONS,
                              DEFAULT_TABLE_INTERPOLATION)
        if reflectance:
            self._check_reflectance(section, key, raw, raw)
        elif np.all(np.isfinite(raw)) and raw.min() < 0:
            raise section.error(key, "a negative spectral value; an emitted spectrum is >= 0")
        try:
            check_wavelengths(wl)
        except SimError as error:
            raise section.error(key, str(error)) from None
        problem = rule_problem(wl, rule)
        if problem is not None:
            raise section.error(INTERPOLATION_KEY, f"{problem}; allowed for this table: "
                                f"{', '.join(map(repr, applicable_rules(wl)))}")
        try:
            table = SpectralTable(wl, raw, rule, 1.0 if reflectance else np.inf)
            return table.on_grid().values, table
        except SimError as error:
            raise section.error(key, str(error)) from None

    @staticmethod
    def _check_reflectance(section, key, raw, values):
        if not np.all(np.isfinite(raw)) or raw.min() < 0 or raw.max() > 1:
            bad = raw[~((raw >= 0) & (raw <= 1))][0]
            raise section.error(key, f"reflectance {bad!r} is outside 0..1; allowed are "
                                     "values in 0..1")


def load_scene(path: str | Path) -> Scene:
    """Read a scene file (see ``docs/scenes.md``) into a :class:`sim.render.scene.Scene`."""
    path = Path(path)
    _, data = read_toml(path)
    reader = _Reader(path)
    root = TomlSection(path, data)
    root.only(("scene", "materials", "surfaces", "luminaires", "camera", "sensors"))
    head = root.table("scene")
    head.only(("name",))
    name = head.string("name")

    materials_section = root.table("materials")
    materials, index = [], {}
    for material_name in materials_section.data:
        m = materials_section.table(material_name)
        index[material_name] = len(materials)
        materials.append(read_material(reader, m, material_name))
    if not materials:
        raise InputError(f"{path}: key 'materials': no material; define at least one")

    def material_of(section: TomlSection, key: str, allow_none=False):
        value = section.string(key)
        if allow_none and value == "none":
            return None
        if value not in index:
            allowed = ", ".join(map(repr, index)) + (", 'none'" if allow_none else "")
            raise section.error(key, f"{value!r} is not a material; allowed values: {allowed}")
        return index[value]

    surfaces = []
    for i, item in enumerate(_array_of_tables(root, "surfaces")):
        s = TomlSection(path, item, f"surfaces[{i}]")
        shape = s.choice("shape", SHAPES)
        s.only(("name", "shape", "material") + SHAPE_KEYS[shape])
        surface_name = s.string("name", f"surface{i}")
        # a mesh may take its materials from its file instead (rig.config.meshes)
        material = (None if shape == "mesh" and not s.has("material")
                    else material_of(s, "material"))
        try:
            surfaces.append(_surface(reader, s, shape, surface_name, material, material_of))
        except SimError as error:
            raise InputError(f"{path}: key 'surfaces[{i}]' ({surface_name}): {error}") from None

    luminaires = []
    for i, item in enumerate(_array_of_tables(root, "luminaires")):
        s = TomlSection(path, item, f"luminaires[{i}]")
        kind = s.choice("kind", LUMINAIRE_KINDS)
        geometry_keys = ("corners", "normal") if kind == "area" else ("position", "axis", "aim")
        s.only(("name", "kind", "spectrum", INTERPOLATION_KEY, "photometry", "rotate_deg")
               + geometry_keys + SCALE_KINDS + (FIXTURE_KEY,))
        lum_name = s.string("name", f"luminaire{i}")
        spectrum, table = reader.spectrum(s, "spectrum", reflectance=False,
                                          allow_channels=True)
        scales = [k for k in SCALE_KINDS if s.has(k)]
        if len(scales) > 1:
            raise s.error(scales[1], f"give one of {', '.join(SCALE_KINDS)}, not "
                                     f"{' and '.join(scales)}")
        scale = (scales[0], s.number(scales[0], 0.0)) if scales else None
        fixture = _fixture(s, spectrum)
        photometric = reader.photometry(s, kind)
        try:
            emission = Emission(spectrum, scale, table, fixture)
            if kind == "area":
                normal = reader.vector(s, "normal")
                extra = {}
                if photometric is not None:
                    table, rotate_deg = photometric
                    extra = {"distribution": PhotometricDistribution(table, area=True),
                             "reference": photometric_frame(normal, rotate_deg)[1]}
                luminaires.append(AreaLuminaire(lum_name, reader.vector(s, "corners", (4, 3)),
                                                normal, emission, **extra))
            elif photometric is not None:
                table, rotate_deg = photometric
                axis, reference = photometric_frame(
                    reader.vector(s, "aim", default=[0.0, -1.0, 0.0]), rotate_deg)
                luminaires.append(PointLuminaire(
                    lum_name, reader.vector(s, "position"), emission,
                    PhotometricDistribution(table), axis=axis, reference=reference))
            else:
                luminaires.append(PointLuminaire(
                    lum_name, reader.vector(s, "position"), emission,
                    axis=reader.vector(s, "axis", default=[0.0, -1.0, 0.0])))
        except SimError as error:
            raise InputError(f"{path}: key 'luminaires[{i}]' ({lum_name}): {error}") from None

    camera = None
    if root.has("camera"):
        c = root.table("camera")
        c.only(("position", "look_at", "up", "fov_deg", "width", "height"))
        try:
            camera = PinholeCamera(reader.vector(c, "position"), reader.vector(c, "look_at"),
                            reader.vector(c, "up", default=[0.0, 1.0, 0.0]),
                            c.number("fov_deg", 0.0, low_open=True),
                            c.integer("width", 1, 16384), c.integer("height", 1, 16384))
        except SimError as error:
            raise InputError(f"{path}: key 'camera': {error}") from None

    sensors = []
    for i, item in enumerate(_array_of_tables(root, "sensors")):
        s = TomlSection(path, item, f"sensors[{i}]")
        s.only(("name", "position", "normal"))
        try:
            sensors.append(Sensor(s.string("name"), reader.vector(s, "position"),
                                  reader.vector(s, "normal")))
        except SimError as error:
            raise InputError(f"{path}: key 'sensors[{i}]': {error}") from None
    try:
        return Scene(name, tuple(materials), tuple(surfaces), tuple(luminaires), camera,
                     tuple(sensors))
    except SimError as error:
        raise InputError(f"{path}: {error}") from None


def _fixture(section: TomlSection, spectrum) -> str | None:
    """A ``"channels"`` luminaire's ``fixture``: the rig luminaire it is (None without)."""
    if not section.has(FIXTURE_KEY):
        return None
    if not isinstance(spectrum, str):
        raise section.error(FIXTURE_KEY, "only allowed with spectrum = \"channels\" (a "
                                         "fixture's levels choose a characterised luminaire's "
                                         "spectrum; this luminaire's spectrum is fixed)")
    value = section.data[FIXTURE_KEY]
    if not isinstance(value, str) or not value.strip() or value != value.strip():
        raise section.error(FIXTURE_KEY, f"{value!r} is not allowed; expected the name of a "
                                         "rig luminaire, such as \"L3\" (a non-empty string "
                                         "without surrounding spaces)")
    return value


def _array_of_tables(root: TomlSection, key: str) -> list:
    value = root.data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise root.error(key, f"expected an array of tables [[{key}]]")
    return value


def _surface(reader: _Reader, s: TomlSection, shape: str, name: str, material: int,
             material_of):
    if shape == "box":
        faces = {}
        if s.has("faces"):
            f = s.table("faces")
            f.only(meshing.BOX_FACES)
            faces = {face: material_of(f, face, allow_none=True) for face in f.data}
        return meshing.box(name, reader.vector(s, "min"), reader.vector(s, "max"), material,
                           faces)
    if shape == "cube":
        return meshing.cube(name, reader.vector(s, "center"), s.number("size", 0, low_open=True),
                            material, reader.number(s, "rotate_y_deg", 0.0))
    if shape == "quad":
        return meshing.quad(name, reader.vector(s, "corners", (4, 3)), material)
    if shape == "sphere":
        return meshing.sphere(name, reader.vector(s, "center"),
                              s.number("radius", 0, low_open=True), material,
                              s.integer("subdivisions", 0, 7, default=3),
                              s.boolean("inside", default=False))
    return mesh_surface(reader, s, name, material, material_of)
