"""What ``rig view``'s page of a room of several luminaires computes with: a few basis
images per fixture, each fixture's light as tables over its levels, and the page's error
against the exact synthesis (docs/intelligent-lighting.md, "View").

A solved transport's image of component ``k`` emitting ``S`` is, per fragment (a pixel
and the material ``m`` it sees), ``K_m / pi (c0 A_m(S) + sum_b c_b W_mb(S))``: the
fragment's direct and per-band interreflected coefficients, fixed by the room, times the
material's colour weights of the spectrum (:meth:`SolvedTransport.weights_image`). So a
fixture's image is its coefficient images weighted, per material, by colours of its
spectrum. The 40 band coefficient images of a room are close to linearly dependent (the
interreflected light changes colour slowly across a room): a truncated SVD of every
fixture's band coefficients, each band weighted by its share of the luminaires' light
(:func:`band_profiles`), gives ``k`` band profiles shared by the fixtures. Each fixture
then has ``1 + k`` scalar basis images (float16): its direct coefficients and its
interreflected ones on the profiles; a setting gives each fixture, per material,
``1 + k`` colours (XYZ), and its image is the sum over fixtures of its basis images
times them (:meth:`FixturePage.image`). The images depend on the number of fixtures,
not on how many channels or levels each has.

A fixture's colours (and its sensors, its light's XYZ and its spectrum) are linear in
its spectrum, which :class:`~sim.instruments.channel_model.ChannelModel` joins linearly
between a channel's measured levels: tables at those levels (the *knots*) joined the
same way give every level exactly (:func:`level_basis`). A channel measured at more
than :data:`MAX_KNOTS` levels (every level, as the built-in ``characterize`` measures
them) takes the leading vectors of its knots' weight-space SVD instead, each level's
coefficients joined from its knots' (within :data:`SVD_TOLERANCE` of every knot's
weights, as :class:`~sim.synthesis.channels.ChannelGroup` keeps them); its plotted
spectrum is then the least-squares fit on those vectors.

The page's image differs from the exact 1 nm synthesis by the truncation to ``k``
profiles and the float16 basis images only: ``k`` is the smallest (up to what the page's
size allows) whose image of every *selection* setting is within
:data:`BAND_DELTA_E00`, and :func:`page_check` states the error on other settings
(:func:`check_settings`). Colour differences are CIEDE2000 per pixel relative to D65 at
the automatic exposure, over the pixels that see no luminaire, as for the one-luminaire
page (:mod:`rig.analysis.view_data`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rig.analysis.view_data import PAGE_DELTA_E00, ImageReference
from sim.render.bands import observer_constant

__all__ = ["PAGE_DELTA_E00", "BAND_DELTA_E00", "FixturePage", "fixture_page",
           "check_settings", "page_check", "level_knots"]

BAND_DELTA_E00 = 0.1
"""Each selection setting's page image within this of the exact one (half the stated
:data:`~rig.analysis.view_data.PAGE_DELTA_E00`: other settings may do worse)."""
MAX_KNOTS = 128
"""A channel measured at more levels takes its weight-space SVD (see the module
docstring); below, its knots (exact, and smaller)."""
MAX_PROFILES = 16
ROW_BYTES_BUDGET = 20e6
"""What the basis images may take of the page (base64 included): with the rest (tables,
script) the office's page stays within 25 MB."""
SPECTRUM_STEP = 5
"""The plotted spectrum: every 5th nanometre of the 1 nm grid."""


def level_knots(model) -> list[np.ndarray]:
    """Per channel of ``model`` the levels where its table's spectrum changes slope (0 and
    its highest level included): between two of them every level's spectrum is the
    straight line between theirs, so tables at these levels, joined linearly, are exact."""
    knots = []
    for c in range(len(model.channels)):
        top = int(model.highest_level[c])
        table = model.table[c, :top + 1]
        scale = max(float(np.abs(table).max()), 1e-300)
        if top < 2:
            knots.append(np.arange(top + 1))
            continue
        bend = np.abs(table[2:] - 2 * table[1:-1] + table[:-2]).max(axis=1)
        inner = 1 + np.flatnonzero(bend > 1e-9 * scale)
        found = np.unique(np.concatenate([[0], inner, [top]]))
        joined = _lerp_rows(found, table[found], np.arange(top + 1))
        if np.abs(joined - table).max() > 1e-9 * scale:  # not piecewise linear: every level
            found = np.arange(top + 1)
        knots.append(found)
    return knots


def _lerp_rows(knots, values, levels) -> np.ndarray:
    weights = knot_weights(knots, levels)
    return weights @ values


def knot_weights(knots, levels) -> np.ndarray:
    """(len(levels), len(knots)) weights joining knot values linearly at ``levels``."""
    knots = np.asarray(knots)
    levels = np.asarray(levels)
    upper = np.clip(np.searchsorted(knots, levels, side="left"), 1, max(knots.size - 1, 1))
    out = np.zeros((levels.size, knots.size))
    if knots.size == 1:
        out[:, 0] = 1.0
        return out
    lower = upper - 1
    t = (levels - knots[lower]) / (knots[upper] - knots[lower])
    rows = np.arange(levels.size)
    out[rows, lower] = 1.0 - t
    out[rows, upper] += t
    return out


def band_weights(solved, models) -> np.ndarray:
    """(bands,) each interreflected band's share of the light: the RMS over materials and
    X, Y, Z of its colour weights, each channel of each model at its highest level taken
    at unit luminance (so a dim channel's bands count as much as a bright one's)."""
    rows = []
    for model in models:
        for c in range(len(model.channels)):
            S = model.table[c, int(model.highest_level[c])] - model.dark
            w = solved.weights(S)[:-2, 1:, :]  # the scene's materials, the bands
            size = np.abs(w).max()
            if size > 0:
                rows.append((w / size) ** 2)
    if not rows:
        return np.ones(int(np.count_nonzero(solved.band_keep)))
    weight = np.sqrt(np.sum(rows, axis=0).sum(axis=(0, 2)))
    return np.maximum(weight, 1e-6 * weight.max())


def band_profiles(coefficients, weight, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``(project (k, bands), mix (k, bands))`` of the weighted SVD of the stacked band
    coefficients (F', bands): a fragment's profile coefficients are ``c @ project.T`` and
    its band coefficients are back as ``profile @ mix``."""
    _, _, vt = np.linalg.svd(coefficients * weight, full_matrices=False)
    return vt[:k] * weight, vt[:k] / weight


@dataclass
class ChannelLevels:
    """One channel of one model: its net (over the dark) values at any level are
    ``coefficients(L) @ values`` with the coefficients the knots' linear weights
    (``knots``) or an SVD's per-level table (``table``)."""

    knots: np.ndarray | None
    table: np.ndarray | None
    weights: np.ndarray
    """(J, M + 2, 41, 3) the net colour weights of each basis element."""
    spectrum: np.ndarray
    """(J, wavelengths) the plotted spectrum of each basis element."""

    def coefficients(self, levels) -> np.ndarray:
        levels = np.asarray(levels).reshape(-1)
        if self.knots is not None:
            return knot_weights(self.knots, levels)
        return self.table[levels].astype(np.float64)


SVD_TOLERANCE = 1e-6
"""A channel past :data:`MAX_KNOTS`: the largest relative residual of any knot's net colour
weights outside its SVD's leading vectors (as
:attr:`~sim.synthesis.channels.ChannelGroup.IMAGE_TOLERANCE`)."""


def level_basis(solved, model) -> list[ChannelLevels]:
    """Per channel of ``model`` its :class:`ChannelLevels` (see the module docstring)."""
    out = []
    step = SPECTRUM_STEP
    for c, knots in enumerate(level_knots(model)):
        spectra = model.table[c, knots] - model.dark
        weights = solved.weights(spectra)  # (K, M + 2, 41, 3)
        if knots.size <= MAX_KNOTS:
            out.append(ChannelLevels(knots, None, weights, spectra[:, ::step]))
            continue
        flat = weights.reshape(knots.size, -1)
        _, _, vt = np.linalg.svd(flat, full_matrices=False)
        coef = flat @ vt.T  # row by row: a dim knot's coefficients as exact as a bright one's
        norms2 = np.einsum("ij,ij->i", flat, flat)
        live = norms2 > 0
        left2 = np.clip(norms2[:, None] - np.cumsum(coef * coef, axis=1), 0.0, None)
        worst = np.sqrt((left2[live] / norms2[live, None]).max(axis=0)) if live.any() \
            else np.zeros(coef.shape[1])
        good = np.flatnonzero(worst <= SVD_TOLERANCE)
        rank = int(good[0]) + 1 if good.size else coef.shape[1]
        table = np.zeros((model.max_level + 1, rank), np.float32)
        top = int(model.highest_level[c])
        table[:top + 1] = knot_weights(knots, np.arange(top + 1)) @ coef[:, :rank]
        fit = np.linalg.lstsq(coef[:, :rank], spectra[:, ::step], rcond=None)[0]
        out.append(ChannelLevels(None, table, vt[:rank].reshape((rank,) + weights.shape[1:]),
                                 fit))
    return out


def _quantise_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    scale = np.abs(rows).max(axis=1)
    scale = np.where(scale > 0, scale, 1.0)
    return (rows / scale[:, None]).astype(np.float16), scale.astype(np.float32)


@dataclass
class FixturePage:
    """The page's basis and tables; see the module docstring. Fragments are sorted by
    material (``bounds[m]:bounds[m + 1]`` see material ``m``); ``rows[i]`` (1 + k, F)
    float16 times ``scales[i]`` are fixture ``i``'s basis images; ``levels[j]`` the
    channels of model ``j``, ``dark_weights[j]`` its dark's colour weights."""

    solved: object
    fixtures: tuple
    models: list
    model_of: tuple
    pixel: np.ndarray
    bounds: np.ndarray
    project: np.ndarray
    mix: np.ndarray
    rows: list
    scales: list
    emission: list
    constant: np.ndarray | None
    sensor_coef: list
    """Per fixture (S, 1 + kept): its members' sensor coefficients times their factors."""
    factor_sum: np.ndarray
    levels: list
    dark_weights: list
    dark_spectrum: list
    sensor_dark: np.ndarray
    candidates: list = field(default_factory=list)
    """(k, largest ΔE00 over the selection settings) of each k tried."""

    @property
    def k(self) -> int:
        return self.mix.shape[0]

    # -- the tables the page takes --------------------------------------------------------
    def colours(self, weights) -> np.ndarray:
        """(..., M + 2, 1 + k, 3) colours, K_m / pi folded in, of colour weights
        (..., M + 2, 41, 3)."""
        direct = weights[..., :1, :]
        bands = np.einsum("jb,...mbc->...mjc", self.mix, weights[..., 1:, :])
        return np.concatenate([direct, bands], axis=-2) * (observer_constant() / np.pi)

    def sensors(self, i: int, weights) -> np.ndarray:
        """(..., S, 3) lx of fixture ``i`` emitting colour weights (..., M + 2, 41, 3)."""
        return observer_constant() * np.einsum("sk,...kc->...sc", self.sensor_coef[i],
                                               weights[..., -1, :, :])

    @staticmethod
    def light_XYZ(weights) -> np.ndarray:
        """(..., 3) the XYZ of the spectra whose colour weights these are (lm/sr for an
        intensity table): the unit reflectance's direct weight times K_m."""
        return observer_constant() * weights[..., -1, 0, :]

    # -- a setting ------------------------------------------------------------------------
    def setting_weights(self, i: int, levels) -> np.ndarray:
        """(M + 2, 41, 3) net colour weights of fixture ``i`` at ``levels`` (C,)."""
        total = 0.0
        for channel, level in zip(self.levels[self.model_of[i]], levels, strict=True):
            total = total + np.tensordot(channel.coefficients([level])[0], channel.weights, 1)
        return np.asarray(total)

    def fixture_image(self, i: int, colours) -> np.ndarray:
        """(H * W, 3) float32 image of fixture ``i`` under ``colours`` (M + 2, 1 + k, 3),
        formed as the page forms it (float16 rows, float32 sums)."""
        rows = self.rows[i].astype(np.float32) * self.scales[i][:, None]
        colours = np.asarray(colours, np.float32)
        frag = np.zeros((self.pixel.size, 3), np.float32)
        for m in range(colours.shape[0]):
            a, b = self.bounds[m], self.bounds[m + 1]
            if b > a:
                frag[a:b] = rows[:, a:b].T @ colours[m]
        n = self.solved.width * self.solved.height
        image = np.stack([np.bincount(self.pixel, frag[:, c], minlength=n) for c in range(3)],
                         axis=1).astype(np.float32)
        pixels, values = self.emission[i]
        if pixels.size:
            image[pixels] += values[:, None] * colours[-1, 0] * np.float32(np.pi)
        return image

    def dark_image(self) -> np.ndarray:
        image = np.zeros((self.solved.width * self.solved.height, 3), np.float32)
        for i in range(len(self.fixtures)):
            image += self.fixture_image(i, self.colours(self.dark_weights[self.model_of[i]]))
        if self.constant is not None:
            image += self.constant.astype(np.float32)
        return image

    def image(self, setting, dark=None) -> np.ndarray:
        """(H * W, 3) float32 XYZ of ``setting`` {fixture: levels (C,)} as the page forms it:
        every fixture at its dark, plus each lit fixture's net image."""
        image = (self.dark_image() if dark is None else dark).copy()
        for i, f in enumerate(self.fixtures):
            levels = np.asarray(setting.get(f, 0))
            if np.any(levels):
                image += self.fixture_image(i, self.colours(self.setting_weights(i, levels)))
        return image

    def sensor_XYZ(self, setting) -> np.ndarray:
        """(S, 3) lx of ``setting`` as the page sums its tables."""
        total = np.array(self.sensor_dark, dtype=np.float64)
        for i, f in enumerate(self.fixtures):
            levels = np.asarray(setting.get(f, 0))
            if np.any(levels):
                total = total + self.sensors(i, self.setting_weights(i, levels))
        return total


def _fragments(solved):
    """The union of the components' fragments, sorted by material then pixel: (pixel,
    material, bounds, per component the union index of each of its fragments)."""
    materials = len(solved.material_names) + 2
    keys = [c.fragment_material.astype(np.int64) * (solved.width * solved.height)
            + c.fragment_pixel for c in solved.components]
    union = np.unique(np.concatenate(keys)) if keys else np.zeros(0, np.int64)
    n = solved.width * solved.height
    material, pixel = np.divmod(union, n)
    bounds = np.searchsorted(material, np.arange(materials + 1))
    return (pixel.astype(np.int32), material, bounds.astype(np.int32),
            [np.searchsorted(union, key) for key in keys])


def _is_channels(component) -> bool:
    return isinstance(component.spectrum, str)


def fixture_page(synthesis, selection, *, budget_bytes: float = ROW_BYTES_BUDGET,
                 bound: float = BAND_DELTA_E00, progress=None) -> FixturePage:
    """The page of ``synthesis`` (a :class:`~sim.synthesis.channels.FixtureSynthesis`, CIE
    observer): ``k`` the smallest whose page image of each of the ``selection`` settings
    is within ``bound`` ΔE00 of the exact one, within what ``budget_bytes`` allows."""
    from sim.synthesis.channels import fixed_images_added

    solved = synthesis.solved
    fixtures = tuple(synthesis.fixtures)
    models, model_of = [], []
    for f in fixtures:
        model = synthesis.models[f]
        found = next((j for j, m in enumerate(models) if m is model), None)
        if found is None:
            models.append(model)
            found = len(models) - 1
        model_of.append(found)
    pixel, material, bounds, where = _fragments(solved)
    n_frag = pixel.size
    members = {f: [k for k, c in enumerate(solved.components)
                   if _is_channels(c) and c.fixture == f] for f in fixtures}
    factors = {k: synthesis.groups[f].factors[k] for f in fixtures for k in members[f]}
    stacked = np.concatenate([solved.components[k].fragment_coef[:, 1:].astype(np.float64)
                              * factors[k] for f in fixtures for k in members[f]])
    weight = band_weights(solved, models)
    n_pixels = solved.width * solved.height
    emission, sensor_coef, factor_sum = [], [], []
    for f in fixtures:
        total = np.zeros(n_pixels)
        coef = 0.0
        for k in members[f]:
            total += factors[k] * solved.components[k].emission
            coef = coef + factors[k] * solved.components[k].sensor_coef
        lit = np.flatnonzero(total)
        emission.append((lit.astype(np.int32), total[lit].astype(np.float32)))
        sensor_coef.append(np.asarray(coef, np.float64))
        factor_sum.append(sum(factors[k] for k in members[f]))
    fixed = [k for k, c in enumerate(solved.components) if not _is_channels(c)]
    constant = fixed_images_added(solved, np.zeros((n_pixels, 3))) if fixed else None
    levels = [level_basis(solved, m) for m in models]
    dark_weights = [solved.weights(m.dark) for m in models]
    dark_spectrum = [m.dark[::SPECTRUM_STEP] for m in models]
    n_bands = stacked.shape[1]
    row_bytes = n_frag * 2 * 4 / 3 * len(fixtures)
    most = int(max(0, min(n_bands, MAX_PROFILES, budget_bytes // max(row_bytes, 1) - 1)))
    project_all, mix_all = band_profiles(stacked, weight, n_bands)
    page = None
    references = None
    tried = []
    for k in range(0, most + 1):
        page = _page_with(synthesis, fixtures, models, model_of, pixel, bounds, where, members,
                          factors, project_all[:k], mix_all[:k], emission, constant,
                          sensor_coef, np.array(factor_sum), levels, dark_weights,
                          dark_spectrum)
        if references is None:
            mask = ~solved.luminaire_pixels().reshape(-1)
            references = [ImageReference(synthesis.image_XYZ_exact(_full_setting(s, synthesis))
                                         .reshape(-1, 3), mask) for s in selection]
        dark = page.dark_image()
        worst = 0.0
        for i, (setting, reference) in enumerate(zip(selection, references, strict=True)):
            dE = float(reference.delta_E00(page.image(setting, dark)).max())
            worst = max(worst, dE)
            if dE > bound:  # the setting that failed is tried first next time
                selection = [setting] + selection[:i] + selection[i + 1:]
                references = [reference] + references[:i] + references[i + 1:]
                break
        tried.append((k, worst))
        if progress:
            progress(f"{k} band profiles: ΔE00 up to {worst:.3f}")
        if worst <= bound:
            break
    page.candidates = tried
    return page


def _full_setting(setting, synthesis) -> dict:
    return {f: np.asarray(setting.get(f, np.zeros(len(m.channels), np.int64)))
            for f, m in synthesis.models.items()}


def _page_with(synthesis, fixtures, models, model_of, pixel, bounds, where, members, factors,
               project, mix, emission, constant, sensor_coef, factor_sum, levels,
               dark_weights, dark_spectrum) -> FixturePage:
    solved = synthesis.solved
    rows, scales = [], []
    for f in fixtures:
        total = np.zeros((1 + project.shape[0], pixel.size))
        for k in members[f]:
            coef = solved.components[k].fragment_coef.astype(np.float64) * factors[k]
            total[0, where[k]] += coef[:, 0]
            if project.shape[0]:
                total[1:, where[k]] += (coef[:, 1:] @ project.T).T
        q, scale = _quantise_rows(total)
        rows.append(q)
        scales.append(scale)
    return FixturePage(solved, fixtures, models, tuple(model_of), pixel, bounds, project, mix,
                       rows, scales, emission, constant, sensor_coef, factor_sum, levels,
                       dark_weights, dark_spectrum,
                       np.asarray(synthesis.dark_sensor_XYZ(), np.float64))


def selection_settings(synthesis) -> list[dict]:
    """The settings ``k`` is chosen on: each fixture alone with every channel at its
    highest, each channel alone at its highest on every fixture, every fixture at 1 %."""
    models = synthesis.models
    top = {f: np.asarray(m.highest_level) for f, m in models.items()}
    out = [{f: top[f]} for f in models]
    names = list(dict.fromkeys(c for m in models.values() for c in m.channels))
    for name in names:
        out.append({f: np.where(np.array(m.channels) == name, top[f], 0)
                    for f, m in models.items()})
    out.append({f: np.maximum(top[f] // 100, 1) for f in models})
    return out


def check_settings(synthesis, seed: int = 23) -> list[dict]:
    """The settings the page's error is stated on: every fixture at the study's two
    patterns, every fixture at its highest, three random settings of every fixture and
    three of about half of them (the others dark), seeded."""
    from rig.analysis.pattern_images import STUDY_PATTERNS

    models = synthesis.models
    top = {f: np.asarray(m.highest_level) for f, m in models.items()}
    out = []
    for pattern in STUDY_PATTERNS:
        by_name = dict(zip("RGBY", pattern, strict=True))
        out.append({f: np.minimum([by_name.get(c, 0) for c in m.channels], top[f])
                    for f, m in models.items()})
    out.append(dict(top))
    rng = np.random.default_rng(seed)
    for lit_share in (1.0, 1.0, 1.0, 0.5, 0.5, 0.5):
        setting = {}
        for f in models:
            on = rng.random() < lit_share
            levels = rng.integers(0, top[f] + 1)
            setting[f] = levels if on else np.zeros_like(levels)
        out.append(setting)
    return out


def page_check(synthesis, page: FixturePage, settings) -> dict:
    """The page's image and sensors against the exact synthesis on ``settings``: the
    largest and mean per-pixel ΔE00, and the sensors' largest relative difference."""
    mask = ~synthesis.solved.luminaire_pixels().reshape(-1)
    dark = page.dark_image()
    worst, means, sensors = [], [], 0.0
    for setting in settings:
        full = _full_setting(setting, synthesis)
        exact = ImageReference(synthesis.image_XYZ_exact(full).reshape(-1, 3), mask)
        dE = exact.delta_E00(page.image(full, dark))
        worst.append(float(dE.max()))
        means.append(float(dE.mean()))
        want = synthesis.sensor_XYZ(full)[0]
        got = page.sensor_XYZ(full)
        scale = np.maximum(np.abs(want).max(), 1e-300)
        sensors = max(sensors, float(np.abs(got - want).max() / scale))
    at = int(np.argmax(worst))
    return {"settings": len(worst), "max": max(worst), "mean": float(np.mean(means)),
            "sensor_relative": sensors,
            "worst_setting": {str(f): [int(v) for v in np.asarray(levels)]
                              for f, levels in _full_setting(settings[at], synthesis).items()}}
