"""Images and sensor readings of any levels of the characterised luminaires, no ray traced.

A solved transport (:class:`~sim.render.solved.SolvedTransport`) is linear in each
component's emitted spectrum. A ``"channels"`` component takes the levels of its fixture
(the rig luminaire it is; None for the one pattern the luminaires naming no fixture
share): its spectrum is its fixture's characterised ``D + sum_c (S_c(L_c) - D)``.

- :class:`ChannelSynthesis`: one pattern for every ``"channels"`` component (one
  characterisation, the same levels everywhere, as before fixtures existed);
- :class:`FixtureSynthesis`: each fixture its own characterisation and levels, a
  *setting* ``{fixture: levels}``.

Both are made of :class:`ChannelGroup` s, a group being the ``"channels"`` components
that take one model's levels (ChannelSynthesis: one group of all of them; FixtureSynthesis:
a group per fixture), and share every formula: the per-level weight tables of the
sensors, the per-channel weight-space SVD of the basis images, the components' fixed
spectra. So FixtureSynthesis of a transport with one fixture gives ChannelSynthesis's
sensors and basis bit for bit; its :meth:`FixtureSynthesis.images` are formed from the
fragments' coefficients instead (:mod:`sim.synthesis.fragments`: their cost and
memory grow with neither the fixtures' characterisations' ranks nor their channel images),
so they differ from ChannelSynthesis's at float32 rounding and the SVDs' truncation.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from sim.colour.datasets import K_M_LM_PER_W
from sim.errors import RenderError


def _is_channels(component) -> bool:
    return isinstance(component.spectrum, str)


def fixture_label(fixture) -> str:
    """A fixture as messages name it: ``'L3'``, or the shared pattern of None."""
    return "the shared pattern (no fixture)" if fixture is None else repr(fixture)


class ChannelGroup:
    """The ``"channels"`` components ``members`` (indices into ``solved.components``) that
    take the levels of one characterisation ``model``
    (:class:`sim.instruments.channel_model.ChannelModel`; "full", the level photometric
    scales name, is every channel at its highest characterised level). ``svd_cache``: a
    dict shared by the groups of one synthesis, so that groups of one model (and
    observer) take its SVD once."""

    IMAGE_TOLERANCE = 1e-6
    """Largest relative residual of any level's net colour weights outside the basis."""

    def __init__(self, solved, model, members, observer=None, svd_cache=None,
                 image_tolerance: float | None = None):
        self.solved, self.model, self.observer = solved, model, observer
        self.members = tuple(members)
        self.full_spectrum = model.pattern_spectra(model.highest_level)[0]
        self.factors = {k: solved.component_factor(k, self.full_spectrum) for k in self.members}
        self.tolerance = self.IMAGE_TOLERANCE if image_tolerance is None else image_tolerance
        self._svd_cache = {} if svd_cache is None else svd_cache
        self._tables = None
        self._basis = None

    # -- sensors ---------------------------------------------------------------------------
    def sensor_tables(self) -> dict:
        """Per member ``(w_dark (1 + kept, 3), net (C, L + 1, 1 + kept, 3))``: the unit
        reflectance's colour weights of the dark and of each channel's net spectrum at each
        level (0 above its highest), times the member's factor."""
        if self._tables is None:
            unit = [len(self.solved.material_names) + 1]
            tables = {}
            for k in self.members:
                factor = self.factors[k]
                table = self.model.table * factor  # (C, L + 1, W)
                dark = self.model.dark * factor
                w_levels = self.solved.weights(table, unit)[..., 0, :, :]  # (C, L+1, K, 3)
                w_dark = self.solved.weights(dark, unit)[0]
                net = np.where(np.isfinite(w_levels), w_levels - w_dark, 0.0)
                tables[k] = (w_dark, net)
            self._tables = tables
        return self._tables

    def member_weights(self, k: int, levels) -> np.ndarray:
        """(N, 1 + kept, 3) unit-reflectance weights of member ``k`` at checked levels (N, C)."""
        w_dark, net = self.sensor_tables()[k]
        return w_dark + net[np.arange(levels.shape[1]), levels].sum(axis=1)

    def channel_sensor_XYZ(self, channel: int, levels) -> np.ndarray:
        """(L, S, 3) lx: the net of channel ``channel`` alone at ``levels`` (L,) over the
        dark, summed over the members."""
        total = 0.0
        for k in self.members:
            _, net = self.sensor_tables()[k]
            total = total + np.einsum("sk,lkc->lsc", self.solved.components[k].sensor_coef,
                                      net[channel, levels])
        return K_M_LM_PER_W * np.asarray(total)

    # -- images ----------------------------------------------------------------------------
    def member_image(self, weights) -> np.ndarray:
        """(H * W, 3) float64 image of the members emitting colour weights ``weights``
        (M + 2, 1 + kept, 3) per unit of their fixture's spectrum."""
        n = self.solved.width * self.solved.height
        image = np.zeros((n, 3))
        for k in self.members:
            image += self.solved.weights_image(k, weights * self.factors[k], self.observer)
        return image

    def _svd(self):
        """Per channel ``(vectors (rank, ...), coefficients (L + 1, rank) float32, rank,
        residual)``: the truncated SVD of its net colour weights over its levels (see
        :meth:`ChannelSynthesis.image_basis`); it depends on the model, the observer and
        the transport's materials and bands only, so groups of one model share it."""
        key = (id(self.model), id(self.observer), self.tolerance)
        if key in self._svd_cache:
            return self._svd_cache[key][1]
        solved = self.solved
        table = np.where(np.isfinite(self.model.table), self.model.table, 0.0)
        dark = self.model.dark
        channels = []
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
            good = np.flatnonzero(worst <= self.tolerance)
            rank = int(good[0]) + 1 if good.size else vt.shape[0]
            channels.append((vt[:rank], np.ascontiguousarray(coef[:, :rank], np.float32), rank,
                             float(worst[rank - 1])))
        self._svd_cache[key] = (self.model, channels)  # the model kept: its id stays its own
        return channels

    def basis_parts(self) -> dict:
        """The group's share of the basis images: ``constant`` (H * W * 3,) float64, its
        members at the dark; per channel the ``coefficients`` (levels, rank_c) float32 of its
        SVD, ``ranks``, the ``residual`` kept, and ``fill(out)`` writing its images
        (sum ranks, H * W * 3) float32 into ``out`` row by row."""
        if self._basis is None:
            solved = self.solved
            if not solved.has_image:
                raise RenderError("this transport was solved for the sensors only: no image")
            dark_weights = solved.weights(self.model.dark, observer=self.observer)
            channels = self._svd()
            self._basis = {"constant": self.member_image(dark_weights).reshape(-1),
                           "coefficients": [c[1] for c in channels],
                           "ranks": [c[2] for c in channels],
                           "residual": max((c[3] for c in channels), default=0.0),
                           "vectors": [c[0] for c in channels], "shape": dark_weights.shape}
        return self._basis

    def fill_images(self, out) -> None:
        """Write the group's channel images (sum of ranks, H * W * 3) into ``out``."""
        parts = self.basis_parts()
        row = 0
        for vt in parts["vectors"]:
            for v in vt:
                out[row] = self.member_image(v.reshape(parts["shape"])).reshape(-1)
                row += 1

    def pattern_coefficients(self, levels) -> list:
        """Per channel the (N, rank_c) float32 SVD coefficients of checked levels (N, C)."""
        tables = self.basis_parts()["coefficients"]
        return [table[levels[:, c]] for c, table in enumerate(tables)]


def fixed_images_added(solved, constant, observer=None):
    """``constant`` (H * W, 3) with each fixed-spectrum component's image added, one by one
    in component order (the order every synthesis adds them in)."""
    for k, comp in enumerate(solved.components):
        if not _is_channels(comp):
            constant += solved.component_image(k, comp.spectrum * solved.component_factor(k),
                                               observer)
    return constant


class _Synthesis:
    """What ChannelSynthesis and FixtureSynthesis share: groups, the fixed components, the
    sensor sum over components in their order, the stacked basis."""

    def _setup(self, solved, groups: dict, observer):
        self.solved, self.observer = solved, observer
        self.groups = groups  # fixture (or None) -> ChannelGroup
        self._group_of = {k: g for g in groups.values() for k in g.members}
        self._fixed_tables = None
        self._image_basis = None

    def _fixed_weights(self) -> dict:
        if self._fixed_tables is None:
            unit = [len(self.solved.material_names) + 1]
            self._fixed_tables = {
                k: self.solved.weights(c.spectrum * self.solved.component_factor(k), unit)[0]
                for k, c in enumerate(self.solved.components) if not _is_channels(c)}
        return self._fixed_tables

    def _sensor_sum(self, levels_of, rows: int, direct_only: bool) -> np.ndarray:
        """(N, S, 3) lx: every component in order, a group's members at
        ``levels_of[group]`` (N, C) checked."""
        total = 0.0
        fixed = self._fixed_weights()
        for k, comp in enumerate(self.solved.components):
            group = self._group_of.get(k)
            W = fixed[k] if group is None else group.member_weights(k, levels_of[id(group)])
            coef = comp.sensor_coef
            if direct_only:
                coef = coef[:, :1]
                W = W[..., :1, :]
            total = total + np.einsum("sk,...kc->...sc", coef, W)
        out = K_M_LM_PER_W * np.asarray(total)
        return np.broadcast_to(out, (rows,) + out.shape[-2:])

    def _stacked_basis(self) -> dict:
        """The basis images of every group stacked: row 0 the constant (every group at its
        dark, then the fixed components), then each group's channel images in group order."""
        if self._image_basis is not None:
            return self._image_basis
        solved = self.solved
        if not solved.has_image:
            raise RenderError("this transport was solved for the sensors only: no image")
        n = solved.width * solved.height
        parts = [g.basis_parts() for g in self.groups.values()]
        constant = np.zeros((n, 3))
        for p in parts:
            constant += p["constant"].reshape(n, 3)
        constant = fixed_images_added(solved, constant, self.observer)
        sizes = [sum(p["ranks"]) for p in parts]
        images = np.empty((1 + sum(sizes), n * 3), np.float32)  # filled row by row
        images[0] = constant.reshape(-1)
        row = 1
        for group, size in zip(self.groups.values(), sizes, strict=True):
            group.fill_images(images[row:row + size])
            row += size
        self._image_basis = {"images": images, "parts": parts, "sizes": sizes}
        return self._image_basis


class ChannelSynthesis(_Synthesis):
    """Images and sensor readings of patterns of a characterised luminaire, no ray traced.

    Parameters
    ----------
    solved : a transport of a scene whose luminaires use ``"channels"`` (or not:
        then patterns change nothing). Every ``"channels"`` component takes the pattern,
        whatever its fixture (for a fixture's own levels: :class:`FixtureSynthesis`).
    model : a :class:`sim.instruments.channel_model.ChannelModel`; "full" is every channel
        at its highest characterised level (the level photometric scales name).
    observer : the observer of the images (:meth:`image`): None for the CIE 1931
        observer (XYZ, cd/m^2), or a camera's (its signal, W/(m^2 sr)); sensor
        readings are always CIE (lx).

    Sensor readings of many patterns use per-level weight tables, as
    :meth:`ChannelModel.pattern_XYZ` does for colour: a pattern's weights are
    the dark's plus each channel's net weights at its level.
    """

    IMAGE_TOLERANCE = ChannelGroup.IMAGE_TOLERANCE
    """Largest relative residual of any level's net spectrum outside the image basis."""

    def __init__(self, solved, model, observer=None):
        members = [k for k, c in enumerate(solved.components) if _is_channels(c)]
        self.model = model
        self._group = ChannelGroup(solved, model, members, observer,
                                   image_tolerance=self.IMAGE_TOLERANCE)
        self._setup(solved, {"pattern": self._group}, observer)
        self.full_spectrum = self._group.full_spectrum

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
        self.image_basis()
        levels = self.model.check_levels(levels)
        parts = [np.ones((levels.shape[0], 1), np.float32)]
        parts += self._group.pattern_coefficients(levels)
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
        stacked = self._stacked_basis()
        (part,) = stacked["parts"]
        return {"images": stacked["images"], "coefficients": part["coefficients"],
                "ranks": part["ranks"], "residual": part["residual"]}

    def sensor_XYZ(self, levels, direct_only: bool = False) -> np.ndarray:
        """(N, S, 3) sensor XYZ in lx of patterns (N, C) (or (C,) for one)."""
        levels = self.model.check_levels(levels)
        return self._sensor_sum({id(self._group): levels}, levels.shape[0], direct_only)


class FixtureSynthesis(_Synthesis):
    """Images and sensor readings of *settings*: each fixture (rig luminaire) of a transport
    at its own levels, from its own characterisation, no ray traced.

    Parameters
    ----------
    solved : a transport (:class:`~sim.render.solved.SolvedTransport`); its fixtures are
        :attr:`~sim.render.solved.SolvedTransport.fixtures` (None: the ``"channels"``
        luminaires that name no fixture, one pattern for all of them).
    models : ``{fixture: ChannelModel}`` for every fixture of the transport (a fixture's
        dark is what it shows when a setting leaves it out); a model for a fixture the
        transport does not have is refused.
    observer : as :class:`ChannelSynthesis`'s (images only; sensors are CIE lx).

    A *setting* is ``{fixture: levels}``, levels (C,) or (N, C) in the fixture's model's
    channel order (N settings at once; a (C,) row, or one of (1, C), stands for all N); a
    fixture the setting leaves out is at its dark.

    Per fixture a :class:`ChannelGroup` (its components, its model): its per-level weight
    tables give the sensors. A setting's image (:meth:`images`) is formed from the
    transport's fragment coefficients and each component's colour weights at the setting
    (:class:`~sim.synthesis.fragments.FragmentImages`, made once: the direct light
    exact, the interreflected through an SVD per material). :meth:`image_basis` (the
    per-channel weight-space SVD of :meth:`ChannelSynthesis.image_basis` per fixture,
    basis images of each fixture's light alone, stacked) is still there for callers that
    want per-channel images; with many fixtures or a measured characterisation it is large
    (16 fixtures of the synthetic luminaire: 273 images, 161 MB).
    """

    def __init__(self, solved, models: Mapping, observer=None):
        fixtures = solved.fixtures
        unknown = [f for f in models if f not in fixtures]
        if unknown:
            raise RenderError(f"a model for fixture {fixture_label(unknown[0])}, which the "
                              f"transport does not have; its fixtures: {_listed(fixtures)}")
        missing = [f for f in fixtures if f not in models]
        if missing:
            raise RenderError(f"no channel model for fixture {fixture_label(missing[0])}; "
                              f"give one for each of {_listed(fixtures)}")
        cache: dict = {}
        groups = {f: ChannelGroup(solved, models[f],
                                  [k for k, c in enumerate(solved.components)
                                   if _is_channels(c) and c.fixture == f], observer, cache)
                  for f in fixtures}
        self.models = {f: models[f] for f in fixtures}
        self._setup(solved, groups, observer)
        self._fragments = None

    @property
    def fixtures(self) -> tuple:
        return tuple(self.groups)

    def levels(self, setting: Mapping) -> tuple[dict, int]:
        """``({fixture: (N, C) int levels}, N)`` of a setting, every fixture present (the
        absent at level 0), each row checked against its model."""
        unknown = [f for f in setting if f not in self.groups]
        if unknown:
            raise RenderError(f"setting: fixture {fixture_label(unknown[0])} is not in the "
                              f"transport; its fixtures: {_listed(self.fixtures)}")
        checked = {}
        for f, values in setting.items():
            try:
                checked[f] = self.models[f].check_levels(values)
            except ValueError as error:
                raise RenderError(f"setting: fixture {fixture_label(f)}: {error}") from None
        rows = max((v.shape[0] for v in checked.values()), default=1)
        out = {}
        for f, model in self.models.items():
            values = checked.get(f)
            if values is None:
                values = np.zeros((1, len(model.channels)), np.int64)
            if values.shape[0] not in (1, rows):
                raise RenderError(f"setting: fixture {fixture_label(f)} has "
                                  f"{values.shape[0]} rows of levels and another {rows}; give "
                                  "each fixture one row or the same number")
            out[f] = np.broadcast_to(values, (rows, values.shape[1]))
        return out, rows

    def sensor_XYZ(self, setting: Mapping, direct_only: bool = False) -> np.ndarray:
        """(N, S, 3) sensor XYZ in lx of a setting (see the class docstring)."""
        levels, rows = self.levels(setting)
        return self._sensor_sum({id(self.groups[f]): v for f, v in levels.items()}, rows,
                                direct_only)

    def dark_sensor_XYZ(self) -> np.ndarray:
        """(S, 3) lx with every fixture at its dark (and the fixed spectra)."""
        return np.array(self.sensor_XYZ({})[0])

    def channel_sensor_XYZ(self, fixture, channel, levels) -> np.ndarray:
        """(L, S, 3) lx: channel ``channel`` (its index in the fixture's model, or its name)
        of ``fixture`` alone at ``levels`` (L,) minus the dark: its net gain."""
        if fixture not in self.groups:
            raise RenderError(f"fixture {fixture_label(fixture)} is not in the transport; its "
                              f"fixtures: {_listed(self.fixtures)}")
        model = self.models[fixture]
        names = tuple(model.channels)
        if isinstance(channel, str):
            if channel not in names:
                raise RenderError(f"fixture {fixture_label(fixture)} has no channel "
                                  f"{channel!r}; its channels: {', '.join(names)}")
            channel = names.index(channel)
        if not 0 <= int(channel) < len(names):
            raise RenderError(f"channel index {channel} of fixture {fixture_label(fixture)}: "
                              f"expected 0..{len(names) - 1} ({', '.join(names)})")
        channel = int(channel)
        levels = np.asarray(levels).reshape(-1)
        rows = np.zeros((levels.size, len(names)), levels.dtype if levels.size else np.int64)
        rows[:, channel] = levels
        try:
            levels = model.check_levels(rows)[:, channel]
        except ValueError as error:
            raise RenderError(f"fixture {fixture_label(fixture)}: {error}") from None
        return self.groups[fixture].channel_sensor_XYZ(channel, levels)

    def spectra(self, setting: Mapping) -> list:
        """Each component's (W,) spectrum of one setting (its first row)."""
        levels, _ = self.levels(setting)
        spectra = []
        for k, comp in enumerate(self.solved.components):
            group = self._group_of.get(k)
            if group is None:
                spectra.append(comp.spectrum * self.solved.component_factor(k))
                continue
            f = comp.fixture
            S = self.models[f].pattern_spectra(levels[f][:1])[0]
            spectra.append(S * group.factors[k])
        return spectra

    def image_XYZ_exact(self, setting: Mapping) -> np.ndarray:
        """(H, W, 3) image of one setting formed from its components' 1 nm spectra (the
        reference of :meth:`image`)."""
        return self.solved.image_XYZ(self.spectra(setting), self.observer)

    def image_basis(self) -> dict:
        """The stacked basis: ``images`` (K, H * W * 3) float32 (row 0 the constant, then
        each fixture's channel images), ``ranks`` {fixture: per channel}, ``residual``."""
        stacked = self._stacked_basis()
        parts = dict(zip(self.groups, stacked["parts"], strict=True))
        return {"images": stacked["images"],
                "ranks": {f: p["ranks"] for f, p in parts.items()},
                "residual": max((p["residual"] for p in parts.values()), default=0.0)}

    def pattern_weights(self, setting: Mapping) -> np.ndarray:
        """(N, K) float32 weights of the stacked basis images of a setting."""
        self.image_basis()
        levels, rows = self.levels(setting)
        parts = [np.ones((rows, 1), np.float32)]
        for f, group in self.groups.items():
            parts += group.pattern_coefficients(levels[f])
        return np.concatenate(parts, axis=1)

    def fragment_images(self):
        """``(FragmentImages, members, constant)``: the
        :class:`~sim.synthesis.fragments.FragmentImages` of the ``"channels"``
        components (None without any), their indices, and the (H * W, 3) float32 image of
        the fixed spectra (None when there is none), made once."""
        if self._fragments is None:
            from sim.synthesis.fragments import FragmentImages

            solved = self.solved
            if not solved.has_image:
                raise RenderError("this transport was solved for the sensors only: no image")
            members = sorted(self._group_of)
            fragments = FragmentImages(solved, members, self.observer) if members else None
            constant = fixed_images_added(solved, np.zeros((solved.width * solved.height, 3)),
                                          self.observer).astype(np.float32)
            if fragments is not None and not constant.any():
                constant = None  # no fixed spectrum: nothing to add
            self._fragments = (fragments, members, constant)
        return self._fragments

    def images(self, setting: Mapping) -> np.ndarray:
        """(N, H, W, 3) float32 images of a setting of N rows, from the fragments'
        coefficients (:mod:`sim.synthesis.fragments`): each component's exact colour
        weights at its fixture's levels, its direct light exact, its interreflected light
        through an SVD per material truncated at
        :data:`~sim.synthesis.fragments.SVD_TOLERANCE` of the largest singular
        value. Against :meth:`image_XYZ_exact` (the 1 nm spectra) each pixel is within
        :meth:`image_bound` plus float32 rounding (a few 1e-7 of the pixel); on the
        benchmarks' 16 fixtures about 1e-6 of the image's largest value. Neither its
        cost nor its memory depends on the characterisations' ranks (unlike
        :meth:`image_basis`, kept for callers that want per-channel images)."""
        fragments, members, constant = self.fragment_images()
        levels, rows = self.levels(setting)
        shape = (rows, self.solved.height, self.solved.width, 3)
        if fragments is None:
            return np.broadcast_to(constant, (rows,) + constant.shape).reshape(shape).copy()
        out = fragments.image(self._member_weights(fragments, members, levels))
        if constant is not None:
            out += constant
        return out.reshape(shape)

    def image_bound(self, setting: Mapping) -> np.ndarray:
        """(N, H, W, 3) the bound of the SVD's truncation on each pixel of :meth:`images`
        (:meth:`FragmentImages.bound <sim.synthesis.fragments.FragmentImages.bound>`)."""
        fragments, members, _ = self.fragment_images()
        levels, rows = self.levels(setting)
        shape = (rows, self.solved.height, self.solved.width, 3)
        if fragments is None:
            return np.zeros(shape)
        return fragments.bound(self._member_weights(fragments, members, levels)).reshape(shape)

    def _member_weights(self, fragments, members, levels) -> np.ndarray:
        """(K, N, M' + 1, 1 + kept, 3) colour weights of the members at checked levels."""
        spectra = {}
        for f, values in levels.items():
            table = self.models[f].table
            dark = self.models[f].dark
            net = table[np.arange(table.shape[0]), values] - dark  # (N, C, W)
            spectra[f] = dark + net.sum(axis=1)
        stack = np.stack([spectra[self.solved.components[k].fixture]
                          * self._group_of[k].factors[k] for k in members])
        return fragments.member_weights(stack)

    def image(self, setting: Mapping) -> np.ndarray:
        """(H, W, 3) float32 image of one setting (its levels (C,) per fixture)."""
        images = self.images(setting)
        if images.shape[0] != 1:
            raise RenderError(f"image(setting): the setting has {images.shape[0]} rows; "
                              "give one row per fixture, or use images()")
        return images[0]


def _listed(fixtures) -> str:
    return ", ".join("(no fixture)" if f is None else str(f) for f in fixtures) or "none"
