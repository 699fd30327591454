"""The scene model: plain data for geometry, materials, luminaires, camera and sensors.

Everything here is a frozen dataclass of numpy arrays and numbers; a scene
file reader (in ``rig``) or a test builds them, and the transport methods
read them. Units: metres, spectra on :data:`sim.colour.grid.CANONICAL_GRID`.

Conventions:

- materials are two-sided and Lambertian unless their ``model`` says otherwise
  (:data:`MATERIAL_MODELS`, the BSDFs of :mod:`sim.render.bsdf`); ``reflectance``
  is (W,) in 0..1;
  a material (or an emission) read from a scene's table also keeps that
  :class:`~sim.colour.tables.SpectralTable` (its points and the rule that
  joined them), so the rule can be reported and enters the transport key;
- a :class:`Surface` holds triangles (n, 3, 3) with one material index per
  triangle; ``one_sided`` surfaces (a box seen from inside, a closed cube,
  sphere or watertight mesh) reflect only on the side their triangle normal
  ``(v1 - v0) x (v2 - v0)`` points to (their other side faces a closed
  interior no light reaches, and is black); other surfaces reflect on both
  sides, each side with its own radiosity;
- an :class:`AreaLuminaire` is a planar quad emitting towards ``normal`` only,
  Lambertian (radiance independent of direction) unless a ``distribution``
  says otherwise; its back is black and it occludes light;
- a :class:`PointLuminaire` emits ``I(omega) = I_0 f(omega)`` with ``f``
  isotropic unless a ``distribution`` says otherwise;
- an :class:`Emission`'s spectrum is ``"channels"`` (the characterised
  luminaire, chosen by pattern at render time) or a (W,) array, absolute in
  W/(m^2 sr nm) for an area source and W/(sr nm) for a point source unless a
  photometric ``scale`` sets its level (see :data:`SCALE_KINDS`);
- ``"channels"`` with no ``scale`` is absolute too, and its spectrum is always the
  spectral intensity on the luminaire's axis in W/(sr nm) (what a characterisation
  on the axis gives: ``E(lambda) d^2``): a point source emits ``I(omega) = S f``, an
  area source the radiance ``S f / A`` (``A`` its area; a photometric ``f`` of an area
  source is already per projected area, see
  :class:`~sim.render.distribution.PhotometricDistribution`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from sim.colour.grid import CANONICAL_GRID
from sim.colour.tables import SpectralTable
from sim.errors import SceneError
from sim.render.distribution import ISOTROPIC, Distribution
from sim.render.metals import METALS, metal_eta_k

if TYPE_CHECKING:
    from sim.render.camera import PinholeCamera

CHANNELS_SPECTRUM = "channels"
"""The spectrum name of the characterised multi-channel luminaire."""

SCALE_KINDS = ("luminance_cd_m2", "intensity_cd", "flux_lm")
"""Photometric quantities that set an emission's absolute level:

- ``luminance_cd_m2``: luminance of an area source along its normal;
- ``intensity_cd``: luminous intensity of a point source along its axis
  (where ``f = 1`` for a normalised distribution);
- ``flux_lm``: total luminous flux of any source.

For ``"channels"`` the quantity is that of the pattern with every channel at
full; one factor scales all channels.
"""


def _vector(value, name: str, shape=(3,)) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise SceneError(f"{name}: expected finite numbers of shape {shape}, got {value!r}")
    return array


def _unit(value, name: str) -> np.ndarray:
    vector = _vector(value, name)
    length = float(np.linalg.norm(vector))
    if not length > 0:
        raise SceneError(f"{name}: expected a non-zero direction, got {value!r}")
    return vector / length


MATERIAL_MODELS = ("diffuse", "plastic", "conductor", "mirror", "glass")
"""The reflection models a material may be, each as Mitsuba 3 defines it (see
:mod:`sim.render.bsdf`)."""

MODEL_PARAMETERS = {
    "diffuse": ("reflectance",),
    "plastic": ("reflectance", "roughness", "ior"),
    "conductor": ("roughness", "metal", "eta", "k"),
    "mirror": ("reflectance",),
    "glass": ("ior", "thin"),
}
"""Which of a material's parameters each model reads; giving any other is an error."""

IOR_RANGE = (1.0, 4.0)
"""Allowed interior indices (exclusive of 1: an index of 1 is no interface)."""


@dataclass(frozen=True)
class Material:
    """A two-sided material; ``reflectance`` (W,) in 0..1 on the canonical grid is the
    diffuse rho (``diffuse``), the diffuse base under the coating (``plastic``) or the
    mirror's reflectance (``mirror``), and all ones (unused) for ``conductor`` and ``glass``;
    ``table``: the scene's table it was joined from, if any.

    ``roughness`` is the GGX alpha of ``plastic`` and ``conductor`` (0 = smooth, at most 1);
    ``ior`` the interior index of ``plastic`` and ``glass`` (the exterior is 1);
    ``eta``, ``k`` (W,) the conductor's complex index, from the named ``metal`` (one of
    :data:`sim.render.metals.METALS`) when not given; ``thin``: a glass pane.
    """

    name: str
    reflectance: np.ndarray = 1.0
    table: SpectralTable | None = None
    model: str = "diffuse"
    roughness: float = 0.0
    ior: float = 1.5
    eta: np.ndarray | None = None
    k: np.ndarray | None = None
    metal: str | None = None
    thin: bool = False

    def __post_init__(self):
        where = f"material {self.name!r}"
        if self.model not in MATERIAL_MODELS:
            raise SceneError(f"{where}: model {self.model!r}; allowed are "
                             f"{', '.join(MATERIAL_MODELS)}")
        rho = np.asarray(self.reflectance, dtype=np.float64)
        if rho.ndim == 0:
            rho = np.full(CANONICAL_GRID.size, float(rho))
        if rho.shape != (CANONICAL_GRID.size,):
            raise SceneError(f"{where}: reflectance of shape {rho.shape}, "
                             f"expected ({CANONICAL_GRID.size},) on 380-780 nm at 1 nm")
        if not np.all(np.isfinite(rho)) or rho.min() < 0 or rho.max() > 1:
            bad = int(np.flatnonzero(~((rho >= 0) & (rho <= 1)))[0])
            raise SceneError(
                f"{where}: reflectance {rho[bad]} at "
                f"{CANONICAL_GRID.wavelengths_nm[bad]:g} nm; allowed are values in 0..1")
        reads = MODEL_PARAMETERS[self.model]
        given = {"reflectance": not np.all(rho == 1.0) or self.table is not None,
                 "roughness": self.roughness != 0.0, "ior": self.ior != 1.5,
                 "metal": self.metal is not None, "eta": self.eta is not None,
                 "k": self.k is not None, "thin": bool(self.thin)}
        for key, is_given in given.items():
            if is_given and key not in reads:
                raise SceneError(f"{where}: {key} does not apply to a {self.model} material; "
                                 f"a {self.model} reads {', '.join(reads)}")
        roughness = float(self.roughness)
        if not 0.0 <= roughness <= 1.0:
            raise SceneError(f"{where}: roughness {self.roughness!r}; allowed is a GGX alpha "
                             "in 0..1 (0 = smooth)")
        ior = float(self.ior)
        if not IOR_RANGE[0] < ior <= IOR_RANGE[1]:
            raise SceneError(f"{where}: ior {self.ior!r}; allowed is an index > "
                             f"{IOR_RANGE[0]:g} and <= {IOR_RANGE[1]:g}")
        eta, k = self._conductor_index(where)
        rho.setflags(write=False)
        object.__setattr__(self, "reflectance", rho)
        object.__setattr__(self, "roughness", roughness)
        object.__setattr__(self, "ior", ior)
        object.__setattr__(self, "eta", eta)
        object.__setattr__(self, "k", k)
        object.__setattr__(self, "thin", bool(self.thin))

    def _conductor_index(self, where: str):
        if self.model != "conductor":
            return None, None
        if (self.eta is None) != (self.k is None):
            raise SceneError(f"{where}: a conductor needs both eta and k, or neither and a "
                             "named metal")
        if self.eta is None:
            if self.metal is None:
                raise SceneError(f"{where}: a conductor needs a metal (one of "
                                 f"{', '.join(METALS)}) or eta and k")
            return metal_eta_k(self.metal)
        arrays = []
        for key, value, low in (("eta", self.eta, 0.0), ("k", self.k, 0.0)):
            array = np.asarray(value, dtype=np.float64)
            if array.ndim == 0:
                array = np.full(CANONICAL_GRID.size, float(array))
            if array.shape != (CANONICAL_GRID.size,):
                raise SceneError(f"{where}: {key} of shape {array.shape}, expected "
                                 f"({CANONICAL_GRID.size},) on 380-780 nm at 1 nm")
            if not np.all(np.isfinite(array)) or (key == "eta" and array.min() <= low) \
                    or array.min() < low:
                allowed = "values > 0" if key == "eta" else "values >= 0"
                raise SceneError(f"{where}: {key} has a value outside the allowed range; "
                                 f"allowed are {allowed}")
            array = array.copy()
            array.setflags(write=False)
            arrays.append(array)
        return tuple(arrays)

    @property
    def is_diffuse(self) -> bool:
        return self.model == "diffuse"


@dataclass(frozen=True)
class Surface:
    """Triangles (n, 3, 3) in m with a material index (n,) into the scene's materials."""

    name: str
    triangles: np.ndarray
    material: np.ndarray
    one_sided: bool = False

    def __post_init__(self):
        triangles = np.asarray(self.triangles, dtype=np.float64).reshape(-1, 3, 3)
        material = np.broadcast_to(np.asarray(self.material, dtype=np.int64),
                                   (triangles.shape[0],)).copy()
        if not np.all(np.isfinite(triangles)):
            raise SceneError(f"surface {self.name!r}: vertex coordinates must be finite")
        object.__setattr__(self, "triangles", triangles)
        object.__setattr__(self, "material", material)


@dataclass(frozen=True)
class Emission:
    """What a luminaire emits: a spectrum and, optionally, the photometric level it has.

    ``spectrum``: ``"channels"`` or (W,) non-negative; ``scale``: ``None``
    (absolute) or ``(kind, value)`` with ``kind`` in :data:`SCALE_KINDS`; ``table``: the
    scene's table the spectrum was joined from, if any; ``fixture`` (``"channels"`` only):
    the name of the rig luminaire it is, whose levels it takes (None: the one pattern every
    ``"channels"`` luminaire without a fixture shares).
    """

    spectrum: object
    scale: tuple | None = None
    table: SpectralTable | None = None
    fixture: str | None = None

    def __post_init__(self):
        if isinstance(self.spectrum, str):
            if self.spectrum != CHANNELS_SPECTRUM:
                raise SceneError(f"emission spectrum {self.spectrum!r}: expected "
                                 f"{CHANNELS_SPECTRUM!r} or an array of {CANONICAL_GRID.size}")
        else:
            spectrum = np.asarray(self.spectrum, dtype=np.float64)
            if spectrum.shape != (CANONICAL_GRID.size,) or not np.all(np.isfinite(spectrum)):
                raise SceneError(f"emission spectrum of shape {spectrum.shape}: expected "
                                 f"({CANONICAL_GRID.size},) finite values on 380-780 nm at 1 nm")
            if spectrum.min() < 0:
                raise SceneError("emission spectrum: negative values; a source emits >= 0")
            spectrum.setflags(write=False)
            object.__setattr__(self, "spectrum", spectrum)
        if self.scale is not None:
            kind, value = self.scale
            if kind not in SCALE_KINDS:
                raise SceneError(f"emission scale {kind!r}: allowed are {', '.join(SCALE_KINDS)}")
            if not (np.isfinite(value) and value >= 0):
                raise SceneError(f"emission {kind} = {value!r}: expected a number >= 0")
            object.__setattr__(self, "scale", (kind, float(value)))
        if self.fixture is not None:
            if not isinstance(self.spectrum, str):
                raise SceneError(f"emission fixture {self.fixture!r}: only a \"channels\" "
                                 "luminaire names a fixture (a fixed spectrum has no levels)")
            if not isinstance(self.fixture, str) or not self.fixture.strip():
                raise SceneError(f"emission fixture {self.fixture!r}: expected a non-empty "
                                 "name (the rig luminaire's)")

    @property
    def is_channels(self) -> bool:
        return isinstance(self.spectrum, str)


@dataclass(frozen=True)
class AreaLuminaire:
    """A planar quad ``corners`` (4, 3) emitting towards ``normal`` only.

    The local frame of its distribution: z along ``normal``, x along ``reference``
    (default ``corners[1] - corners[0]``), made perpendicular to z.
    """

    name: str
    corners: np.ndarray
    normal: np.ndarray
    emission: Emission
    distribution: Distribution = ISOTROPIC
    reference: np.ndarray | None = None

    def __post_init__(self):
        corners = _vector(self.corners, f"luminaire {self.name!r} corners", (4, 3))
        normal = _unit(self.normal, f"luminaire {self.name!r} normal")
        if self.emission.scale is not None and self.emission.scale[0] == "intensity_cd":
            raise SceneError(f"luminaire {self.name!r}: an area source is scaled by "
                             "luminance_cd_m2 or flux_lm, not intensity_cd")
        geometric = np.cross(corners[2] - corners[0], corners[3] - corners[1])
        area = 0.5 * float(np.linalg.norm(geometric))
        if not area > 0:
            raise SceneError(f"luminaire {self.name!r}: the corners span no area")
        offplane = np.abs((corners - corners.mean(axis=0)) @ (geometric / (2 * area)))
        if offplane.max() > 1e-6 * max(1.0, np.sqrt(area)):
            raise SceneError(f"luminaire {self.name!r}: the four corners are not in one plane")
        if abs(float(normal @ geometric)) < 0.999 * 2 * area:
            raise SceneError(f"luminaire {self.name!r}: normal {self.normal!r} is not "
                             "perpendicular to the quad of its corners")
        object.__setattr__(self, "corners", corners)
        object.__setattr__(self, "normal", normal)
        if self.reference is not None:
            object.__setattr__(self, "reference",
                               _unit(self.reference, f"luminaire {self.name!r} reference"))

    @property
    def area_m2(self) -> float:
        c = self.corners
        return 0.5 * float(np.linalg.norm(np.cross(c[2] - c[0], c[3] - c[1])))

    def frame(self) -> np.ndarray:
        """(3, 3) rows x, y, z of the local frame (z = normal)."""
        reference = self.corners[1] - self.corners[0] if self.reference is None \
            else self.reference
        return _frame(self.normal, reference)

    def triangles(self) -> np.ndarray:
        c = self.corners
        tris = np.stack([c[[0, 1, 2]], c[[0, 2, 3]]])
        if float(np.cross(tris[0, 1] - tris[0, 0], tris[0, 2] - tris[0, 0]) @ self.normal) < 0:
            tris = tris[:, ::-1]
        return tris


@dataclass(frozen=True)
class PointLuminaire:
    """A point source at ``position``; distribution frame z = ``axis``, x = ``reference``."""

    name: str
    position: np.ndarray
    emission: Emission
    distribution: Distribution = ISOTROPIC
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, -1.0, 0.0]))
    reference: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))

    def __post_init__(self):
        object.__setattr__(self, "position",
                           _vector(self.position, f"luminaire {self.name!r} position"))
        object.__setattr__(self, "axis", _unit(self.axis, f"luminaire {self.name!r} axis"))
        object.__setattr__(self, "reference",
                           _unit(self.reference, f"luminaire {self.name!r} reference"))
        if self.emission.scale is not None and self.emission.scale[0] == "luminance_cd_m2":
            raise SceneError(f"luminaire {self.name!r}: a point source is scaled by "
                             "intensity_cd or flux_lm, not luminance_cd_m2")

    def frame(self) -> np.ndarray:
        return _frame(self.axis, self.reference)


def _frame(z, x_hint) -> np.ndarray:
    z = z / np.linalg.norm(z)
    x = x_hint - (x_hint @ z) * z
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x = x / np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


@dataclass(frozen=True)
class Sensor:
    """An illuminance meter: irradiance on the plane through ``position`` facing ``normal``."""

    name: str
    position: np.ndarray
    normal: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "position", _vector(self.position, f"sensor {self.name!r}"))
        object.__setattr__(self, "normal", _unit(self.normal, f"sensor {self.name!r} normal"))


@dataclass(frozen=True)
class Scene:
    """Materials, surfaces (material indices into ``materials``), luminaires, camera, sensors."""

    name: str
    materials: tuple[Material, ...]
    surfaces: tuple[Surface, ...]
    luminaires: tuple
    camera: PinholeCamera | None = None
    sensors: tuple[Sensor, ...] = ()

    def __post_init__(self):
        for key in ("materials", "surfaces", "luminaires", "sensors"):
            object.__setattr__(self, key, tuple(getattr(self, key)))
        names = [m.name for m in self.materials]
        if len(set(names)) != len(names):
            raise SceneError(f"scene {self.name!r}: material names must be distinct")
        for surface in self.surfaces:
            bad = (surface.material < 0) | (surface.material >= len(self.materials))
            if bad.any():
                raise SceneError(
                    f"surface {surface.name!r}: material index {surface.material[bad][0]} "
                    f"outside 0..{len(self.materials) - 1}")
        if not self.luminaires:
            raise SceneError(f"scene {self.name!r}: no luminaire; a scene needs a light")
        for luminaire in self.luminaires:
            if not isinstance(luminaire, AreaLuminaire | PointLuminaire):
                raise SceneError(f"scene {self.name!r}: {luminaire!r} is not a luminaire")
        sensor_names = [s.name for s in self.sensors]
        if len(set(sensor_names)) != len(sensor_names):
            raise SceneError(f"scene {self.name!r}: sensor names must be distinct")

    @property
    def uses_channels(self) -> bool:
        return any(lum.emission.is_channels for lum in self.luminaires)

    def fixtures(self) -> tuple:
        """The fixtures of the ``"channels"`` luminaires (str, or None for those that name
        none and share one pattern), each once, in the order they first appear."""
        return tuple(dict.fromkeys(lum.emission.fixture for lum in self.luminaires
                                   if lum.emission.is_channels))

    def material_index(self, name: str) -> int:
        for i, material in enumerate(self.materials):
            if material.name == name:
                return i
        allowed = ", ".join(m.name for m in self.materials)
        raise SceneError(f"material {name!r}: allowed are {allowed}")
