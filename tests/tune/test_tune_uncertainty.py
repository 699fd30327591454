"""``rig tune`` states how uncertain its reading is and acts on it (docs/tune.md,
"Uncertainty"): on the built-in virtual lab (a 0.1 lx noise floor and 0.2 % in each channel,
5-45 lx at the meter) a target is met only where fresh readings at the final levels confirm
it, and where the meter cannot resolve the tolerance at that light level the tune says so."""

import json

import colour
import numpy as np
import pytest

from rig.config.rigs import load_rig
from rig.run.session import lab_config_for
from rig.run.virtual_lab import VirtualLab
from rig.store.store import Store
from rig.tune.loop import stored_steps
from rig.tune.request import TuneRequest
from sim.instruments.tuning import Tolerances, reading_uncertainty, target_XYZ

WARM = "1800"
D65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]


def fresh_readings(levels, step_index: int, count: int = 16) -> np.ndarray:
    """``count`` readings the virtual lab's meter would give at ``levels`` at the time of
    step ``step_index`` (so the heat sink is as warm), with noise draws no tune used."""
    rig = load_rig("virtual")
    lab = VirtualLab(lab_config_for(rig), rig)
    lab.levels = np.asarray(levels, dtype=np.int64)
    lab.warmup_s, lab.settle_s = float(WARM), 0.0
    out = []
    for k in range(count):
        lab._step = (step_index, 100_000 + k)  # repeats the tune never reaches
        out.append(lab.meter_xyz())
    return np.array(out)


def Lab_Y100(XYZ):
    """colour-science's CIELAB of each colour at Y = 100 against D65, for the checks."""
    XYZ = np.asarray(XYZ, dtype=np.float64)
    return colour.XYZ_to_Lab(XYZ / XYZ[..., 1:2], D65)


def tune_json(rig, db, target, *extra):
    code, out, err = rig("tune", "--db", db, "--characterization", 1, "--target", target,
                         "--warmup-s", WARM, "--settle-s", "0", "--json", *extra)
    return code, json.loads(out), err


def test_a_met_target_is_confirmed_by_fresh_readings_and_the_sem_is_the_readings_own(
        lab_db, rig):
    code, result, err = tune_json(rig, lab_db, "E=25,cct=3200")
    assert code == 0 and result["converged"], err
    E, x, y = TuneRequest("E=25,cct=3200", 1).target_xy()
    target = target_XYZ(E, x, y)
    with Store(lab_db) as store:
        _, meter = stored_steps(store, result["run"])
    for index, step in enumerate(result["steps"]):
        readings = np.array([(r["X"], r["Y"], r["Z"]) for r in meter[index]])
        n = len(readings)
        assert step["readings"] == n and 16 <= n <= 64
        sem = readings.std(axis=0, ddof=1) / np.sqrt(n)
        assert [step["measured_sem"][c] for c in "XYZ"] == pytest.approx(sem, rel=1e-12)
        assert step["e_error_sem"] == pytest.approx(sem[1] / E, rel=1e-12)
        # ΔE*ab's standard error: the readings' Lab spread along the error's direction
        Lab = Lab_Y100(readings)
        direction = Lab_Y100(readings.mean(axis=0)) - Lab_Y100(target)
        direction /= np.linalg.norm(direction)
        along = Lab @ direction
        assert step["delta_e_sem"] == pytest.approx(along.std(ddof=1) / np.sqrt(n), rel=1e-9)
        assert all(np.isfinite(v) for v in (step["delta_e_sem"], step["e_error_sem"],
                                            step["delta_uv"], *sem))
    last = result["steps"][-1]
    # met beyond the noise: error + 2 standard errors within each tolerance
    assert last["delta_e"] + 2 * last["delta_e_sem"] <= 0.5
    assert abs(last["e_error"]) + 2 * last["e_error_sem"] <= 0.01
    fresh = fresh_readings(list(last["levels"].values()), len(result["steps"]) - 1)
    mean = fresh.mean(axis=0)
    assert np.linalg.norm(Lab_Y100(mean) - Lab_Y100(target)) <= 0.5
    assert abs(mean[1] / E - 1) <= 0.01


def test_where_the_meter_cannot_resolve_the_tolerance_the_tune_says_so(lab_db, rig):
    """At 8.6 lx one reading scatters by ΔE*ab 2 (the issue's case: a tune once called
    ΔE*ab 0.46 met where fresh readings averaged 1.08): 64 readings leave a standard error
    above a third of 0.5, so the tune stops, exit 1, naming what it resolves."""
    code, result, err = tune_json(rig, lab_db, "E=8.6,cct=3200")
    assert code == 1 and not result["converged"]
    last = result["steps"][-1]
    assert last["readings"] == 64 and last["delta_e_sem"] > 0.5 / 3
    assert "the meter cannot resolve the tolerance at 8.6 lx" in result["reason"]
    resolvable = result["final"]["resolvable"]["delta_e"]
    assert resolvable == pytest.approx(3 * last["delta_e_sem"], rel=1e-12)
    assert f"it resolves ΔE*ab >= {resolvable:.3g}" in result["reason"]
    assert result["final"]["resolved"] is False
    # a wider tolerance, which the meter resolves there, is told met or not
    code, wider, _ = tune_json(rig, lab_db, "E=8.6,cct=3200", "--tolerance-de", "1.5",
                               "--tolerance-e", "0.02")
    assert wider["final"]["resolved"] is True and "cannot resolve" not in (wider["reason"] or "")


def test_the_screen_states_each_steps_standard_error(lab_db, rig):
    code, out, err = rig("tune", "--db", lab_db, "--characterization", 1, "--target",
                         "E=25,cct=3200", "--warmup-s", WARM, "--settle-s", "0")
    assert code == 0
    step0 = next(line for line in err.splitlines() if "step 0 (model)" in line)
    assert " ± " in step0 and "E error" in step0 and "%" in step0 and "readings)" in step0
    assert "Δu'v'" in step0 and "Δu'v'" in out


def test_the_rule_of_readings_against_known_values():
    """Two readings at Y = 20 ± 0.1 about the target: the standard error of Y is 0.1 (ddof
    1), 0.5 % of E; the mean sits on the target, so ΔE*ab's standard error is along the
    readings' one axis, half their ΔE*ab apart (colour-science's)."""
    target = np.array([20.0, 20.0, 20.0])
    readings = np.array([[20.0, 20.1, 20.0], [20.0, 19.9, 20.0]])
    u = reading_uncertainty(readings, target)
    assert u.n == 2 and u.sem == pytest.approx([0.0, 0.1, 0.0], abs=1e-12)
    assert u.e_error_sem == pytest.approx(0.005, rel=1e-12)
    apart = float(np.linalg.norm(Lab_Y100(readings[0]) - Lab_Y100(readings[1])))
    assert u.delta_e_sem == pytest.approx(apart / 2, rel=1e-9)
    assert not Tolerances(0.5, 0.01).resolved(u)  # 0.5 % > a third of 1 %
    assert Tolerances(3 * apart / 2 * 1.001, 0.01501).resolved(u)  # just above 3 sem each
    assert not Tolerances(3 * apart / 2 * 0.999, 0.01501).resolved(u)
    assert not Tolerances(3 * apart / 2 * 1.001, 0.01499).resolved(u)
    # met only with twice the standard error inside: 0.4 % + 2 x 0.5 % = 1.4 %
    assert Tolerances(10.0, 0.0141).met_surely(0.0, 0.004, u)
    assert not Tolerances(10.0, 0.0139).met_surely(0.0, 0.004, u)
    assert not Tolerances(10.0, 0.05).met_surely(10.0 - 2 * u.delta_e_sem + 1e-9, 0.0, u)
    one = reading_uncertainty(readings[:1], target)
    assert one.n == 1 and np.isnan(one.delta_e_sem) and not Tolerances().resolved(one)


@pytest.mark.parametrize("args, message", [
    (("--max-readings", "8"), "--max-readings 8: expected a whole number 16 (--readings)..10000"),
    (("--readings", "4", "--max-readings", "20000"), "--max-readings 20000"),
    (("--white", "Q65"), "--white: white 'Q65': allowed are an illuminant name"),
])
def test_bad_max_readings_or_white_is_one_line_and_status_2(lab_db, rig, args, message):
    code, out, err = rig("tune", "--db", lab_db, "--characterization", 1, "--target",
                         "E=25,cct=3200", *args)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_the_white_is_honoured_and_kept_in_the_request(lab_db, rig):
    """ΔE*ab against D50 differs from D65's, as colour-science's Lab says, and resume reads
    the white back from the stored request."""
    code, result, _ = tune_json(rig, lab_db, "E=25,cct=3200", "--white", "D50",
                                "--max-steps", "1")
    assert result["target"]["white"] == "D50"
    step = result["steps"][0]
    E, x, y = TuneRequest("E=25,cct=3200", 1).target_xy()
    measured, target = np.array(list(step["measured"].values())), target_XYZ(E, x, y)
    D50 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D50"]
    expected = np.linalg.norm(colour.XYZ_to_Lab(measured / measured[1], D50)
                              - colour.XYZ_to_Lab(target / target[1], D50))
    assert step["delta_e"] == pytest.approx(expected, rel=1e-9)
    assert abs(step["delta_e"] - np.linalg.norm(Lab_Y100(measured) - Lab_Y100(target))) > 1e-3
