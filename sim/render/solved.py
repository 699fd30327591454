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

No ray is traced for a new pattern: an image is a few small matrix products.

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

from sim.colour.datasets import K_M_LM_PER_W
from sim.errors import RenderError
from sim.render.bands import (
    SpectralBands,
    observer_constant,
    spectrum_to_weights,
)

FORMAT_VERSION = 1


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

        return Component(c.key, c.spectrum, c.photometric, (), ())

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
                                "channels": isinstance(c.spectrum, str)}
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
                    data[f"c{i}_sensor"]))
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


class ChannelSynthesis:
    """Images and sensor readings of patterns of a characterised luminaire, no ray traced.

    Parameters
    ----------
    solved : a transport of a scene whose luminaires use ``"channels"`` (or not:
        then patterns change nothing).
    model : a :class:`sim.instruments.channel_model.ChannelModel`; "full" is every channel
        at its highest characterised level (the level photometric scales name).
    observer : the observer of the images (:meth:`image`): None for the CIE 1931
        observer (XYZ, cd/m^2), or a camera's (its signal, W/(m^2 sr)); sensor
        readings are always CIE (lx).

    Sensor readings of many patterns use per-level weight tables, as
    :meth:`ChannelModel.pattern_XYZ` does for colour: a pattern's weights are
    the dark's plus each channel's net weights at its level.
    """

    IMAGE_TOLERANCE = 1e-6
    """Largest relative residual of any level's net spectrum outside the image basis."""

    def __init__(self, solved: SolvedTransport, model, observer=None):
        self.solved, self.model, self.observer = solved, model, observer
        self.full_spectrum = model.pattern_spectra(model.highest_level)[0]
        self._sensor_tables = None
        self._image_basis = None

    def spectra(self, levels) -> list:
        """Each component's (W,) spectrum for one pattern (C,)."""
        S = self.model.pattern_spectra(levels)[0]
        return self.solved.component_spectra(S, self.full_spectrum)

    def image(self, levels) -> np.ndarray:
        """(H, W, 3) float32 image of one pattern (C,) in the observer's space (XYZ with Y
        in cd/m^2 for the CIE observer; a camera's signal): one small product of the
        basis images (see :meth:`image_basis`), no ray traced."""
        return self.images(np.asarray(levels)[np.newaxis])[0]

    def image_XYZ(self, levels) -> np.ndarray:
        """(H, W, 3) float32 XYZ, Y in cd/m^2, of one pattern (C,) (with a camera observer:
        its signal); see :meth:`image`."""
        return self.image(levels)

    def pattern_weights(self, levels) -> np.ndarray:
        """(N, K) float32 weights of the basis images of patterns (N, C)."""
        basis = self.image_basis()
        levels = self.model.check_levels(levels)
        parts = [np.ones((levels.shape[0], 1), np.float32)]
        for c, table in enumerate(basis["coefficients"]):
            parts.append(table[levels[:, c]])
        return np.concatenate(parts, axis=1)

    def images(self, levels) -> np.ndarray:
        """(N, H, W, 3) float32 images of patterns (N, C): one (N, K) by (K, H * W * 3)
        product, so a batch of patterns reuses the basis from the cache (keep N to what
        memory allows: each image is H * W * 12 bytes)."""
        out = self.pattern_weights(levels) @ self.image_basis()["images"]
        return out.reshape(-1, self.solved.height, self.solved.width, 3)

    def image_XYZ_exact(self, levels) -> np.ndarray:
        """(H, W, 3) XYZ of one pattern (C,) formed from its spectrum at 1 nm (the
        reference of :meth:`image_XYZ`)."""
        return self.solved.image_XYZ(self.spectra(levels), self.observer)

    def image_basis(self) -> dict:
        """Per-channel images that any pattern's image is a weighted sum of.

        A pattern's spectrum is the dark's plus each channel's net spectrum at its
        level, ``N_c(L) = S_c(L) - D``, and the image depends on a spectrum linearly
        and only through its colour weights ``w(S)`` (:meth:`SolvedTransport.weights`:
        per material, band and observer function, some hundreds of numbers; the image
        is :meth:`SolvedTransport.weights_image` of them). The net weights of each
        channel over all its levels span few dimensions: a truncated SVD
        ``w(N_c(L)) ~ sum_j a_cj(L) v_cj``, its rank the smallest whose residual is
        below :attr:`IMAGE_TOLERANCE` of each level's weights, gives images ``I(v_cj)``
        once; a pattern is then ``I(w(D)) + sum_cj a_cj(L_c) I(v_cj)``: a (K,) by
        (K, H * W * 3) float32 product.

        In weight space, not in the spectra: a measured characterisation's spectra
        carry noise in every nanometre and span all 401 dimensions at any useful
        tolerance (a virtual-lab characterisation: rank 401 per channel at 1e-4),
        while their weights, sums over bands, need 51-64 at 1e-6; the synthetic
        luminaire of the benchmarks needs 6, 4, 4 and 3.

        Returns a dict: ``images`` (K, H * W * 3) float32 contiguous, ``coefficients``
        one (levels, rank_c) float32 table per channel, ``ranks``, ``residual`` (the
        largest relative residual kept).
        """
        if self._image_basis is not None:
            return self._image_basis
        solved = self.solved
        if not solved.has_image:
            raise RenderError("this transport was solved for the sensors only: no image")
        n = solved.width * solved.height
        table = np.where(np.isfinite(self.model.table), self.model.table, 0.0)
        dark = self.model.dark
        channel_components = [k for k, c in enumerate(solved.components)
                              if isinstance(c.spectrum, str)]
        factors = [solved.component_factor(k, self.full_spectrum)
                   for k in range(len(solved.components))]

        def channel_image(weights):
            image = np.zeros((n, 3))
            for k in channel_components:
                image += solved.weights_image(k, weights * factors[k], self.observer)
            return image

        dark_weights = solved.weights(dark, observer=self.observer)
        constant = channel_image(dark_weights)
        for k, comp in enumerate(solved.components):
            if k not in channel_components:
                constant += solved.component_image(k, comp.spectrum * factors[k],
                                                   self.observer)
        shape = dark_weights.shape
        vectors, coefficients, ranks, residual = [], [], [], 0.0
        for c in range(table.shape[0]):
            net = solved.weights(table[c] - dark, observer=self.observer).reshape(
                table.shape[1], -1)
            _, _, vt = np.linalg.svd(net, full_matrices=False)
            coef = net @ vt.T
            norms2 = np.einsum("ij,ij->i", net, net)
            live = norms2 > 0
            # the residual of each level at each rank, from the coefficients' squares
            left2 = np.clip(norms2[:, None] - np.cumsum(coef * coef, axis=1), 0.0, None)
            worst = np.sqrt((left2[live] / norms2[live, None]).max(axis=0)) if live.any() \
                else np.zeros(vt.shape[0])
            good = np.flatnonzero(worst <= self.IMAGE_TOLERANCE)
            rank = int(good[0]) + 1 if good.size else vt.shape[0]
            residual = max(residual, float(worst[rank - 1]))
            ranks.append(rank)
            coefficients.append(np.ascontiguousarray(coef[:, :rank], np.float32))
            vectors.append(vt[:rank])
        images = np.empty((1 + sum(ranks), n * 3), np.float32)  # filled row by row
        images[0] = constant.reshape(-1)
        row = 1
        for vt in vectors:
            for v in vt:
                images[row] = channel_image(v.reshape(shape)).reshape(-1)
                row += 1
        self._image_basis = {"images": images, "coefficients": coefficients, "ranks": ranks,
                             "residual": residual}
        return self._image_basis

    def _tables(self):
        if self._sensor_tables is None:
            unit = [len(self.solved.material_names) + 1]
            tables = []
            for k, comp in enumerate(self.solved.components):
                factor = self.solved.component_factor(k, self.full_spectrum)
                if isinstance(comp.spectrum, str):
                    table = self.model.table * factor  # (C, L + 1, W)
                    dark = self.model.dark * factor
                    w_levels = self.solved.weights(table, unit)[..., 0, :, :]  # (C, L+1, K, 3)
                    w_dark = self.solved.weights(dark, unit)[0]
                    net = np.where(np.isfinite(w_levels), w_levels - w_dark, 0.0)
                    tables.append((w_dark, net))
                else:
                    w = self.solved.weights(comp.spectrum * factor, unit)[0]
                    tables.append((w, None))
            self._sensor_tables = tables
        return self._sensor_tables

    def sensor_XYZ(self, levels, direct_only: bool = False) -> np.ndarray:
        """(N, S, 3) sensor XYZ in lx of patterns (N, C) (or (C,) for one)."""
        levels = self.model.check_levels(levels)
        channel = np.arange(levels.shape[1])
        total = 0.0
        for comp, (w_dark, net) in zip(self.solved.components, self._tables(), strict=True):
            W = w_dark if net is None else w_dark + net[channel, levels].sum(axis=1)
            coef = comp.sensor_coef
            if direct_only:
                coef = coef[:, :1]
                W = W[..., :1, :]
            total = total + np.einsum("sk,...kc->...sc", coef, W)
        out = K_M_LM_PER_W * np.asarray(total)
        return np.broadcast_to(out, (levels.shape[0],) + out.shape[-2:])
