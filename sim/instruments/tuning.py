"""Levels for a target colour and illuminance: the model step and the loop's correction.

A luminaire of C channels gives, at levels ``L``, the tristimulus values
``XYZ(L) = D + sum_c T_c(L_c)`` (:class:`LevelTables`: the dark's XYZ and each channel's
XYZ above it at every level, from a characterisation, at the meter or at a scene's
sensor). A target (illuminance E and chromaticity x, y) fixes three numbers; with four
channels one degree of freedom is left, the metamer choice.

**The model step** (:func:`model_step`). Each channel's XYZ keeps nearly one direction
``v_c`` (its XYZ at full) while its level changes its size ``u_c`` (0..1, monotone in
the level), so ``XYZ = D + A u`` with ``A = [v_c]`` (3 x C): the solutions form the
segment ``u = u_p + t n`` (``u_p = A^+ (XYZ_t - D)``, ``n`` the null vector of ``A``)
inside ``0 <= u <= 1``. An empty segment is an unreachable target
(:class:`UnreachableTarget`, naming the nearest reachable one). Candidates along the
segment are solved exactly on the tables (a few fixed-point steps in ``u``), rounded to
whole levels (the best of each channel's floor and ceiling), scored by the objective
(:data:`OBJECTIVES`), and the best one's neighbourhood is sampled again, finer.

**The loop's correction** (:class:`Broyden`): from the measured error and the model's
Jacobian ``dXYZ/dL`` at the current levels, the minimum-norm Newton step in level space
(kept in 0..highest: a channel that would leave the range is held at its bound and the
others solve the rest); after each measurement the Jacobian takes Broyden's (1965)
rank-one update from the step made and the change measured, so the model's error (a
shared heat sink, a meter's filters) is learnt on the way.

References
----------
Broyden, C. G. (1965). A class of methods for solving nonlinear simultaneous equations.
Mathematics of Computation, 19(92), 577-593.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.colour.difference import illuminance_error, relative_delta_E, relative_Lab
from sim.colour.grid import CANONICAL_GRID
from sim.colour.quality import colour_fidelity_index_many, colour_rendering_index_many
from sim.errors import SimError

OBJECTIVES = {"ra": "highest CIE 13.3 Ra", "rf": "highest ANSI/IES TM-30 Rf",
              "flux": "least radiant flux"}
"""The metamer choices of :func:`model_step` and what each maximises or minimises."""
JACOBIAN_SPAN = 10
"""Levels either side over which the model's Jacobian is a secant (a characterisation's
interpolated table has a kink at every measured level)."""


class UnreachableTarget(SimError, ValueError):
    """A target the luminaire cannot give: ``nearest`` is the closest reachable one,
    (E in lx, x, y)."""

    def __init__(self, message: str, nearest: tuple[float, float, float]):
        super().__init__(message)
        self.nearest = nearest


def target_XYZ(E_lx: float, x: float, y: float) -> np.ndarray:
    """(3,) XYZ in lx of illuminance ``E_lx`` at chromaticity x, y."""
    return np.array([x / y * E_lx, E_lx, (1 - x - y) / y * E_lx])


@dataclass(frozen=True)
class Tolerances:
    delta_e: float = 0.5
    """ΔE*ab, each colour at Y = 100, against :attr:`white`
    (:func:`sim.colour.difference.relative_delta_E`)."""
    illuminance: float = 0.01
    """Relative."""
    white: str = "D65"
    """The CIELAB reference white of :attr:`delta_e` (``--white``)."""

    def delta_E(self, XYZ, target) -> np.ndarray:
        """ΔE*ab of (..., 3) readings to the target, each at Y = 100, against
        :attr:`white`; NaN where a reading has no light."""
        return relative_delta_E(XYZ, target, self.white)

    def resolved(self, uncertainty: ReadingUncertainty) -> bool:
        """Whether the readings' standard errors are within a third of each tolerance (a
        target can then be told met or not; NaN, one reading: not resolved)."""
        return bool(uncertainty.delta_e_sem <= self.delta_e / 3
                    and uncertainty.e_error_sem <= self.illuminance / 3)

    def met_surely(self, delta_e: float, e_error: float,
                   uncertainty: ReadingUncertainty) -> bool:
        """Met beyond the meter's noise: each error plus twice its standard error is
        within its tolerance (so fresh readings would confirm it)."""
        return bool(delta_e + 2 * uncertainty.delta_e_sem <= self.delta_e
                    and abs(e_error) + 2 * uncertainty.e_error_sem <= self.illuminance)

    def fit(self, XYZ, target) -> np.ndarray:
        """How far inside the tolerances: <= 1 meets both (the larger of the two ratios)."""
        fit = np.maximum(self.delta_E(XYZ, target) / self.delta_e,
                         np.abs(illuminance_error(XYZ, target)) / self.illuminance)
        return np.where(np.isnan(fit), np.inf, fit)  # no light: no colour, never fits


@dataclass(frozen=True)
class ReadingUncertainty:
    """What ``n`` meter readings of one setting say and how surely (:func:`reading_uncertainty`).

    ``sem`` is the standard error of the mean XYZ (sample standard deviation, ddof 1, over
    sqrt n). ``delta_e_sem`` is the standard error of the mean's ΔE*ab to the target (the
    delta method): the spread of the readings' relative L*, a*, b* (each at Y = 100 against
    the tolerances' white) along the direction from the target to their mean, over sqrt n;
    where the mean sits on the target (no direction), along their widest axis.
    ``e_error_sem`` is the standard error of ``Y / E - 1``. NaN with one reading (no
    spread to estimate)."""

    mean: np.ndarray
    sem: np.ndarray
    n: int
    delta_e_sem: float
    e_error_sem: float


def reading_uncertainty(readings, target, white="D65") -> ReadingUncertainty:
    """Mean and standard errors of (n, 3) XYZ readings against the (3,) ``target``."""
    readings = np.asarray(readings, dtype=np.float64).reshape(-1, 3)
    target = np.asarray(target, dtype=np.float64)
    n = readings.shape[0]
    mean = readings.mean(axis=0) if n else np.full(3, np.nan)
    if n < 2:
        nan = float("nan")
        return ReadingUncertainty(mean, np.full(3, nan), n, nan, nan)
    sem = readings.std(axis=0, ddof=1) / np.sqrt(n)
    Lab = relative_Lab(readings, white)
    covariance = np.cov(Lab, rowvar=False, ddof=1) / n  # of the mean's Lab
    towards = relative_Lab(mean, white) - relative_Lab(target, white)
    length = np.linalg.norm(towards)
    if length > 0:
        delta_e_sem = float(np.sqrt(towards @ covariance @ towards) / length)
    else:
        delta_e_sem = float(np.sqrt(np.linalg.eigvalsh(covariance)[-1]))
    return ReadingUncertainty(mean, sem, n, delta_e_sem, float(sem[1] / target[1]))


@dataclass(frozen=True)
class LevelTables:
    """XYZ (lx) of a luminaire's levels where the meter stands: ``dark_XYZ`` (3,) and
    ``net_XYZ`` (C, levels + 1, 3), each channel alone above the dark (0 above
    ``highest_level`` (C,))."""

    dark_XYZ: np.ndarray
    net_XYZ: np.ndarray
    highest_level: np.ndarray

    @classmethod
    def from_pattern_XYZ(cls, pattern_XYZ: Callable, highest_level) -> LevelTables:
        """Tables from any ``pattern_XYZ(levels (N, C)) -> (N, 3)`` that is the dark plus
        each channel's part (a channel model's, a scene sensor's): one call on every
        channel alone at every level."""
        highest = np.asarray(highest_level, dtype=np.int64)
        C, top = highest.size, int(highest.max())
        levels = np.zeros((C, top + 1, C), dtype=np.int64)
        for c in range(C):
            levels[c, :, c] = np.minimum(np.arange(top + 1), highest[c])
        XYZ = np.asarray(pattern_XYZ(levels.reshape(-1, C))).reshape(C, top + 1, 3)
        dark = np.asarray(pattern_XYZ(np.zeros((1, C), dtype=np.int64)))[0]
        net = XYZ - dark
        net[np.arange(top + 1)[None, :] > highest[:, None]] = 0.0
        return cls(dark, net, highest)

    @property
    def channels(self) -> int:
        return self.net_XYZ.shape[0]

    def XYZ(self, levels) -> np.ndarray:
        """(N, 3) XYZ of (N, C) levels, whole or not (linear between whole levels)."""
        levels = np.clip(np.atleast_2d(np.asarray(levels, dtype=np.float64)), 0,
                         self.highest_level)
        low = np.floor(levels).astype(np.int64)
        high = np.minimum(low + 1, self.highest_level)
        frac = (levels - low)[..., None]
        c = np.arange(self.channels)
        parts = (1 - frac) * self.net_XYZ[c, low] + frac * self.net_XYZ[c, high]
        return self.dark_XYZ + parts.sum(axis=-2)

    def jacobian(self, levels) -> np.ndarray:
        """(3, C) dXYZ/dL at (C,) levels: the secant over :data:`JACOBIAN_SPAN` levels."""
        levels = np.asarray(levels, dtype=np.float64)
        J = np.empty((3, self.channels))
        for c in range(self.channels):
            low = max(levels[c] - JACOBIAN_SPAN, 0.0)
            high = min(levels[c] + JACOBIAN_SPAN, float(self.highest_level[c]))
            a, b = levels.copy(), levels.copy()
            a[c], b[c] = low, high
            J[:, c] = (self.XYZ(b)[0] - self.XYZ(a)[0]) / max(high - low, 1e-9)
        return J


@dataclass(frozen=True)
class ModelStep:
    levels: tuple[int, ...]
    predicted_XYZ: np.ndarray
    """(3,) the tables' XYZ at :attr:`levels`."""
    objective: str
    score: float
    """Ra, Rf, or radiant flux (the spectrum's integral) at :attr:`levels`."""
    candidates: int
    """How many metamers were scored."""


class _Segment:
    """The linear metamer model of the module docstring: sizes ``u`` and their levels."""

    def __init__(self, tables: LevelTables):
        self.tables = tables
        c = np.arange(tables.channels)
        full = tables.net_XYZ[c, tables.highest_level]  # (C, 3)
        self.A = full.T
        self.A_pinv = np.linalg.pinv(self.A)
        self.null = np.linalg.svd(self.A)[2][-1]
        sizes = tables.net_XYZ @ full.T / np.einsum("ij,ij->i", full, full)[:, None, None]
        sizes = sizes[c, :, c]  # (C, levels + 1): each channel on its own direction
        self.sizes = np.maximum.accumulate(sizes, axis=1)  # monotone, for inversion

    def interval(self, XYZ) -> tuple[float, float, np.ndarray]:
        """(t_low, t_high, u_p): the segment of metamers of ``XYZ``; empty when low > high."""
        u_p = self.A_pinv @ (np.asarray(XYZ) - self.tables.dark_XYZ)
        low, high = -np.inf, np.inf
        for u, n in zip(u_p, self.null, strict=True):
            if abs(n) < 1e-12:
                if not -1e-9 <= u <= 1 + 1e-9:
                    return 1.0, 0.0, u_p
                continue
            a, b = sorted(((0 - u) / n, (1 - u) / n))
            low, high = max(low, a), min(high, b)
        return low, high, u_p

    def levels(self, u) -> np.ndarray:
        """(N, C) whole-or-not levels of sizes (N, C)."""
        out = np.empty_like(u)
        for c in range(self.tables.channels):
            top = int(self.tables.highest_level[c])
            out[:, c] = np.interp(u[:, c], self.sizes[c, :top + 1], np.arange(top + 1))
        return out

    def solve(self, XYZ, t) -> np.ndarray:
        """(N, C) levels of the metamers at ``t`` (N,), solved on the tables."""
        _, _, u_p = self.interval(XYZ)
        u = np.clip(u_p + np.asarray(t)[:, None] * self.null, 0.0, 1.0)
        for _ in range(4):  # the directions drift with level: fixed-point steps in u
            residual = np.asarray(XYZ) - self.tables.XYZ(self.levels(u))
            u = np.clip(u + residual @ self.A_pinv.T, 0.0, 1.0)
        return self.levels(u)


def whole_levels(tables: LevelTables, levels, target, tolerances: Tolerances
                 ) -> tuple[np.ndarray, np.ndarray]:
    """((N, C) whole levels, (N,) fit): each row's best of its channels' floors and ceilings
    (2^C combinations) by :meth:`Tolerances.fit` to ``target`` on the tables."""
    levels = np.atleast_2d(levels)
    C = levels.shape[1]
    bits = (np.arange(2 ** C)[:, None] >> np.arange(C)) & 1  # (2^C, C)
    combos = np.minimum(np.floor(levels)[:, None, :].astype(np.int64) + bits,
                        tables.highest_level)
    fit = tolerances.fit(tables.XYZ(combos.reshape(-1, C)).reshape(*combos.shape[:2], 3),
                         target)
    best = np.argmin(fit, axis=1)
    rows = np.arange(levels.shape[0])
    return combos[rows, best], fit[rows, best]


def _scores(objective: str, spectra) -> np.ndarray:
    """Higher is better: Ra, Rf, or minus the radiant flux."""
    if objective == "ra":
        return colour_rendering_index_many(spectra)
    if objective == "rf":
        return colour_fidelity_index_many(spectra)
    if objective == "flux":
        return -spectra.sum(axis=1) * CANONICAL_GRID.step_nm
    raise SimError(f"objective {objective!r}: allowed are {', '.join(OBJECTIVES)}")


def xy_text(E_lx: float, x: float, y: float) -> str:
    return f"E={E_lx:.4g},x={x:.4f},y={y:.4f}"


def _hull_nearest(points, xy) -> np.ndarray:
    """The point of the convex hull of ``points`` (K, 2) nearest to ``xy`` (outside it)."""
    best, distance = None, np.inf
    for i in range(len(points)):
        for j in range(len(points)):
            a, b = points[i], points[j]
            ab = b - a
            s = 0.0 if i == j else float(np.clip((xy - a) @ ab / (ab @ ab), 0, 1))
            p = a + s * ab
            if np.linalg.norm(p - xy) < distance:
                best, distance = p, float(np.linalg.norm(p - xy))
    return best


def reachable_range(segment: _Segment, x: float, y: float) -> tuple[float, float] | None:
    """(E_min, E_max) in lx the model reaches at chromaticity x, y; None outside its gamut."""
    unit = target_XYZ(1.0, x, y)
    top = float(segment.A[1].sum() + segment.tables.dark_XYZ[1]) * 1.01
    E = np.linspace(0.0, top, 257)[1:]
    ok = np.array([(lambda r: r[0] <= r[1])(segment.interval(e * unit)) for e in E])
    if not ok.any():
        return None
    first, last = np.flatnonzero(ok)[[0, -1]]

    def edge(inside: float, outside: float) -> float:
        for _ in range(40):
            middle = (inside + outside) / 2
            low, high, _ = segment.interval(middle * unit)
            inside, outside = (middle, outside) if low <= high else (inside, middle)
        return inside

    low_edge = edge(E[first], E[first - 1]) if first > 0 else 0.0
    return low_edge, edge(E[last], E[last + 1] if last + 1 < E.size else top * 2)


def check_reachable(tables: LevelTables, E_lx: float, x: float, y: float) -> None:
    """Refuse (:class:`UnreachableTarget`) a target outside the luminaire's gamut or above
    (or below) its illuminance at that chromaticity, naming the nearest reachable one."""
    segment = _Segment(tables)
    low, high, _ = segment.interval(target_XYZ(E_lx, x, y))
    if low <= high:
        return
    asked = xy_text(E_lx, x, y)
    span = reachable_range(segment, x, y)
    if span is None:
        full = segment.A.T
        points = full[:, :2] / full.sum(axis=1, keepdims=True)
        centre = points.mean(axis=0)
        edge = _hull_nearest(points, np.array([x, y]))
        # a little inside: on the edge itself only one mix of whole levels is left
        near = edge + 0.005 * (centre - edge) / np.linalg.norm(centre - edge)
        span = reachable_range(segment, *near) or (0.0, 0.0)
        E = float(np.clip(E_lx, span[0] * 1.03, span[1] * 0.97))
        nearest = (E, float(near[0]), float(near[1]))
        raise UnreachableTarget(
            f"target {asked}: the chromaticity is outside the luminaire's gamut; the nearest "
            f"reachable target is {xy_text(*nearest)}", nearest)
    # inside by 3 %: at the edge the metamers shrink to one, finer than a level step
    E = span[1] * 0.97 if E_lx > span[1] else span[0] * 1.03
    nearest = (float(E), x, y)
    side = "above the most" if E_lx > span[1] else "below the least"
    raise UnreachableTarget(
        f"target {asked}: {E_lx:g} lx is {side} the luminaire gives at that chromaticity "
        f"({span[0]:.4g}..{span[1]:.4g} lx); the nearest reachable target is "
        f"{xy_text(*nearest)}", nearest)


def model_step(tables: LevelTables, spectra: Callable, E_lx: float, x: float, y: float,
               objective: str = "ra", tolerances: Tolerances = Tolerances(),
               candidates: tuple[int, int] = (9, 5)) -> ModelStep:
    """Whole levels whose predicted XYZ meets the target, the best metamer by ``objective``.

    Parameters
    ----------
    tables : the luminaire's XYZ where the meter stands.
    spectra : ``spectra(levels (N, C)) -> (N, W)`` the patterns' emitted spectra on the
        canonical grid, scored by the objective.
    E_lx, x, y : the target: illuminance (lx) and CIE 1931 chromaticity.
    objective : a key of :data:`OBJECTIVES`.
    tolerances : candidates whose rounded levels predict a colour outside half of them
        (or of the defaults, when looser) are dropped (the loop corrects the model's
        error; the rounding's is its own).
    candidates : metamers scored in the first pass along the whole segment, and in the
        second around the first pass's best.
    """
    if objective not in OBJECTIVES:
        raise SimError(f"objective {objective!r}: allowed are {', '.join(OBJECTIVES)}")
    check_reachable(tables, E_lx, x, y)
    target = target_XYZ(E_lx, x, y)
    segment = _Segment(tables)
    low, high, _ = segment.interval(target)
    # the model is off by about ΔE 1 anyway: tighter tolerances than the defaults are the
    # loop's to meet, not the rounding's
    default = Tolerances()
    half = Tolerances(max(tolerances.delta_e, default.delta_e) / 2,
                      max(tolerances.illuminance, default.illuminance) / 2, tolerances.white)
    kept_levels, kept_scores, kept_t = [], [], []
    closest = (np.inf, None)
    ts = np.linspace(low, high, candidates[0])
    for round_ in range(2):
        levels, fit = whole_levels(tables, segment.solve(target, ts), target, half)
        if fit.min() < closest[0]:
            closest = (float(fit.min()), levels[np.argmin(fit)])
        good = fit <= 1.0
        if good.any():
            kept_levels.append(levels[good])
            kept_scores.append(_scores(objective, spectra(levels[good])))
            kept_t.append(ts[good])
        if not kept_levels:
            break
        all_t, all_scores = np.concatenate(kept_t), np.concatenate(kept_scores)
        best_t = all_t[np.argmax(all_scores)]
        step = (high - low) / max(candidates[0] - 1, 1)
        if round_ == 0:
            ts = np.linspace(max(low, best_t - step), min(high, best_t + step),
                             candidates[1] + 2)[1:-1]
    if not kept_levels:
        XYZ = tables.XYZ(closest[1])[0]
        nearest = (float(XYZ[1]), *(float(v) for v in XYZ[:2] / XYZ.sum()))
        raise UnreachableTarget(
            f"target {xy_text(E_lx, x, y)}: no whole levels of the luminaire predict it "
            f"within half the tolerances (a level step is coarser than that here); the "
            f"nearest reachable target is {xy_text(*nearest)}", nearest)
    levels, scores = np.concatenate(kept_levels), np.concatenate(kept_scores)
    best = int(np.argmax(scores))
    score = float(-scores[best] if objective == "flux" else scores[best])
    chosen = tuple(int(v) for v in levels[best])
    return ModelStep(chosen, tables.XYZ(levels[best])[0], objective, score, len(scores))


class Broyden:
    """The loop's level corrections (see the module docstring)."""

    def __init__(self, tables: LevelTables, levels):
        self.tables = tables
        self.J = tables.jacobian(levels)

    def update(self, step_levels, step_XYZ) -> None:
        """Broyden's rank-one update from a step ``dL`` (C,) and its measured ``dXYZ`` (3,);
        none from a step of less than :data:`JACOBIAN_SPAN` levels in every channel."""
        dL = np.asarray(step_levels, dtype=np.float64)
        dM = np.asarray(step_XYZ, dtype=np.float64)
        norm2 = float(dL @ dL)
        # a step of a few levels changes the reading by about the meter's noise: learning
        # from it would replace a good Jacobian by noise
        if np.abs(dL).max() >= JACOBIAN_SPAN:
            self.J = self.J + np.outer(dM - self.J @ dL, dL) / norm2

    def correct(self, levels, measured_XYZ, target, tolerances: Tolerances) -> tuple[int, ...]:
        """Whole levels that the current Jacobian says meet ``target`` from ``levels``, where
        ``measured_XYZ`` was read: the minimum-norm Newton step, a channel that would
        leave 0..highest held at its bound."""
        levels = np.asarray(levels, dtype=np.float64)
        top = self.tables.highest_level.astype(np.float64)
        error = np.asarray(target) - np.asarray(measured_XYZ)
        free = np.ones(levels.size, bool)
        new = levels.copy()
        for _ in range(levels.size):
            step = np.zeros(levels.size)
            step[free] = np.linalg.lstsq(self.J[:, free], error - self.J[:, ~free] @
                                         (new[~free] - levels[~free]), rcond=None)[0]
            new = np.where(free, levels + step, new)
            out = free & ((new < 0) | (new > top))
            if not out.any():
                break
            new = np.where(out, np.clip(new, 0, top), new)
            free &= ~out
        new = np.clip(new, 0, top)
        combos = self._combos(new)
        predicted = np.asarray(measured_XYZ) + (combos - levels) @ self.J.T  # (2^C, 3)
        best = int(np.argmin(tolerances.fit(predicted, target)))
        return tuple(int(v) for v in combos[best])

    def _combos(self, levels) -> np.ndarray:
        C = levels.size
        bits = (np.arange(2 ** C)[:, None] >> np.arange(C)) & 1
        return np.minimum(np.floor(levels).astype(np.int64) + bits, self.tables.highest_level)
