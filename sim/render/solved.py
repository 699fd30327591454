"""A solved transport: linear in the emitted spectrum, so any pattern is a weighted sum.

For each emission component (see :mod:`sim.render.lights`) the transport
stores, per image *fragment* (a pixel and a material seen in it) and per
sensor, coefficients ``c_0`` (direct irradiance per unit spectrum) and
``c_b`` (interreflected irradiance in band ``b`` per unit spectrum), plus the
emitted radiance of luminaires seen by each pixel. A spectrum ``S`` then
gives, with the band weights of :func:`sim.render.bands.spectrum_to_weights`
(``A_m`` and ``W_{m,b}``):

- a fragment's luminance-scaled tristimulus value
  ``XYZ = K_m / pi (c_0 A_m + sum_b c_b W_{m,b})`` (cd/m^2 for Y);
- a sensor's ``XYZ = K_m (c_0 A + sum_b c_b W_b)`` with unit reflectance (lx);
- an emitter pixel's ``K_m e sum_l S cmf dl``.

No ray is traced for a new pattern: an image is a few small matrix products
(:mod:`sim.synthesis.channels`: :class:`~sim.synthesis.channels.ChannelSynthesis` for one
pattern everywhere, :class:`~sim.synthesis.channels.FixtureSynthesis` for each fixture's own).

Images take an ``observer`` (:class:`sim.camera.sensor.Observer`): None is the CIE 1931
observer (XYZ, Y in cd/m^2); a camera's observer puts its sensitivities where the
CMFs are and its constant where K_m is, giving the camera signal in W/(m^2 sr) per
channel, exactly (no fit), ready for :func:`sim.camera.sensor.photograph`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from sim.errors import RenderError
from sim.render.bands import (
    SpectralBands,
    observer_constant,
    spectrum_to_weights,
)

FORMAT_VERSION = 2
"""The ``.npz`` layout: 2 added each component's ``fixture`` (issue 23)."""


@dataclass
class ComponentTransport:
    """One component's coefficients; see the module docstring."""

    key: str
    spectrum: object  # "channels" or (W,)
    photometric: bool
    fragment_pixel: np.ndarray  # (F,) int32
    fragment_material: np.ndarray  # (F,) int16, sorted
    fragment_coef: np.ndarray  # (F, 1 + kept bands) float32
    emission: np.ndarray  # (H * W,) float32 radiance per unit spectrum
    sensor_coef: np.ndarray  # (S, 1 + kept bands) float64
    fixture: str | None = None  # the rig luminaire a "channels" component is (None: shared)


@dataclass
class SolvedTransport:
    """Everything a pattern needs to become an image and sensor readings."""

    key: str
    method: str
    band_count: int
    band_keep: np.ndarray
    reflectances: np.ndarray  # (M + 2, W): materials, black, unit
    material_names: tuple
    width: int
    height: int
    sensor_names: tuple
    components: list
    stats: dict = field(default_factory=dict)

    @property
    def bands(self) -> SpectralBands:
        return SpectralBands(self.band_count)

    @property
    def uses_channels(self) -> bool:
        return any(isinstance(c.spectrum, str) for c in self.components)

    @property
    def fixtures(self) -> tuple:
        """The fixtures of the ``"channels"`` components (str, or None for the shared
        pattern), each once, in component order: the scene's
        :meth:`~sim.render.scene.Scene.fixtures`."""
        return tuple(dict.fromkeys(c.fixture for c in self.components
                                   if isinstance(c.spectrum, str)))

    @property
    def has_image(self) -> bool:
        return self.width > 0 and self.height > 0

    def luminaire_pixels(self) -> np.ndarray:
        """(H, W) bool: the pixels that see a luminaire (left out of an image's exposure)."""
        return sum(c.emission for c in self.components).reshape(self.height, self.width) > 0

    # -- weights ---------------------------------------------------------------------------
    def _columns(self) -> np.ndarray:
        return np.concatenate([[0], 1 + np.flatnonzero(self.band_keep)])

    def weights(self, spectra, materials=None, observer=None) -> np.ndarray:
        """(..., M', 1 + kept, 3) colour weights of component spectra (..., W)."""
        rho = self.reflectances if materials is None else self.reflectances[materials]
        return spectrum_to_weights(spectra, rho, self.bands, observer)[..., self._columns(), :]

    def _component(self, c):
        from sim.render.lights import Component

        return Component(c.key, c.spectrum, c.photometric, (), (), c.fixture)

    def component_spectra(self, pattern_spectrum=None, full_spectrum=None) -> list:
        """Each component's (W,) spectrum per unit weight (see ``Component.spectrum_for``)."""
        return [self._component(c).spectrum_for(pattern_spectrum, full_spectrum)
                for c in self.components]

    def component_factor(self, index: int, full_spectrum=None) -> float:
        return self._component(self.components[index]).factor(full_spectrum)

    # -- synthesis -------------------------------------------------------------------------
    def image_XYZ(self, spectra, observer=None) -> np.ndarray:
        """(H, W, 3) XYZ with Y in cd/m^2 from each component's (W,) spectrum (a list); with
        a camera ``observer`` its signal in W/(m^2 sr)."""
        if not self.has_image:
            raise RenderError("this transport was solved for the sensors only: no image")
        out = np.zeros((self.width * self.height, 3))
        for index, S in enumerate(spectra):
            out += self.component_image(index, S, observer)
        if len(spectra) != len(self.components):
            raise RenderError(f"{len(spectra)} spectra for {len(self.components)} components")
        return out.reshape(self.height, self.width, 3)

    def component_image(self, index: int, spectrum, observer=None) -> np.ndarray:
        """(H * W, 3) XYZ (cd/m^2 for Y) of component ``index`` emitting ``spectrum`` (W,)
        per unit weight: its fragments' coefficients times the colour weights, summed
        per pixel, plus the luminaires seen. With a camera ``observer``: its signal."""
        return self.weights_image(index, self.weights(spectrum, observer=observer), observer)

    def weights_image(self, index: int, weights, observer=None) -> np.ndarray:
        """(H * W, 3) image of component ``index`` from colour weights (M + 2, 1 + kept, 3)
        (:meth:`weights` of a spectrum, or any linear combination of them): the image
        depends on the spectrum only through them, the luminaires seen through the unit
        reflectance's whole-grid weight ``sum S cmf dl``."""
        comp = self.components[index]
        n_pixels = self.width * self.height
        out = np.zeros((n_pixels, 3))
        weights = np.asarray(weights, dtype=np.float64)
        W = weights.astype(np.float32)  # (M + 2, 1 + kept, 3)
        frag = np.empty((comp.fragment_pixel.size, 3), np.float32)
        bounds = np.searchsorted(comp.fragment_material, np.arange(W.shape[0] + 1))
        for m in range(W.shape[0]):
            a, b = bounds[m], bounds[m + 1]
            if b > a:
                frag[a:b] = comp.fragment_coef[a:b] @ W[m]
        for k in range(3):
            out[:, k] += np.bincount(comp.fragment_pixel, weights=frag[:, k],
                                     minlength=n_pixels) / np.pi
        unit = len(self.material_names) + 1
        out += comp.emission[:, None] * weights[unit, 0]
        return observer_constant(observer) * out

    def sensor_XYZ(self, spectra, direct_only: bool = False, observer=None) -> np.ndarray:
        """(..., S, 3) sensor XYZ in lx from component spectra, each (W,) or (N, W); with
        an ``observer`` (:class:`sim.camera.sensor.Observer`) its three signals instead (a colour
        meter's filters: what it reads standing at the sensor)."""
        total = 0.0
        unit = len(self.material_names) + 1
        for comp, S in zip(self.components, spectra, strict=True):
            W = self.weights(S, [unit], observer)[..., 0, :, :]  # (..., 1 + kept, 3)
            coef = comp.sensor_coef
            if direct_only:
                coef = coef.copy()
                coef[:, 1:] = 0.0
            total = total + np.einsum("sk,...kc->...sc", coef, W)
        return observer_constant(observer) * np.asarray(total)

    # -- storage ---------------------------------------------------------------------------
    def save(self, path) -> None:
        """Write to a numpy ``.npz`` file (no pickles)."""
        meta = {"format": FORMAT_VERSION, "key": self.key, "method": self.method,
                "band_count": self.band_count, "material_names": list(self.material_names),
                "width": self.width, "height": self.height,
                "sensor_names": list(self.sensor_names), "stats": self.stats,
                "components": [{"key": c.key, "photometric": c.photometric,
                                "channels": isinstance(c.spectrum, str), "fixture": c.fixture}
                               for c in self.components]}
        arrays = {"meta": np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
                  "band_keep": self.band_keep, "reflectances": self.reflectances}
        for i, c in enumerate(self.components):
            arrays[f"c{i}_pixel"] = c.fragment_pixel
            arrays[f"c{i}_material"] = c.fragment_material
            arrays[f"c{i}_coef"] = c.fragment_coef
            arrays[f"c{i}_emission"] = c.emission
            arrays[f"c{i}_sensor"] = c.sensor_coef
            if not isinstance(c.spectrum, str):
                arrays[f"c{i}_spectrum"] = c.spectrum
        with open(path, "wb") as handle:
            np.savez(handle, **arrays)

    @classmethod
    def load(cls, path, key: str | None = None) -> SolvedTransport:
        """Read :meth:`save`'s file; with ``key``, refuse (:class:`RenderError`) a file that
        holds the transport of another key (other code, another scene), whatever its name."""
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(bytes(data["meta"]).decode())
            if meta.get("format") != FORMAT_VERSION:
                raise RenderError(f"{path}: transport format {meta.get('format')!r}, expected "
                                  f"{FORMAT_VERSION}; solve it again")
            if key is not None and meta.get("key") != key:
                raise RenderError(f"{path}: holds the transport of key "
                                  f"{str(meta.get('key'))[:16]}, not {key[:16]}; solve it again")
            components = []
            for i, c in enumerate(meta["components"]):
                spectrum = "channels" if c["channels"] else data[f"c{i}_spectrum"]
                components.append(ComponentTransport(
                    c["key"], spectrum, c["photometric"], data[f"c{i}_pixel"],
                    data[f"c{i}_material"], data[f"c{i}_coef"], data[f"c{i}_emission"],
                    data[f"c{i}_sensor"], c["fixture"]))
            return cls(meta["key"], meta["method"], meta["band_count"], data["band_keep"],
                       data["reflectances"], tuple(meta["material_names"]), meta["width"],
                       meta["height"], tuple(meta["sensor_names"]), components, meta["stats"])


def digest(*parts) -> str:
    """A sha256 hex digest of arrays, numbers and strings (the transport key)."""
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, np.ndarray):
            h.update(str(part.dtype).encode() + str(part.shape).encode())
            h.update(np.ascontiguousarray(part).reshape(-1).view(np.uint8))  # no copy
        else:
            h.update(repr(part).encode())
        h.update(b"|")
    return h.hexdigest()

