"""Many luminaires, many sensors: the levels that meet every sensor's target at least power.

**The model.** Columns ``j = 1..J`` are (luminaire, channel) pairs, each at a level
fraction ``f_j`` (level / max_level) in ``[0, 1]``. ``G (S, J, 3)`` is sensor ``s``'s XYZ
(lx) per unit fraction of column ``j`` and ``D (S, 3)`` the dark's XYZ there, so

    XYZ_s(f) = D_s + sum_j G[s, j] f_j                                         (1)

(light adds; a channel's XYZ is nearly linear in its level fraction, the rest is the
drift the loop corrects, :func:`correct`).

**The targets are linear rows in f.** Illuminance ``E`` at sensor ``s`` is the row
``Y_s(f) = E`` (or ``Y_s(f) >= E`` for a floor). A chromaticity ``x = X / (X + Y + Z)``
is, multiplied out, ``X - x (X + Y + Z) = 0``, and likewise ``Y - y (X + Y + Z) = 0``:
with (1) both are linear in ``f``. With an equality ``E`` the three rows fix
``XYZ_s = target_XYZ(E, x, y)``; with a floor the two chromaticity rows stay
equalities (the colour is kept while the illuminance may rise).

Every row is scaled so that one unit is 1 % of the target's ``E`` (the illuminance row:
``(Y - E) / (0.01 E)``) or 0.001 in x or y (a chromaticity row ``X - x (X + Y + Z) =
(X + Y + Z)(x_achieved - x)`` is divided by ``0.001 (X + Y + Z)_target = 0.001 E / y``):
the LP's feasibility tolerance and the infeasible case's least squares then weigh 1 % of
E and 0.001 in x or y alike (:data:`E_UNIT`, :data:`XY_UNIT`).

**Power.** Column ``j`` draws ``watts_j p_j(f_j)``, ``p_j`` linear (``p(f) = f``) or a
monotone non-decreasing piecewise-linear curve through ``(a_k, b_k)``, ``a`` from 0 to 1,
``b`` ending at 1 (:class:`PowerModel`). The segment form ``f_j = sum_k s_jk``,
``0 <= s_jk <= a_{k+1} - a_k``, ``p_j = b_0 + sum_k slope_jk s_jk`` is exact for a convex
curve (non-decreasing slopes): minimising, the cheaper early segments fill first, so the
least power stays a linear programme (separable convex programming: Dantzig 1963). A
non-convex curve needs the order enforced: binaries ``z_jk`` with ``s_jk >= w_k z_jk``
and ``s_j,k+1 <= w_k+1 z_jk`` (the incremental model; Markowitz & Manne 1957, Vielma,
Ahmed & Nemhauser 2010), a mixed-integer LP. Both are solved by HiGHS (Huangfu & Hall
2018) through ``scipy.optimize.linprog(method="highs")`` or ``scipy.optimize.milp``;
:attr:`ControlSolution.method` says which.

**Infeasible targets** (:class:`Infeasibility`): the nearest feasible set is the weighted
least squares of the targets' errors within the bounds, 1 % of E and 0.001 in x or y
weighing alike (:func:`nearest_fractions`): ``scipy.optimize.lsq_linear`` (BVLS: Stark &
Parker 1995) on the scaled rows above (a floor's row through a slack ``t >= 0``, so only
a shortfall counts), then bounded Gauss-Newton steps, each an ``lsq_linear`` of the errors
linearised where the last one ended (a chromaticity row weighs ``x - x_t`` by the
achieved ``X + Y + Z`` and would pull an unreachable colour towards less light; the
errors themselves do not), and among the fractions that give what it achieves, the least
power. The sensors whose achieved E, x, y there miss the tolerances are named, and the
conflicts as minimal infeasible groups of sensors (the deletion filter of Chinneck &
Dravnieks 1991: drop a sensor, keep it dropped while the rest stays infeasible; then the
next group among the sensors left): one sensor alone (more than its luminaires give),
a pair (two sensors under the same luminaires asking for different colours), or more.

**Whole levels** (:func:`round_levels`, :func:`check_levels`, :func:`repair_levels`): the
fractions rounded to the nearest level, scored as ``rig tune`` scores a reading
(:meth:`sim.instruments.tuning.Tolerances.delta_E`, ΔE*ab at Y = 100 against the target colour,
and the relative illuminance error), and where rounding breaks a target the fractions
met, moved by one level at a time on the columns that move the broken rows most.

**The loop's correction** (:func:`correct`): the measured XYZ against the model's
prediction at the levels set, taken in as a bias per sensor (``D' = measured - G f``: the
model passes through the reading; ``D'`` is no longer the dark alone), then the
least-power programme again. ``G`` is kept: the programme's vertex (which columns sit at
0 or 1) then mostly stays put after the first correction (86 of 90 later corrections on
30 offices of the tests' model), and each correction shrinks the miss by about the
model's relative error in slope (a model 5 % low against a response of level^1.1: to
0.12 of it, median; 0.35 at worst). A Broyden (1965) rank-one update of ``G`` from the
last two steps was tried and is not used: a changed ``G`` changes the columns' relative
worth, the programme moves to another vertex where the update is wrong. On those 30
offices, to ΔE*ab 0.1 and 0.2 %, the bias alone took 2 corrections (3 once); with
Broyden's update 14 of 30 took 3 or 4; at level^1.3, a median of 3 (at most 5) against
4 (at most 8). Updating only between steps on the same vertex did no better.

References
----------
Broyden, C. G. (1965). A class of methods for solving nonlinear simultaneous equations.
Mathematics of Computation, 19(92), 577-593 (tried for the correction, see above).
Chinneck, J. W., & Dravnieks, E. W. (1991). Locating minimal infeasible constraint sets in
linear programs. ORSA Journal on Computing, 3(2), 157-168.
Dantzig, G. B. (1963). Linear Programming and Extensions. Princeton University Press.
Huangfu, Q., & Hall, J. A. J. (2018). Parallelizing the dual revised simplex method.
Mathematical Programming Computation, 10(1), 119-142.
Markowitz, H. M., & Manne, A. S. (1957). On the solution of discrete programming problems.
Econometrica, 25(1), 84-110.
Ohno, Y. (2014). Practical use and calculation of CCT and Duv. LEUKOS, 10(1), 47-55.
Stark, P. B., & Parker, R. L. (1995). Bounded-variable least-squares: an algorithm and
applications. Computational Statistics, 10, 129-141.
Vielma, J. P., Ahmed, S., & Nemhauser, G. (2010). Mixed-integer models for nonseparable
piecewise-linear optimization. Operations Research, 58(2), 303-315.
"""

from __future__ import annotations

import itertools
import math
import os
import sys
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, linprog, lsq_linear, milp

from sim.colour.quality import CCT_Duv_to_xy
from sim.errors import SimError
from sim.instruments.tuning import Tolerances, target_XYZ

E_UNIT = 0.01
"""One unit of an illuminance row: 1 % of the target's E."""
XY_UNIT = 0.001
"""One unit of a chromaticity row: 0.001 in x or y."""
_LP_OPTIONS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
_MILP_GAP = 1e-4
"""The MILP's relative optimality gap: exact to the last digits that matter."""
DEFAULT_TOLERANCES = Tolerances()
"""``rig tune``'s: ΔE*ab 0.5 (Y = 100, D65) and 1 % in E."""


class ControlInputError(SimError, ValueError):
    """Input to the least-power control that has no meaning: shapes, bounds, a target."""


class PowerCurveError(ControlInputError):
    """A power curve that cannot be used; ``column`` names its column."""

    def __init__(self, column: str, detail: str):
        super().__init__(f"power curve of column {column}: {detail}")
        self.column = column


class ControlSolveError(SimError, RuntimeError):
    """HiGHS ended without an optimum or a proof of infeasibility (a limit, numerics)."""


# ---------------------------------------------------------------------------- targets


@dataclass(frozen=True)
class SensorTarget:
    """What one sensor asks for: illuminance ``E_lx`` (Y, lx), an equality (the tolerance
    is the check's, the LP solves the equality) or with ``floor`` a least value
    (``Y >= E``); optionally a CIE 1931 chromaticity ``xy`` (kept as equalities, also
    with a floor)."""

    sensor: str
    E_lx: float
    floor: bool = False
    xy: tuple[float, float] | None = None

    def __post_init__(self):
        if not isinstance(self.sensor, str) or not self.sensor:
            raise ControlInputError(f"target sensor {self.sensor!r}: expected a name")
        if not (math.isfinite(self.E_lx) and self.E_lx > 0):
            raise ControlInputError(f"target {self.sensor}: E={self.E_lx!r}: expected an "
                                    "illuminance > 0 (lx)")
        if self.xy is not None:
            x, y = (float(v) for v in self.xy)
            if not (0 < x < 1 and 0 < y < 1 and x + y < 1):
                raise ControlInputError(f"target {self.sensor}: x={x:g}, y={y:g} is no "
                                        "chromaticity; expected 0 < x, 0 < y, x + y < 1")
            object.__setattr__(self, "xy", (x, y))
        object.__setattr__(self, "E_lx", float(self.E_lx))

    @classmethod
    def from_cct(cls, sensor: str, E_lx: float, cct: float, duv: float = 0.0,
                 floor: bool = False) -> SensorTarget:
        """The target at the chromaticity of a CCT (K) and Duv, by Ohno (2014)
        (:func:`sim.colour.quality.CCT_Duv_to_xy`, colour-science's
        ``CCT_to_uv_Ohno2013``): cct 1000..25000 K, |duv| <= 0.05, as ``rig tune``."""
        if not (1000 <= cct <= 25000 and abs(duv) <= 0.05):
            raise ControlInputError(f"target {sensor}: cct={cct:g}, duv={duv:g}: expected cct "
                                    "1000..25000 K and duv -0.05..0.05")
        x, y = (float(v) for v in CCT_Duv_to_xy(cct, duv))
        return cls(sensor, E_lx, floor, (x, y))

    @property
    def XYZ(self) -> np.ndarray | None:
        """(3,) the target's XYZ (lx) where it has a colour, else None."""
        return None if self.xy is None else target_XYZ(self.E_lx, *self.xy)

    def text(self) -> str:
        """``E 800 lx, x,y 0.3100,0.3300`` (``E >= 800 lx`` for a floor)."""
        E = f"E {'>= ' if self.floor else ''}{self.E_lx:.4g} lx"
        return E if self.xy is None else f"{E}, x,y {self.xy[0]:.4f},{self.xy[1]:.4f}"


# ------------------------------------------------------------------------------ power


@dataclass(frozen=True, eq=False)  # numpy fields: no elementwise ==
class PowerModel:
    """Electrical power of the J columns: ``watts`` (J,) at full level, each linear in the
    level fraction or, where ``curves[j]`` is ``(level_fractions, power_fractions)``, the
    piecewise-linear curve through those points (level fractions strictly increasing from
    0 to 1; power fractions non-decreasing in 0..1, ending at 1). ``columns`` names the
    columns in messages (e.g. ``"L3.R"``; default ``#j``)."""

    watts: np.ndarray
    curves: tuple[tuple[np.ndarray, np.ndarray] | None, ...] = ()
    columns: tuple[str, ...] = ()

    def __post_init__(self):
        watts = np.atleast_1d(np.asarray(self.watts, dtype=np.float64))
        if watts.ndim != 1 or not np.all(np.isfinite(watts)) or np.any(watts < 0):
            raise ControlInputError(f"power watts {self.watts!r}: expected (J,) finite "
                                    "watts >= 0")
        J = watts.size
        columns = tuple(self.columns) or tuple(f"#{j}" for j in range(J))
        if len(columns) != J:
            raise ControlInputError(f"power columns: {len(columns)} names for {J} columns")
        curves = tuple(self.curves) or (None,) * J
        if len(curves) != J:
            raise ControlInputError(f"power curves: {len(curves)} curves for {J} columns")
        object.__setattr__(self, "watts", watts)
        object.__setattr__(self, "columns", columns)
        object.__setattr__(self, "curves", tuple(
            None if c is None else _checked_curve(columns[j], c) for j, c in enumerate(curves)))

    @classmethod
    def from_levels(cls, watts, tables: Sequence[tuple | None], max_level,
                    columns: Sequence[str] = ()) -> PowerModel:
        """From curves in dimmer levels (the rig TOML's ``power_curve = {level = [...],
        fraction = [...]}``): each level divided by its column's ``max_level``."""
        top = np.broadcast_to(np.asarray(max_level, dtype=np.float64), (len(tables),))
        return cls(watts, tuple(None if t is None else
                                (np.asarray(t[0], dtype=np.float64) / top[j], t[1])
                                for j, t in enumerate(tables)), tuple(columns))

    @property
    def size(self) -> int:
        return self.watts.size

    @property
    def convex(self) -> np.ndarray:
        """(J,) whether each column's power is convex in its level (linear is)."""
        return np.array([c is None or _is_convex(*c) for c in self.curves])

    @property
    def method(self) -> str:
        """``"lp"`` where every column is convex, else ``"milp"``."""
        return "lp" if self.convex.all() else "milp"

    def power_w(self, fractions) -> float | np.ndarray:
        """Electrical watts of (..., J) level fractions (a float for one setting)."""
        f = np.asarray(fractions, dtype=np.float64)
        parts = np.stack([f[..., j] if c is None else np.interp(f[..., j], *c)
                          for j, c in enumerate(self.curves)], axis=-1)
        total = (parts * self.watts).sum(axis=-1)
        return float(total) if np.ndim(total) == 0 else total


def _checked_curve(column: str, curve) -> tuple[np.ndarray, np.ndarray]:
    try:
        a, b = (np.asarray(v, dtype=np.float64) for v in curve)
    except (TypeError, ValueError):
        raise PowerCurveError(column, "expected (level fractions, power fractions)") from None
    if a.ndim != 1 or a.shape != b.shape or a.size < 2:
        raise PowerCurveError(column, f"expected two equal lists of >= 2 points, got "
                                      f"{a.size} and {b.size}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise PowerCurveError(column, "every point must be a finite number")
    if a[0] != 0 or a[-1] != 1 or np.any(np.diff(a) <= 0):
        raise PowerCurveError(column, "level fractions must rise strictly from 0 to 1")
    bad = np.flatnonzero(np.diff(b) < 0)
    if bad.size:
        k = int(bad[0])
        raise PowerCurveError(column, f"not monotone: power fraction {b[k]:g} at level "
                                      f"fraction {a[k]:g} falls to {b[k + 1]:g} at "
                                      f"{a[k + 1]:g}; expected non-decreasing")
    if b[0] < 0 or b[-1] != 1:
        raise PowerCurveError(column, f"power fractions must lie in 0..1 and end at 1 (the "
                                      f"watts at full), got {b[0]:g}..{b[-1]:g}")
    return a, b


def lower_hull(a, b) -> tuple[np.ndarray, np.ndarray]:
    """The lower convex envelope of the piecewise-linear curve through (a, b), a rising:
    its vertices (Andrew's monotone chain, lower half). Below the curve everywhere, equal
    to it at its own vertices, so a programme on it is a relaxation of the curve's."""
    kept: list[int] = []
    for i in range(len(a)):
        while len(kept) >= 2:
            p, q = kept[-2], kept[-1]
            if (b[q] - b[p]) * (a[i] - a[p]) >= (b[i] - b[p]) * (a[q] - a[p]):
                kept.pop()  # q lies on or above the chord from p to i
            else:
                break
        kept.append(i)
    return np.asarray(a)[kept], np.asarray(b)[kept]


def _is_convex(a, b) -> bool:
    slopes = np.diff(b) / np.diff(a)
    return bool(np.all(np.diff(slopes) >= -1e-12 * max(slopes.max(), 1.0)))


# ----------------------------------------------------------------------------- rows


@dataclass(frozen=True)
class _Rows:
    """The targets as scaled rows ``A f (=, >=) b``: ``sensor`` and ``kind`` ("E", "x",
    "y") of each, ``floor`` where the row is ``>=``."""

    A: np.ndarray
    b: np.ndarray
    sensor: np.ndarray
    kind: np.ndarray
    floor: np.ndarray

    def of(self, sensors) -> np.ndarray:
        return np.isin(self.sensor, np.asarray(list(sensors), dtype=np.int64))


def _rows(G, D, targets: Sequence[SensorTarget | None]) -> _Rows:
    A, b, sensor, kind, floor = [], [], [], [], []
    for s, t in enumerate(targets):
        if t is None:
            continue
        scale = 1.0 / (E_UNIT * t.E_lx)
        A.append(G[s, :, 1] * scale)
        b.append((t.E_lx - D[s, 1]) * scale)
        sensor.append(s), kind.append("E"), floor.append(t.floor)
        if t.xy is not None:
            total_G, total_D = G[s].sum(axis=-1), D[s].sum()
            scale = t.xy[1] / (XY_UNIT * t.E_lx)
            for c, name in ((0, "x"), (1, "y")):
                v = t.xy[c]
                A.append((G[s, :, c] - v * total_G) * scale)
                b.append(-(D[s, c] - v * total_D) * scale)
                sensor.append(s), kind.append(name), floor.append(False)
    J = G.shape[1]
    return _Rows(np.array(A).reshape(-1, J), np.array(b, dtype=np.float64),
                 np.array(sensor, dtype=np.int64), np.array(kind, dtype="<U1"),
                 np.array(floor, dtype=bool))


def _checked(G, D, targets, bounds, J_power: int | None = None):
    G = np.asarray(G, dtype=np.float64)
    D = np.asarray(D, dtype=np.float64)
    if G.ndim != 3 or G.shape[2] != 3:
        raise ControlInputError(f"gains G: shape {G.shape}: expected (S, J, 3)")
    S, J, _ = G.shape
    if D.shape != (S, 3):
        raise ControlInputError(f"dark D: shape {D.shape}: expected ({S}, 3)")
    if not (np.all(np.isfinite(G)) and np.all(np.isfinite(D))):
        raise ControlInputError("gains G and dark D must be finite")
    targets = tuple(targets)
    if len(targets) != S:
        raise ControlInputError(f"targets: {len(targets)} entries for {S} sensors (one per "
                                "sensor, None for none)")
    names = [t.sensor for t in targets if t is not None]
    if len(set(names)) != len(names):
        raise ControlInputError(f"targets: a sensor named twice in {names}")
    if J_power is not None and J_power != J:
        raise ControlInputError(f"power: {J_power} columns for gains of {J} columns")
    lo, hi = (np.broadcast_to(np.asarray(v, dtype=np.float64), (J,)).copy() for v in bounds)
    if not (np.all(0 <= lo) and np.all(lo <= hi) and np.all(hi <= 1)):
        raise ControlInputError(f"bounds {bounds!r}: expected 0 <= low <= high <= 1 per "
                                "column")
    return G, D, targets, lo, hi


def sensor_names(targets: Sequence[SensorTarget | None]) -> tuple[str, ...]:
    """The sensors' names: each target's, ``#s`` where a sensor has none."""
    return tuple(f"#{s}" if t is None else t.sensor for s, t in enumerate(targets))


def predict_XYZ(G, D, fractions) -> np.ndarray:
    """(..., S, 3) XYZ (lx) of (..., J) fractions by (1)."""
    return np.asarray(D) + np.einsum("sjc,...j->...sc", np.asarray(G), np.asarray(fractions))


def E_xy(XYZ) -> np.ndarray:
    """(..., 3) E (lx), x, y of (..., 3) XYZ."""
    XYZ = np.asarray(XYZ, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        xy = XYZ[..., :2] / XYZ.sum(axis=-1, keepdims=True)
    return np.concatenate([XYZ[..., 1:2], xy], axis=-1)


# ------------------------------------------------------------------------ solutions


@dataclass(frozen=True, eq=False)  # numpy fields: no elementwise ==
class Infeasibility:
    """Why no fractions meet the targets, and the nearest set that exists.

    ``fractions`` (J,) the nearest feasible set (:func:`nearest_fractions`, then the
    least power giving the same); ``XYZ`` (S, 3) and ``achieved`` (S, 3: E, x, y) there;
    ``residual`` (S, 3) the targets' errors there (:func:`target_errors`: E in % of E, x
    and y in units of 0.001; NaN where a target has none); ``beyond_tolerance`` the
    sensors whose achieved E or colour misses the tolerances there; ``conflicts`` minimal
    groups of sensors whose targets cannot hold together; ``within_tolerances`` True when
    the equalities cannot hold but the nearest set meets every target within the
    tolerances."""

    sensors: tuple[str, ...]
    targets: tuple[SensorTarget | None, ...]
    fractions: np.ndarray
    XYZ: np.ndarray
    achieved: np.ndarray
    residual: np.ndarray
    beyond_tolerance: tuple[str, ...]
    conflicts: tuple[tuple[str, ...], ...]
    within_tolerances: bool

    def text(self) -> str:
        """One line: ``targets infeasible: desk-2 (E 800 lx, x,y 0.3100,0.3300) conflicts
        with desk-3 (...); nearest feasible: desk-2 612 lx 0.3120,0.3290, desk-3 ...``
        (each sensor's target at its first mention)."""
        index = {n: s for s, n in enumerate(self.sensors)}
        told = set()

        def asked(name):  # the target at a sensor's first mention
            if name in told:
                return name
            told.add(name)
            return f"{name} ({self.targets[index[name]].text()})"

        parts = []
        for group in self.conflicts:
            if len(group) == 1:
                parts.append(f"{asked(group[0])} is beyond what its luminaires give")
            elif len(group) == 2:
                parts.append(f"{asked(group[0])} conflicts with {asked(group[1])}")
            else:
                parts.append(", ".join(asked(n) for n in group[:-1])
                             + f" and {asked(group[-1])} conflict together")
        named = {n for g in self.conflicts for n in g} | set(self.beyond_tolerance)
        shown = [n for n in self.sensors if n in named] or [
            n for n, t in zip(self.sensors, self.targets, strict=True) if t is not None]
        near = []
        for name in shown:
            s = index[name]
            E, x, y = self.achieved[s]
            near.append(f"{name} {E:.4g} lx" if self.targets[s].xy is None
                        else f"{name} {E:.4g} lx {x:.4f},{y:.4f}")
        head = ("targets infeasible as equalities, within the tolerances at the nearest set"
                if self.within_tolerances else "targets infeasible")
        body = "; ".join(parts) if parts else "the targets together"
        return f"{head}: {body}; nearest feasible: {', '.join(near)}"


@dataclass(frozen=True, eq=False)  # numpy fields: no elementwise ==
class ControlSolution:
    """The least-power fractions ``fractions`` (J,) and their ``power_w``; ``method``
    ``"lp"`` or ``"milp"``; ``status`` HiGHS's message; ``XYZ`` (S, 3) predicted by (1).
    Where the targets are infeasible ``feasible`` is False, ``infeasibility`` says why,
    and ``fractions`` are its nearest feasible set. ``w_per_lx`` (S,): the marginal
    watts of one more lx at each sensor's E (the LP's dual; NaN for a MILP, a sensor
    without a target, a floor that is not binding gives 0)."""

    fractions: np.ndarray
    power_w: float
    method: str
    status: str
    feasible: bool
    XYZ: np.ndarray
    w_per_lx: np.ndarray
    infeasibility: Infeasibility | None = None

    def text(self) -> str:
        if self.infeasibility is not None:
            return self.infeasibility.text()
        return f"least power {self.power_w:.4g} W ({self.method}): {self.status}"


# ---------------------------------------------------------------------- the programme


@dataclass
class _Programme:
    """The variables ``[f (J), s (segments of curved columns), z (binaries)]``, their
    bounds, costs, and the curves' linking rows."""

    J: int
    cost: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    integrality: np.ndarray
    link_A: np.ndarray
    link_low: np.ndarray
    link_high: np.ndarray
    method: str


def _programme(power: PowerModel, lo, hi) -> _Programme:
    J = power.size
    cost, lower, upper, integral = [np.zeros(J)], [lo], [hi], [np.zeros(J)]
    links: list[tuple[dict[int, float], float, float]] = []  # {variable: coefficient}
    n = J
    base_cost = np.where([c is None for c in power.curves], power.watts, 0.0)
    cost[0] = base_cost
    convex = power.convex
    for j, curve in enumerate(power.curves):
        if curve is None:
            continue
        a, b = curve
        widths, slopes = np.diff(a), np.diff(b) / np.diff(a)
        K = widths.size
        first = n
        cost.append(power.watts[j] * slopes), lower.append(np.zeros(K)), upper.append(widths)
        integral.append(np.zeros(K))
        n += K
        links.append(({j: 1.0, **{first + k: -1.0 for k in range(K)}}, 0.0, 0.0))
        if convex[j]:
            continue
        z0 = n
        cost.append(np.zeros(K - 1)), lower.append(np.zeros(K - 1)), upper.append(np.ones(K - 1))
        integral.append(np.ones(K - 1))
        n += K - 1
        for k in range(K - 1):
            # z_k = 1: segment k full; z_k = 0: segment k+1 empty
            links.append(({first + k: 1.0, z0 + k: -widths[k]}, 0.0, np.inf))
            links.append(({first + k + 1: 1.0, z0 + k: -widths[k + 1]}, -np.inf, 0.0))
    A = np.zeros((len(links), n))
    for r, (coefficients, _, _) in enumerate(links):
        for v, c in coefficients.items():
            A[r, v] = c
    return _Programme(J, np.concatenate(cost), np.concatenate(lower), np.concatenate(upper),
                      np.concatenate(integral), A,
                      np.array([low for _, low, _ in links], dtype=np.float64),
                      np.array([high for _, _, high in links], dtype=np.float64),
                      power.method)


@contextmanager
def _quiet_stdout():
    """The process's standard output closed to the solver for the block: HiGHS's MIP solver
    can write a debug line straight to file descriptor 1 (``HighsMipSolverData::...``), which
    would corrupt a command's ``--json``; Python's own writes are flushed first."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _solve(programme: _Programme, rows: _Rows):
    """(status, message, fractions or None, duals per row or None)."""
    b, c = rows.b, programme.cost
    A = np.zeros((rows.A.shape[0], c.size))
    A[:, :programme.J] = rows.A
    eq, ge = ~rows.floor, rows.floor
    if programme.method == "lp":
        A_eq = np.vstack([A[eq], programme.link_A]) if programme.link_A.size else A[eq]
        b_eq = np.concatenate([b[eq], programme.link_low])
        result = linprog(c, A_ub=-A[ge] if ge.any() else None, b_ub=-b[ge] if ge.any() else None,
                         A_eq=A_eq if A_eq.size else None, b_eq=b_eq if A_eq.size else None,
                         bounds=np.column_stack([programme.lower, programme.upper]),
                         method="highs", options=_LP_OPTIONS)
        duals = None
        if result.status == 0:
            duals = np.zeros(rows.A.shape[0])
            duals[eq] = result.eqlin.marginals[:int(eq.sum())]
            if ge.any():
                duals[ge] = -result.ineqlin.marginals
        x = result.x[:programme.J] if result.status == 0 else None
        return result.status, result.message, x, duals
    constraints = [LinearConstraint(A, b, np.where(rows.floor, np.inf, b))]
    if programme.link_A.size:
        constraints.append(LinearConstraint(programme.link_A, programme.link_low,
                                            programme.link_high))
    with _quiet_stdout():
        result = milp(c, integrality=programme.integrality,
                      bounds=Bounds(programme.lower, programme.upper), constraints=constraints,
                      options={"mip_rel_gap": _MILP_GAP})
    x = result.x[:programme.J] if result.status == 0 else None
    return result.status, result.message, x, None


def least_power(G, D, targets: Sequence[SensorTarget | None], power: PowerModel,
                bounds=(0.0, 1.0), tolerances: Tolerances = DEFAULT_TOLERANCES) -> ControlSolution:
    """The level fractions that meet every target at least electrical power.

    Parameters
    ----------
    G : (S, J, 3) sensor XYZ (lx) per unit level fraction of each column.
    D : (S, 3) the dark's XYZ at each sensor.
    targets : one per sensor, None for a sensor without one.
    power : the columns' power (linear or curves: LP, or MILP where a curve is not convex).
    bounds : (low, high), each a number or (J,) per column, within 0..1 (a column held at
        a level: low = high).
    tolerances : only for an infeasible case: which sensors the nearest set misses.

    Returns
    -------
    ControlSolution; where infeasible, ``feasible`` False and its :class:`Infeasibility`
    (the programme states infeasibility exactly; tolerances never relax it).

    Derivation: the module docstring, rows (1) and the segment form of the power.
    """
    G, D, targets, lo, hi = _checked(G, D, targets, bounds, power.size)
    rows = _rows(G, D, targets)
    if power.method == "milp":
        exact = _on_the_hull(G, D, targets, power, rows, lo, hi)
        if exact is not None:
            return exact
    programme = _programme(power, lo, hi)
    status, message, f, duals = _solve(programme, rows)
    if status == 0:
        return ControlSolution(f, power.power_w(f), programme.method, message, True,
                               predict_XYZ(G, D, f), _w_per_lx(rows, duals, targets))
    if status != 2:
        raise ControlSolveError(f"least power ({programme.method}): HiGHS status {status}: "
                                f"{message}")
    diagnosis = _diagnose(G, D, targets, rows, programme, lo, hi, tolerances)
    f = diagnosis.fractions
    return ControlSolution(f, power.power_w(f), programme.method, message, False,
                           predict_XYZ(G, D, f), np.full(G.shape[0], np.nan), diagnosis)


def _on_the_hull(G, D, targets, power: PowerModel, rows: _Rows, lo, hi) -> ControlSolution | None:
    """The least power where it needs no integers: the LP on each non-convex curve's lower
    convex envelope (:func:`lower_hull`) is a relaxation; where its solution puts every such
    column at a point where the envelope is the curve (at a bound, say), that solution is the
    curve's optimum too, exactly, and the MILP is not needed (method ``hull-lp``). None
    where it is not (or the relaxation is infeasible: the MILP then says so)."""
    hulls = tuple(None if c is None else lower_hull(*c) for c in power.curves)
    relaxed = PowerModel(power.watts, hulls, power.columns)
    status, message, f, duals = _solve(_programme(relaxed, lo, hi), rows)
    if status != 0:
        return None
    for j, curve in enumerate(power.curves):
        if curve is not None and not power.convex[j] and \
                abs(np.interp(f[j], *curve) - np.interp(f[j], *hulls[j])) > 1e-9:
            return None
    return ControlSolution(f, power.power_w(f), "hull-lp", message, True, predict_XYZ(G, D, f),
                           _w_per_lx(rows, duals, targets))


def _w_per_lx(rows: _Rows, duals, targets) -> np.ndarray:
    out = np.full(len(targets), np.nan)
    if duals is None:
        return out
    for r in np.flatnonzero(rows.kind == "E"):
        s = rows.sensor[r]
        out[s] = duals[r] / (E_UNIT * targets[s].E_lx)
    return out


# ------------------------------------------------------------------------- diagnosis


def _feasible(programme: _Programme, rows: _Rows, keep) -> bool:
    sub = _Rows(rows.A[keep], rows.b[keep], rows.sensor[keep], rows.kind[keep], rows.floor[keep])
    bare = _Programme(programme.J, np.zeros(programme.J), programme.lower[:programme.J],
                      programme.upper[:programme.J], np.zeros(programme.J),
                      np.zeros((0, programme.J)), np.zeros(0), np.zeros(0), "lp")
    status, message, _, _ = _solve(bare, sub)
    if status not in (0, 2):
        raise ControlSolveError(f"feasibility: HiGHS status {status}: {message}")
    return status == 0


def _conflict_groups(programme: _Programme, rows: _Rows, suspects=()
                     ) -> tuple[tuple[int, ...], ...]:
    """Minimal infeasible groups of sensors: each sensor infeasible alone; each pair
    infeasible together among the ``suspects`` (the sensors the nearest set misses) and
    the members of the deletion filter's groups (Chinneck & Dravnieks 1991: drop a
    sensor, keep it dropped while the rest stays infeasible; then the next group among
    the sensors left); and the filter's groups of three or more (minimal: no pair of
    them conflicts)."""

    def feasible(group) -> bool:
        return _feasible(programme, rows, rows.of(group))

    sensors = list(dict.fromkeys(rows.sensor.tolist()))
    singles = [(s,) for s in sensors if not feasible([s])]
    remaining = [s for s in sensors if (s,) not in singles]
    found = []
    while remaining and not feasible(remaining):
        group = list(remaining)
        for s in list(remaining):
            trial = [t for t in group if t != s]
            if trial and not feasible(trial):
                group = trial
        found.append(tuple(group))
        remaining = [s for s in remaining if s not in group]
    pool = sorted(({int(s) for s in suspects} | {s for g in found for s in g})
                  - {g[0] for g in singles})
    pairs = [pair for pair in itertools.combinations(pool, 2) if not feasible(pair)]
    return tuple(singles + pairs + [g for g in found if len(g) > 2])


def _bounded_lsq(rows: _Rows, lo, hi) -> np.ndarray:
    """(J,) the least squares of the rows within the bounds (a floor's shortfall only,
    through a slack ``t >= 0``: residual ``A f - b - t``), by BVLS."""
    J, floors = rows.A.shape[1], np.flatnonzero(rows.floor)
    A = np.hstack([rows.A, -np.eye(rows.A.shape[0])[:, floors]])
    lower = np.concatenate([lo, np.zeros(floors.size)])
    upper = np.concatenate([hi, np.full(floors.size, np.inf)])
    fixed = lower == upper  # BVLS wants lower < upper: a held column moves the right side
    b = rows.b - A[:, fixed] @ lower[fixed]
    x = lower.copy()
    if (~fixed).any():
        x[~fixed] = lsq_linear(A[:, ~fixed], b, bounds=(lower[~fixed], upper[~fixed]),
                               method="bvls", tol=1e-12).x
    return np.clip(x[:J], lo, hi)


def target_errors(G, D, targets: Sequence[SensorTarget | None], fractions) -> np.ndarray:
    """(S, 3) each target's error at ``fractions`` in the scaled units: E in % of E (a
    floor: only a shortfall, else 0), x and y in units of 0.001; NaN where no target."""
    XYZ = predict_XYZ(G, D, fractions)
    E, x, y = np.moveaxis(E_xy(XYZ), -1, 0)
    out = np.full((len(targets), 3), np.nan)
    for s, t in enumerate(targets):
        if t is None:
            continue
        e = (E[s] - t.E_lx) / (E_UNIT * t.E_lx)
        out[s, 0] = min(e, 0.0) if t.floor else e
        if t.xy is not None:
            out[s, 1:] = (x[s] - t.xy[0]) / XY_UNIT, (y[s] - t.xy[1]) / XY_UNIT
    return out


def _linearised(G, D, targets, f) -> _Rows:
    """The rows of :func:`target_errors` linearised at ``f``: the illuminance rows as they
    are (linear), ``x = X / (X + Y + Z)`` by its gradient there."""
    rows = _rows(G, D, targets)
    A, b = rows.A.copy(), rows.b.copy()
    XYZ = predict_XYZ(G, D, f)
    for r in np.flatnonzero(rows.kind != "E"):
        s, c = rows.sensor[r], "xy".index(rows.kind[r])
        total, total_G = XYZ[s].sum(), G[s].sum(axis=-1)
        if not total > 0:  # no light there: no chromaticity to linearise, keep the row
            continue
        value = XYZ[s, c] / total
        gradient = (G[s, :, c] * total - XYZ[s, c] * total_G) / total ** 2
        A[r] = gradient / XY_UNIT
        b[r] = (targets[s].xy[c] - value + gradient @ f) / XY_UNIT
    return _Rows(A, b, rows.sensor, rows.kind, rows.floor)


def nearest_fractions(G, D, targets: Sequence[SensorTarget | None], lo, hi,
                      iterations: int = 20) -> np.ndarray:
    """(J,) the fractions within the bounds nearest to the targets: the least sum of
    squares of :func:`target_errors` (1 % of E and 0.001 in x or y weigh alike).

    Started from the bounded least squares of the linear rows (the module docstring;
    their chromaticity rows weigh x - x_t by the achieved X + Y + Z, which would pull an
    infeasible colour towards less light), then bounded Gauss-Newton steps on the errors
    themselves, each a BVLS of the rows linearised at the last point, halved until the
    sum of squares falls."""
    f = _bounded_lsq(_rows(G, D, targets), lo, hi)

    def cost(f):
        e = target_errors(G, D, targets, f)
        return float(np.nansum(e ** 2))

    now = cost(f)
    for _ in range(iterations):
        step = _bounded_lsq(_linearised(G, D, targets, f), lo, hi) - f
        for _ in range(30):
            trial = cost(f + step)
            if trial < now:
                break
            step = step / 2
        else:
            break
        converged = now - trial <= 1e-12 * max(now, 1.0)
        f, now = f + step, trial
        if converged:
            break
    return f


def _diagnose(G, D, targets, rows: _Rows, programme: _Programme, lo, hi,
              tolerances: Tolerances) -> Infeasibility:
    names = sensor_names(targets)
    f = nearest_fractions(G, D, targets, lo, hi)
    # the least power among the fractions that give what the nearest set gives
    achieved = E_xy(predict_XYZ(G, D, f))
    try:
        pinned = [None if t is None else SensorTarget(
            t.sensor, min(t.E_lx, achieved[s, 0]) if t.floor else achieved[s, 0], t.floor,
            None if t.xy is None else tuple(achieved[s, 1:])) for s, t in enumerate(targets)]
    except ControlInputError:  # no light at a sensor: nothing to pin
        pinned = None
    if pinned is not None:
        status, _, cheaper, _ = _solve(programme, _rows(G, D, pinned))
        if status == 0 and np.allclose(target_errors(G, D, targets, cheaper),
                                       target_errors(G, D, targets, f), atol=1e-6,
                                       equal_nan=True):
            f = cheaper
    XYZ = predict_XYZ(G, D, f)
    fit = score(XYZ, targets, tolerances)[2]
    missed = np.flatnonzero(fit > 1)
    beyond = tuple(names[s] for s in missed)
    groups = _conflict_groups(programme, rows, missed)
    return Infeasibility(names, tuple(targets), f, XYZ, E_xy(XYZ),
                         target_errors(G, D, targets, f), beyond,
                         tuple(tuple(names[s] for s in g) for g in groups), not beyond)


# ---------------------------------------------------------------------- whole levels


def score(XYZ, targets: Sequence[SensorTarget | None], tolerances: Tolerances = DEFAULT_TOLERANCES
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """((..., S) ΔE*ab, (..., S) E error, (..., S) fit) of (..., S, 3) XYZ against the
    targets, as ``rig tune`` scores a reading (:meth:`sim.instruments.tuning.Tolerances.delta_E`,
    :meth:`sim.instruments.tuning.Tolerances.fit`): ΔE*ab at Y = 100 against the
    tolerances' white (D65 by default), where a
    target has a colour (NaN elsewhere); the relative E error ``Y / E - 1``; fit <= 1 meets
    both (a floor: only a shortfall counts; no target: 0)."""
    XYZ = np.asarray(XYZ, dtype=np.float64)
    shape = XYZ.shape[:-1]
    delta_e, e_error, fit = np.full(shape, np.nan), np.full(shape, np.nan), np.zeros(shape)
    aimed = [s for s, t in enumerate(targets) if t is not None]
    if not aimed:
        return delta_e, e_error, fit
    E = np.array([targets[s].E_lx for s in aimed])
    floor = np.array([targets[s].floor for s in aimed])
    e = XYZ[..., aimed, 1] / E - 1.0
    miss = np.abs(np.where(floor, np.minimum(e, 0.0), e)) / tolerances.illuminance
    e_error[..., aimed] = e
    coloured = [k for k, s in enumerate(aimed) if targets[s].xy is not None]
    if coloured:
        sensors = [aimed[k] for k in coloured]
        d = tolerances.delta_E(XYZ[..., sensors, :], np.stack([targets[s].XYZ for s in sensors]))
        delta_e[..., sensors] = d
        miss[..., coloured] = np.maximum(miss[..., coloured], d / tolerances.delta_e)
    fit[..., aimed] = np.where(np.isnan(miss), np.inf, miss)  # no light: never fits
    return delta_e, e_error, fit


def round_levels(fractions, max_level) -> np.ndarray:
    """(J,) whole levels nearest to ``fractions * max_level`` (half up), in 0..max_level;
    ``max_level`` a number or (J,)."""
    top = np.asarray(max_level, dtype=np.float64)
    levels = np.floor(np.asarray(fractions, dtype=np.float64) * top + 0.5)
    return np.clip(levels, 0, top).astype(np.int64)


@dataclass(frozen=True, eq=False)  # numpy fields: no elementwise ==
class LevelCheck:
    """Whole ``levels`` (J,) scored against the targets: ``XYZ`` (S, 3) predicted,
    ``delta_e``, ``e_error``, ``fit`` (S,) as :func:`score`; ``moves`` the one-level moves
    the repair made (0: the nearest rounding)."""

    levels: np.ndarray
    XYZ: np.ndarray
    delta_e: np.ndarray
    e_error: np.ndarray
    fit: np.ndarray
    moves: int = 0

    @property
    def met(self) -> np.ndarray:
        return self.fit <= 1.0

    @property
    def all_met(self) -> bool:
        return bool(self.met.all())


def check_levels(levels, max_level, G, D, targets: Sequence[SensorTarget | None],
                 tolerances: Tolerances = DEFAULT_TOLERANCES, moves: int = 0) -> LevelCheck:
    """Whole levels (J,) scored at every sensor by the model (1) (:func:`score`)."""
    levels = np.asarray(levels, dtype=np.int64)
    XYZ = predict_XYZ(G, D, levels / np.asarray(max_level, dtype=np.float64))
    return LevelCheck(levels, XYZ, *score(XYZ, targets, tolerances), moves=moves)


def repair_levels(levels, fractions, max_level, G, D, targets: Sequence[SensorTarget | None],
                  tolerances: Tolerances = DEFAULT_TOLERANCES, power: PowerModel | None = None,
                  bounds=(0.0, 1.0), max_moves: int = 8, candidates: int = 8) -> LevelCheck:
    """Whole ``levels`` moved one level at a time until every target that ``fractions``
    met is met again: each move tries +1 and -1 on the ``candidates`` columns that move
    the broken sensors' scaled rows most per level, and keeps the one that most lowers
    the total excess of the fits over 1 (ties: the lower power); it stops when no move
    helps or after ``max_moves``."""
    G, D, targets, lo, hi = _checked(G, D, targets, bounds)
    top = np.broadcast_to(np.asarray(max_level, dtype=np.float64), (G.shape[1],))
    low_level, high_level = np.ceil(lo * top - 1e-9), np.floor(hi * top + 1e-9)
    wanted = score(predict_XYZ(G, D, fractions), targets, tolerances)[2] <= 1.0
    rows = _rows(G, D, targets)
    current = check_levels(levels, top, G, D, targets, tolerances)

    def excess(fit):
        return np.where(wanted, np.maximum(fit - 1.0, 0.0), 0.0).sum(axis=-1)

    moves = 0
    while moves < max_moves:
        broken = wanted & ~current.met
        if not broken.any():
            break
        sensitivity = np.abs(rows.A[rows.of(np.flatnonzero(broken))]).sum(axis=0) / top
        columns = np.argsort(-sensitivity)[:candidates]
        trials = np.repeat(current.levels[None], 2 * columns.size, axis=0)
        trials[np.arange(columns.size), columns] += 1
        trials[columns.size + np.arange(columns.size), columns] -= 1
        trials = trials[np.all((trials >= low_level) & (trials <= high_level), axis=1)]
        if not trials.size:
            break
        fit = score(predict_XYZ(G, D, trials / top), targets, tolerances)[2]
        cost = excess(fit)
        watts = power.power_w(trials / top) if power is not None else np.zeros(len(trials))
        best = int(np.lexsort((watts, cost))[0])
        if cost[best] >= excess(current.fit):
            break
        moves += 1
        current = check_levels(trials[best], top, G, D, targets, tolerances, moves)
    return current


class LevelPlan(NamedTuple):
    """The model step: the programme's ``solution``, and its whole levels' ``check``."""

    solution: ControlSolution
    check: LevelCheck


def plan_levels(G, D, targets: Sequence[SensorTarget | None], power: PowerModel, max_level,
                bounds=(0.0, 1.0), tolerances: Tolerances = DEFAULT_TOLERANCES) -> LevelPlan:
    """The model step: :func:`least_power`, :func:`round_levels`, :func:`check_levels`,
    and :func:`repair_levels` where the rounding broke a target the fractions met."""
    solution = least_power(G, D, targets, power, bounds, tolerances)
    levels = round_levels(solution.fractions, max_level)
    check = check_levels(levels, max_level, G, D, targets, tolerances)
    wanted = score(solution.XYZ, targets, tolerances)[2] <= 1.0
    if (wanted & ~check.met).any():
        check = repair_levels(levels, solution.fractions, max_level, G, D, targets, tolerances,
                              power, bounds)
    return LevelPlan(solution, check)


# ------------------------------------------------------------------------ correction


class Correction(NamedTuple):
    """The loop's next ``fractions`` (J,), the corrected model ``G``, ``D``, and the
    programme's ``solution`` on it."""

    fractions: np.ndarray
    G: np.ndarray
    D: np.ndarray
    solution: ControlSolution


def _check_measured(measured: np.ndarray, D) -> None:
    if measured.shape != np.shape(D) or not np.all(np.isfinite(measured)):
        raise ControlInputError(f"measured XYZ: shape {measured.shape}: expected finite "
                                f"{np.shape(D)}")


def update_model(G, D, fractions, measured_XYZ) -> tuple[np.ndarray, np.ndarray]:
    """(G, D) corrected by a reading ``measured_XYZ`` (S, 3) at ``fractions`` (J,): the
    residual ``measured - (D + G f)`` taken into the offset, ``D' = measured - G f``, so
    the model passes through the reading; ``G`` is kept (see the module docstring for why
    no rank-one update of it)."""
    G = np.asarray(G, dtype=np.float64)
    f = np.asarray(fractions, dtype=np.float64)
    measured = np.asarray(measured_XYZ, dtype=np.float64)
    _check_measured(measured, D)
    return G, measured - np.einsum("sjc,j->sc", G, f)


SCALE_LIMITS = (0.5, 2.0)
"""The per-sensor scale :func:`scale_model` may take: a reading off by more is no drift."""


def scale_model(G, D, fractions, measured_XYZ) -> tuple[np.ndarray, np.ndarray]:
    """(G, D) corrected by a reading ``measured_XYZ`` (S, 3) at ``fractions`` (J,) as a
    scale per sensor and component: the luminaires' light there, ``measured - D``, over
    the model's, ``G f``, multiplies every column's gain at that sensor, so the model
    passes through the reading and its error grows with the light, as an error that is a
    share of the light does (the junctions' heating with every channel on, which a
    characterisation of each channel alone does not see; a meter's calibration). The
    scale is kept within :data:`SCALE_LIMITS`; where the model gives no light, 1."""
    G = np.asarray(G, dtype=np.float64)
    f = np.asarray(fractions, dtype=np.float64)
    measured = np.asarray(measured_XYZ, dtype=np.float64)
    _check_measured(measured, D)
    light = np.einsum("sjc,j->sc", G, f)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(light > 0, (measured - D) / light, 1.0)
    scale = np.clip(np.nan_to_num(scale, nan=1.0), *SCALE_LIMITS)
    return G * scale[:, None, :], np.asarray(D, dtype=np.float64)


def correct(G, D, targets: Sequence[SensorTarget | None], power: PowerModel, fractions,
            measured_XYZ, bounds=(0.0, 1.0),
            tolerances: Tolerances = DEFAULT_TOLERANCES, form: str = "bias") -> Correction:
    """The loop's correction: the model corrected by the reading (:func:`update_model`,
    a bias per sensor), then the least-power programme again on it.

    ``fractions`` are what was set (whole levels / max_level), ``measured_XYZ`` (S, 3)
    what every sensor read there. Round the new fractions (:func:`round_levels`,
    :func:`repair_levels`) before setting them, and pass the returned G, D to the next
    correction. Where the corrected model makes the targets infeasible the solution says
    so and its fractions are the nearest feasible set. ``form``: ``"bias"`` takes the
    reading in as an offset per sensor (:func:`update_model`), ``"scale"`` as a share of the
    light (:func:`scale_model`)."""
    G, D, targets, _, _ = _checked(G, D, targets, bounds, power.size)
    if form not in ("bias", "scale"):
        raise ControlInputError(f"correction form {form!r}: allowed 'bias', 'scale'")
    G, D = (update_model if form == "bias" else scale_model)(G, D, fractions, measured_XYZ)
    solution = least_power(G, D, targets, power, bounds, tolerances)
    return Correction(solution.fractions, G, D, solution)
