"""sim.instruments.lighting_control: least power under many sensors' targets, against cases
solved by hand, targets made from known fractions, a brute force over a curve's
breakpoints, colour-science's CCT and Duv, and a loop on a model that is wrong."""

import itertools

import colour
import numpy as np
import pytest

from sim.errors import SimError
from sim.instruments.lighting_control import (
    ControlInputError,
    PowerCurveError,
    PowerModel,
    SensorTarget,
    check_levels,
    correct,
    least_power,
    lower_hull,
    plan_levels,
    predict_XYZ,
    repair_levels,
    round_levels,
    score,
)
from sim.instruments.tuning import Tolerances, target_XYZ

# chromaticity and relative Y of the four channels at full, close to the project's default
# luminaire (sim/instruments/luminaire.py): red, green, blue, yellow
CHANNELS = np.array([target_XYZ(Y, x, y) for x, y, Y in (
    (0.714, 0.286, 0.084), (0.143, 0.788, 0.318), (0.153, 0.022, 0.018), (0.558, 0.440, 0.477))])
WATTS = np.tile([3.0, 3.5, 2.5, 3.0], 12)


def office(seed: int, sensors: int = 6, luminaires: int = 12):
    """(G, D) of a 8 m x 6 m office: a 4 x 3 grid of RGBY luminaires 2 m above the desks,
    the sensors at random desks; each luminaire's light at a sensor falls off as the
    cosine law over distance squared, plus an even interreflected part, and the walls
    tint it a little (3 %, random, per sensor, luminaire and channel)."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.linspace(1, 7, 4), np.linspace(1, 5, 3))
    at = np.column_stack([gx.ravel(), gy.ravel()])[:luminaires]
    desks = rng.uniform([0.5, 0.5], [7.5, 5.5], (sensors, 2))
    height = 2.0
    d2 = ((desks[:, None] - at[None]) ** 2).sum(-1) + height ** 2
    lux = 500 * height ** 2 / d2 ** 2 * height ** 2 / 4 + 20  # (S, L) lx per unit Y
    tint = 1 + 0.03 * rng.standard_normal((sensors, luminaires, 4, 3))
    G = (lux[:, :, None, None] * CHANNELS[None, None] * tint).reshape(sensors, -1, 3)
    D = np.tile(target_XYZ(3.0, 0.33, 0.34), (sensors, 1))
    return G, D


def E_xy(XYZ):
    return XYZ[..., 1], XYZ[..., 0] / XYZ.sum(-1), XYZ[..., 1] / XYZ.sum(-1)


def targets_from(XYZ, names=None, floors=(), colourless=(), none=()):
    """Targets that are what ``XYZ`` (S, 3) gives: reachable by construction."""
    out = []
    for s, (E, x, y) in enumerate(zip(*E_xy(XYZ), strict=True)):
        name = names[s] if names else f"desk-{s + 1}"
        out.append(None if s in none else SensorTarget(
            name, float(E), s in floors, None if s in colourless else (float(x), float(y))))
    return out


def assert_met(XYZ, targets, tolerance=1e-9):
    E, x, y = E_xy(XYZ)
    for s, t in enumerate(targets):
        if t is None:
            continue
        if t.floor:
            assert E[s] >= t.E_lx * (1 - tolerance)
        else:
            assert abs(E[s] / t.E_lx - 1) <= tolerance
        if t.xy is not None:
            assert abs(x[s] - t.xy[0]) <= tolerance and abs(y[s] - t.xy[1]) <= tolerance


# ------------------------------------------------------------------------- by hand


def test_one_sensor_two_columns_takes_the_cheaper_lux_first():
    # column 0: 300 lx for 10 W (30 lx/W), column 1: 200 lx for 5 W (40 lx/W)
    G = np.array([[[290.0, 300.0, 250.0], [180.0, 200.0, 260.0]]])
    D = np.zeros((1, 3))
    power = PowerModel(np.array([10.0, 5.0]))
    solution = least_power(G, D, [SensorTarget("desk", 150.0)], power)
    np.testing.assert_allclose(solution.fractions, [0.0, 0.75], atol=1e-12)
    assert solution.power_w == pytest.approx(3.75, abs=1e-12)
    assert solution.method == "lp" and solution.feasible
    # past the cheaper column's full output the dearer one makes up the rest
    solution = least_power(G, D, [SensorTarget("desk", 300.0)], power)
    np.testing.assert_allclose(solution.fractions, [100 / 300, 1.0], atol=1e-12)
    assert solution.power_w == pytest.approx(5 + 10 / 3, abs=1e-12)
    # one lx more costs the dearer column's 10 W / 300 lx
    assert solution.w_per_lx[0] == pytest.approx(10 / 300, rel=1e-9)


def test_two_whites_meet_the_midpoint_of_their_chromaticities_by_the_lever_rule():
    (x1, y1), (x2, y2) = (0.4599, 0.4106), (0.3127, 0.3290)  # 2700 K-ish and D65
    G = np.array([[target_XYZ(400.0, x1, y1), target_XYZ(500.0, x2, y2)]])
    xm, ym = (x1 + x2) / 2, (y1 + y2) / 2
    # the mix sits at the midpoint when both parts' X + Y + Z are equal:
    # a 400 / y1 = b 500 / y2, and a 400 + b 500 = E
    E = 300.0
    a = E / (400 * (1 + y2 / y1))
    b = a * 400 * y2 / (500 * y1)
    solution = least_power(G, np.zeros((1, 3)), [SensorTarget("desk", E, xy=(xm, ym))],
                           PowerModel(np.array([4.0, 6.0])))
    np.testing.assert_allclose(solution.fractions, [a, b], rtol=1e-9)
    assert solution.power_w == pytest.approx(4 * a + 6 * b, rel=1e-9)


# ------------------------------------------------------------ reachable by construction


@pytest.mark.parametrize("seed", range(12))
def test_targets_made_from_fractions_are_met_at_no_more_power(seed):
    G, D = office(seed)
    rng = np.random.default_rng(100 + seed)
    f0 = rng.uniform(0, 1, G.shape[1])
    kinds = {"floors": {1, 4}, "colourless": {2}, "none": {5}} if seed % 2 else {}
    targets = targets_from(predict_XYZ(G, D, f0), **kinds)
    convex = (np.array([0, 0.25, 0.5, 0.75, 1]), np.array([0, 0.2, 0.42, 0.68, 1.0]))
    curves = tuple(convex if j % 3 == 0 and seed % 3 == 0 else None for j in range(G.shape[1]))
    power = PowerModel(WATTS, curves)
    solution = least_power(G, D, targets, power)
    assert solution.feasible and solution.method == "lp"
    assert solution.power_w <= power.power_w(f0) + 1e-9
    assert np.all((solution.fractions >= 0) & (solution.fractions <= 1))
    assert_met(solution.XYZ, targets)
    assert_met(predict_XYZ(G, D, solution.fractions), targets)


def test_columns_held_by_the_bounds_stay_where_they_are_held():
    G, D = office(3)
    f0 = np.random.default_rng(5).uniform(0, 1, G.shape[1])
    targets = targets_from(predict_XYZ(G, D, f0))
    held = np.arange(G.shape[1]) < 8  # the first two luminaires held at f0
    low, high = np.where(held, f0, 0.0), np.where(held, f0, 1.0)
    solution = least_power(G, D, targets, PowerModel(WATTS), bounds=(low, high))
    np.testing.assert_allclose(solution.fractions[held], f0[held], atol=1e-12)
    assert_met(solution.XYZ, targets)


def test_marginal_watts_per_lux_agree_with_a_finite_difference():
    G, D = office(7)
    f0 = np.random.default_rng(8).uniform(0.2, 0.8, G.shape[1])
    targets = targets_from(predict_XYZ(G, D, f0))
    power = PowerModel(WATTS)
    base = least_power(G, D, targets, power)
    for s in (0, 3):
        t = targets[s]
        bumped = list(targets)
        bumped[s] = SensorTarget(t.sensor, t.E_lx * (1 + 1e-6), xy=t.xy)
        again = least_power(G, D, bumped, power)
        slope = (again.power_w - base.power_w) / (t.E_lx * 1e-6)
        assert base.w_per_lx[s] == pytest.approx(slope, rel=1e-4, abs=1e-9)


# ------------------------------------------------------------------------- floors


def test_a_floor_is_met_at_least_power_and_may_be_exceeded():
    # one column lights two desks, 100 and 80 lx at full
    G = np.array([[[95.0, 100.0, 90.0]], [[76.0, 80.0, 72.0]]])
    D = np.zeros((2, 3))
    power = PowerModel(np.array([10.0]))
    solution = least_power(G, D, [SensorTarget("a", 50.0), SensorTarget("b", 30.0, floor=True)],
                           power)
    assert solution.feasible and solution.fractions[0] == pytest.approx(0.5)
    assert solution.XYZ[1, 1] == pytest.approx(40.0)  # above its floor
    # the floor alone: least power is the floor exactly
    solution = least_power(G, D, [None, SensorTarget("b", 30.0, floor=True)], power)
    assert solution.XYZ[1, 1] == pytest.approx(30.0, rel=1e-12)
    # a floor the other desk's equality cannot give: that pair conflicts
    solution = least_power(G, D, [SensorTarget("a", 50.0), SensorTarget("b", 45.0, floor=True)],
                           power)
    assert not solution.feasible
    assert solution.infeasibility.conflicts == (("a", "b"),)
    assert "a (E 50 lx) conflicts with b (E >= 45 lx)" in solution.text()


def test_a_floor_keeps_its_chromaticity():
    G, D = office(11)
    f0 = np.random.default_rng(12).uniform(0, 1, G.shape[1])
    targets = targets_from(predict_XYZ(G, D, f0), floors={0, 1, 2, 3, 4, 5})
    solution = least_power(G, D, targets, PowerModel(WATTS))
    assert_met(solution.XYZ, targets)
    # with every sensor a floor the least power is at or below every equality solution's
    equal = least_power(G, D, targets_from(predict_XYZ(G, D, f0)), PowerModel(WATTS))
    assert solution.power_w <= equal.power_w + 1e-9


# ---------------------------------------------------------------- chromaticity: cct


def test_cct_duv_targets_are_colour_sciences_and_are_met():
    t = SensorTarget.from_cct("desk", 500.0, 2856.0)
    # CIE illuminant A (a Planckian radiator at 2856 K): x, y 0.44757, 0.40745
    np.testing.assert_allclose(t.xy, [0.44757, 0.40745], atol=3e-4)
    t = SensorTarget.from_cct("desk", 500.0, 4000.0, 0.01)
    uv = colour.temperature.CCT_to_uv_Ohno2013(np.array([4000.0, 0.01]))
    np.testing.assert_allclose(t.xy, colour.UCS_uv_to_xy(uv), atol=1e-12)
    G, D = office(0, sensors=3)  # three desks of one room, each its own white
    asked = [(3000, 0), (4000, 0.005), (5000, -0.003)]
    targets = [SensorTarget.from_cct(f"desk-{s}", 150.0, cct, duv)
               for s, (cct, duv) in enumerate(asked)]
    solution = least_power(G, D, targets, PowerModel(WATTS))
    assert solution.feasible
    XYZ = solution.XYZ
    uv = colour.xy_to_UCS_uv(XYZ[:, :2] / XYZ.sum(-1, keepdims=True))
    CCT_Duv = np.asarray(colour.temperature.uv_to_CCT_Ohno2013(uv))
    np.testing.assert_allclose(CCT_Duv[:, 0], [a[0] for a in asked], atol=0.5)
    np.testing.assert_allclose(CCT_Duv[:, 1], [a[1] for a in asked], atol=2e-5)
    with pytest.raises(ControlInputError, match="cct"):
        SensorTarget.from_cct("desk", 500.0, 500.0)


def test_bad_targets_and_shapes_are_one_line_errors():
    with pytest.raises(ControlInputError, match="desk: x=0.8, y=0.5 is no chromaticity"):
        SensorTarget("desk", 100.0, xy=(0.8, 0.5))
    with pytest.raises(ControlInputError, match="illuminance > 0"):
        SensorTarget("desk", 0.0)
    G, D = office(0, sensors=2)
    with pytest.raises(ControlInputError, match="1 entries for 2 sensors"):
        least_power(G, D, [SensorTarget("a", 100.0)], PowerModel(WATTS))
    with pytest.raises(ControlInputError, match="named twice"):
        least_power(G, D, [SensorTarget("a", 100.0)] * 2, PowerModel(WATTS))
    with pytest.raises(ControlInputError, match="47 columns for gains of 48"):
        least_power(G, D, [None, None], PowerModel(WATTS[:47]))
    with pytest.raises(ControlInputError, match="bounds"):
        least_power(G, D, [None, None], PowerModel(WATTS), bounds=(0.5, 0.2))


# -------------------------------------------------------------------------- power


def test_power_curves_are_checked_and_evaluated():
    curve = (np.array([0, 0.5, 1.0]), np.array([0, 0.3, 1.0]))
    power = PowerModel(np.array([2.0, 4.0]), (curve, None), ("L1.R", "L1.G"))
    assert power.power_w([0.25, 0.5]) == pytest.approx(2 * 0.15 + 4 * 0.5)
    assert power.method == "lp" and power.convex.all()
    with pytest.raises(PowerCurveError, match="column L2.B: not monotone") as refused:
        PowerModel(np.array([1.0, 1.0]), (None, (np.array([0, 0.5, 1]),
                                                 np.array([0, 0.6, 0.5]))), ("L1.R", "L2.B"))
    assert refused.value.column == "L2.B"
    assert isinstance(refused.value, ValueError) and isinstance(refused.value, SimError)
    with pytest.raises(PowerCurveError, match="rise strictly from 0 to 1"):
        PowerModel(np.array([1.0]), ((np.array([0, 0.5]), np.array([0, 1.0])),))
    levels = PowerModel.from_levels([3.0], [([0, 250, 500, 750, 1000],
                                             [0, 0.2, 0.45, 0.72, 1.0])], 1000)
    np.testing.assert_allclose(levels.curves[0][0], [0, 0.25, 0.5, 0.75, 1.0])
    assert levels.power_w([0.6]) == pytest.approx(3 * (0.45 + 0.1 / 0.25 * 0.27))


def brute_force(G, D, targets, power: PowerModel):
    """The least power over every point where all but r columns sit on a breakpoint of
    their curve (r = the number of equality rows): on each product of segments the power
    is linear and the targets are r linear equalities, so an optimum lies at such a
    vertex; enumerated here without any programme."""
    rows, rhs = [], []
    for s, t in enumerate(targets):
        rows.append(G[s, :, 1]), rhs.append(t.E_lx - D[s, 1])
        if t.xy is not None:
            for c, v in enumerate(t.xy):
                rows.append(G[s, :, c] - v * G[s].sum(-1))
                rhs.append(-(D[s, c] - v * D[s].sum()))
    A, b = np.array(rows), np.array(rhs)
    J, r = A.shape[1], A.shape[0]
    points = [c[0] if c is not None else np.array([0.0, 1.0]) for c in power.curves]
    best = np.inf
    for free in itertools.combinations(range(J), r):
        fixed = [j for j in range(J) if j not in free]
        M = A[:, list(free)]
        if abs(np.linalg.det(M)) < 1e-12:
            continue
        for values in itertools.product(*(points[j] for j in fixed)):
            f = np.zeros(J)
            f[fixed] = values
            f[list(free)] = np.linalg.solve(M, b - A[:, fixed] @ f[fixed])
            if np.all(f >= -1e-12) and np.all(f <= 1 + 1e-12):
                best = min(best, power.power_w(np.clip(f, 0, 1)))
    return best


CONCAVE = (np.array([0, 0.2, 0.5, 0.8, 1.0]), np.array([0, 0.4, 0.7, 0.9, 1.0]))
S_SHAPED = (np.array([0, 0.3, 0.6, 1.0]), np.array([0, 0.1, 0.7, 1.0]))
CONVEX = (np.array([0, 0.25, 0.5, 0.75, 1]), np.array([0, 0.1, 0.3, 0.6, 1.0]))


@pytest.mark.parametrize("case", ["illuminance", "colour"])
def test_a_non_convex_curve_is_a_milp_that_agrees_with_brute_force(case):
    G, D = office(4, sensors=1, luminaires=2)
    if case == "illuminance":
        G = G[:, [0, 3, 5]]  # red, yellow of L1, green of L2
        curves, watts = (CONCAVE, S_SHAPED, None), np.array([3.0, 2.0, 2.5])
        targets = [SensorTarget("desk", float(D[0, 1] + G[0, :, 1].sum() * 0.45))]
    else:
        G = G[:, [0, 1, 2, 3, 7]]
        curves, watts = (CONCAVE, S_SHAPED, CONCAVE, None, S_SHAPED), np.array(
            [3.0, 3.5, 2.5, 3.0, 3.0])
        targets = targets_from(predict_XYZ(G, D, np.array([0.3, 0.5, 0.6, 0.4, 0.5])))
    power = PowerModel(watts, curves)
    solution = least_power(G, D, targets, power)
    # the LP on the curves' convex envelopes serves where its solution lies on the curves;
    # else the MILP: either way the curves' optimum
    assert solution.method in ("milp", "hull-lp") and solution.feasible
    assert solution.power_w == pytest.approx(brute_force(G, D, targets, power), rel=1e-7)
    assert_met(solution.XYZ, targets, 1e-7)
    # the same segments without the binaries would fill the cheap later segments first:
    # its "power" is not the curve's, the MILP's is
    assert solution.power_w == pytest.approx(power.power_w(solution.fractions), rel=1e-12)


def test_the_envelope_lp_serves_only_where_its_solution_is_on_the_curve():
    """A concave curve's envelope is its chord: a column at 0 or 1 is on the curve (the LP
    serves), one between is not (the MILP); the lower hull of an S-shaped curve keeps its
    convex end."""
    a, b = lower_hull(*CONCAVE)
    np.testing.assert_array_equal(a, [0, 1.0])
    np.testing.assert_array_equal(b, [0, 1.0])
    a, b = lower_hull(*S_SHAPED)
    np.testing.assert_allclose(a, [0, 0.3, 1.0])
    np.testing.assert_allclose(b, [0, 0.1, 1.0])
    G, D = office(4, sensors=1, luminaires=2)
    G = G[:, [0, 3, 5]]
    power = PowerModel(np.array([3.0, 2.0, 2.5]), (CONCAVE, None, None))
    full = float(D[0, 1] + G[0, :, 1].sum())
    for E in (0.3 * full, 0.95 * full):
        solution = least_power(G, D, [SensorTarget("desk", E)], power)
        on_curve = solution.fractions[0] in (0.0, 1.0) or np.isclose(
            np.interp(solution.fractions[0], *CONCAVE), solution.fractions[0])
        assert solution.method == ("hull-lp" if on_curve else "milp")
        assert solution.power_w == pytest.approx(brute_force(G, D, [SensorTarget("desk", E)],
                                                             power), rel=1e-7)


def test_a_convex_curve_stays_an_lp_and_agrees_with_brute_force():
    G, D = office(6, sensors=1, luminaires=2)
    G = G[:, [0, 1, 2, 3, 7]]
    power = PowerModel(np.array([3.0, 3.5, 2.5, 3.0, 3.0]), (CONVEX, CONVEX, None, CONVEX, None))
    targets = targets_from(predict_XYZ(G, D, np.array([0.7, 0.2, 0.5, 0.6, 0.3])))
    solution = least_power(G, D, targets, power)
    assert solution.method == "lp"
    assert solution.power_w == pytest.approx(brute_force(G, D, targets, power), rel=1e-9)


# --------------------------------------------------------------------- infeasible


def test_a_sensor_asking_more_than_its_luminaires_give_is_named_alone():
    G, D = office(1)
    f0 = np.random.default_rng(2).uniform(0, 1, G.shape[1])
    targets = targets_from(predict_XYZ(G, D, f0), colourless={2})
    most = D[2, 1] + G[2, :, 1].sum()  # every column at full
    targets[2] = SensorTarget("desk-3", most * 1.5)
    others = [t if s == 2 else None for s, t in enumerate(targets)]
    solution = least_power(G, D, others, PowerModel(WATTS))
    assert not solution.feasible
    diagnosis = solution.infeasibility
    assert diagnosis.conflicts == (("desk-3",),) and diagnosis.beyond_tolerance == ("desk-3",)
    np.testing.assert_allclose(diagnosis.fractions, 1.0, atol=1e-9)  # the nearest: all full
    assert diagnosis.achieved[2, 0] == pytest.approx(most, rel=1e-9)
    assert solution.text().startswith(
        f"targets infeasible: desk-3 (E {most * 1.5:.4g} lx) is beyond what its luminaires "
        f"give; nearest feasible: desk-3 {most:.4g} lx")
    # among the others' reachable targets the same sensor is the one named
    solution = least_power(G, D, targets, PowerModel(WATTS))
    assert solution.infeasibility.conflicts == (("desk-3",),)


def test_two_sensors_under_the_same_light_asking_different_colours_conflict():
    G, D = office(9, sensors=4)
    G[1], D[1] = G[0], D[0]  # desk-2 stands beside desk-1
    f0 = np.random.default_rng(3).uniform(0.2, 0.8, G.shape[1])
    targets = targets_from(predict_XYZ(G, D, f0))
    (x, y) = targets[0].xy
    targets[0] = SensorTarget("desk-1", targets[0].E_lx, xy=(x - 0.01, y))
    targets[1] = SensorTarget("desk-2", targets[0].E_lx, xy=(x + 0.01, y))
    solution = least_power(G, D, targets, PowerModel(WATTS))
    diagnosis = solution.infeasibility
    assert not solution.feasible and diagnosis.conflicts == (("desk-1", "desk-2"),)
    assert set(diagnosis.beyond_tolerance) == {"desk-1", "desk-2"}
    # the least squares weighs both alike: the nearest set is the middle colour at both,
    # at the E both ask, 0.01 (10 units of 0.001) from either x
    np.testing.assert_allclose(diagnosis.achieved[:2, 1], x, atol=1e-9)
    np.testing.assert_allclose(diagnosis.achieved[:2, 2], y, atol=1e-9)
    np.testing.assert_allclose(diagnosis.achieved[:2, 0], targets[0].E_lx, rtol=1e-9)
    np.testing.assert_allclose(diagnosis.residual[:2, 1], [10, -10], rtol=1e-6)
    # the other desks keep their targets there
    assert_met(diagnosis.XYZ[2:], targets[2:], 1e-6)
    text = solution.text()
    assert text.startswith(f"targets infeasible: desk-1 ({targets[0].text()}) conflicts with "
                           f"desk-2 ({targets[1].text()}); nearest feasible: desk-1 ")
    assert "desk-3" not in text


def test_each_conflict_is_named_a_sensor_alone_and_every_pair():
    G, D = office(9, sensors=4)
    G[1], D[1] = G[0], D[0]  # desk-2 beside desk-1
    targets = targets_from(predict_XYZ(G, D, np.full(G.shape[1], 0.5)))
    targets[0] = SensorTarget.from_cct("desk-1", 400.0, 3000.0)
    targets[1] = SensorTarget.from_cct("desk-2", 400.0, 5000.0)
    targets[3] = SensorTarget("desk-4", float(D[3, 1] + G[3, :, 1].sum()) * 1.2)
    solution = least_power(G, D, targets, PowerModel(WATTS))
    conflicts = solution.infeasibility.conflicts
    assert conflicts[0] == ("desk-4",) and ("desk-1", "desk-2") in conflicts
    for group in conflicts:  # each group is minimal: infeasible, any one left out feasible
        alone = [t if t is not None and t.sensor in group else None for t in targets]
        assert not least_power(G, D, alone, PowerModel(WATTS)).feasible
        for left_out in group if len(group) > 1 else ():
            fewer = [None if t is None or t.sensor == left_out else t for t in alone]
            assert least_power(G, D, fewer, PowerModel(WATTS)).feasible
    text = solution.text()
    assert text.count(targets[0].text()) == 1  # each target said once


def test_an_equality_conflict_within_the_tolerances_says_so():
    G, D = office(10, sensors=2)
    G[1], D[1] = G[0], D[0]
    f0 = np.full(G.shape[1], 0.4)
    E = float(predict_XYZ(G, D, f0)[0, 1])
    targets = [SensorTarget("a", E), SensorTarget("b", E * 1.004)]
    solution = least_power(G, D, targets, PowerModel(WATTS))
    diagnosis = solution.infeasibility
    assert not solution.feasible and diagnosis.within_tolerances
    assert diagnosis.conflicts == (("a", "b"),) and diagnosis.beyond_tolerance == ()
    # rows in units of 1 % of each E: least squares of (Y - E_a) / E_a and (Y - E_b) / E_b
    Ea, Eb = E, E * 1.004
    nearest = (1 / Ea + 1 / Eb) / (1 / Ea ** 2 + 1 / Eb ** 2)
    assert diagnosis.achieved[0, 0] == pytest.approx(nearest, rel=1e-9)
    assert solution.text().startswith("targets infeasible as equalities, within the tolerances")


def test_a_conflict_of_three_is_one_group():
    # three columns of 100 lx, desk a sees columns 0 and 1, b sees 1 and 2, c sees 0 and 2:
    # 40, 40 and 100 lx ask for column 1 at -0.1; any two of them alone can be met
    G = np.zeros((3, 3, 3))
    for s, (i, j) in enumerate([(0, 1), (1, 2), (0, 2)]):
        G[s, [i, j]] = 100.0
    D = np.zeros((3, 3))
    targets = [SensorTarget("a", 40.0), SensorTarget("b", 40.0), SensorTarget("c", 100.0)]
    solution = least_power(G, D, targets, PowerModel(np.ones(3)))
    assert not solution.feasible
    assert solution.infeasibility.conflicts == (("a", "b", "c"),)
    assert "a (E 40 lx), b (E 40 lx) and c (E 100 lx) conflict together" in solution.text()
    for pair in itertools.combinations(range(3), 2):
        alone = [t if s in pair else None for s, t in enumerate(targets)]
        assert least_power(G, D, alone, PowerModel(np.ones(3))).feasible


# ---------------------------------------------------------------------- whole levels


def test_rounding_that_breaks_a_target_is_repaired_one_level_at_a_time():
    G = np.array([[[95.0, 100.0, 110.0], [47.0, 50.0, 55.0]]])  # 10 and 5 lx per level
    D = np.zeros((1, 3))
    targets = [SensorTarget("desk", 50.0)]
    fractions = np.array([0.44, 0.12])  # 44 + 6 = 50 lx
    levels = round_levels(fractions, 10)
    np.testing.assert_array_equal(levels, [4, 1])  # 45 lx: -10 %
    check = check_levels(levels, 10, G, D, targets)
    assert not check.all_met and check.e_error[0] == pytest.approx(-0.1)
    repaired = repair_levels(levels, fractions, 10, G, D, targets)
    np.testing.assert_array_equal(repaired.levels, [4, 2])  # +1 on column 0 would be +10 %
    assert repaired.all_met and repaired.moves == 1
    # a target the fractions did not meet is not chased
    far = [SensorTarget("desk", 500.0)]
    assert repair_levels(levels, fractions, 10, G, D, far).moves == 0


def test_round_levels_is_nearest_half_up_within_range():
    np.testing.assert_array_equal(round_levels([0.0, 0.0005, 0.0015, 0.9996, 1.0], 1000),
                                  [0, 1, 2, 1000, 1000])
    np.testing.assert_array_equal(round_levels([0.5, 0.5], np.array([10, 255])), [5, 128])


def test_whole_levels_are_scored_as_tune_scores_a_reading():
    G, D = office(5, sensors=2)
    f0 = np.random.default_rng(6).uniform(0, 1, G.shape[1])
    targets = targets_from(predict_XYZ(G, D, f0))
    levels = round_levels(f0, 1000)
    check = check_levels(levels, 1000, G, D, targets, Tolerances(0.5, 0.01))
    from sim.colour.difference import illuminance_error, relative_delta_E
    for s, t in enumerate(targets):
        assert check.delta_e[s] == pytest.approx(float(relative_delta_E(check.XYZ[s], t.XYZ)))
        assert check.e_error[s] == pytest.approx(float(illuminance_error(check.XYZ[s], t.XYZ)))
    assert check.all_met


@pytest.mark.parametrize("seed", range(4))
def test_the_model_step_gives_whole_levels_that_meet_the_targets(seed):
    G, D = office(20 + seed)
    f0 = np.random.default_rng(seed).uniform(0, 1, G.shape[1])
    targets = targets_from(predict_XYZ(G, D, f0))
    plan = plan_levels(G, D, targets, PowerModel(WATTS), 1000)
    assert plan.solution.feasible and plan.check.all_met
    assert plan.check.levels.dtype == np.int64
    assert np.all((plan.check.levels >= 0) & (plan.check.levels <= 1000))


# ------------------------------------------------------------------------ the loop


@pytest.mark.parametrize("seed", range(6))
def test_the_loop_meets_the_targets_of_a_wrong_model_within_five_corrections(seed):
    """The model's gains 5 % low and linear; the room's response level^1.1."""
    G, D = office(40 + seed)
    rng = np.random.default_rng(seed)

    def room(fractions):
        return predict_XYZ(1.05 * G, D, np.asarray(fractions) ** 1.1)

    targets = targets_from(room(rng.uniform(0.1, 0.9, G.shape[1])))
    power, tight = PowerModel(WATTS), Tolerances(0.1, 0.002)
    plan = plan_levels(G, D, targets, power, 1000)
    fractions = plan.check.levels / 1000
    measured, model = room(fractions), (G, D)
    first_miss = score(measured, targets)[2].max()
    assert first_miss > 1  # the model alone does not meet them
    corrections = 0
    while not np.all(score(measured, targets, tight)[2] <= 1) and corrections < 5:
        step = correct(*model, targets, power, fractions, measured)
        model = step.G, step.D
        levels = repair_levels(round_levels(step.fractions, 1000), step.fractions, 1000,
                               *model, targets, tight, power).levels
        fractions = levels / 1000
        measured = room(fractions)
        corrections += 1
    assert np.all(score(measured, targets, tight)[2] <= 1)
