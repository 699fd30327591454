"""``rig tune`` on the virtual lab, whose sum-of-channels model is several percent wrong
once its shared heat sink is warm (``warmup_s``) and whose meter's filters are not the
CMFs: the loop must still meet each target within the tolerances in a few steps."""

import json

import colour
import numpy as np
import pytest

from rig.config.rigs import load_rig
from rig.store.store import Store
from rig.tune import session
from rig.tune.loop import stored_steps
from rig.tune.model import tune_model
from rig.tune.request import TuneRequest
from sim.colour.quality import spectrum_to_sd
from sim.instruments.tuning import model_step
from tests.tune.conftest import random_targets

WARM = 1800.0
"""Virtual seconds at the first levels before the first reading: the heat sink warm."""


def test_fifty_random_targets_are_met_in_five_steps_or_said_unresolvable(lab_db):
    targets = random_targets(lab_db, 50, seed=19)
    requests = [TuneRequest(t, 1, max_steps=5, warmup_s=WARM, settle_s=0.0) for t in targets]
    outcomes = session.start_many(lab_db, requests, load_rig("virtual"))
    first_errors = [o.steps[0].delta_e for o in outcomes]
    assert max(first_errors) > 0.5  # the model alone misses: the loop has work to do
    met_E, unresolved_E = [], []
    for target, outcome in zip(targets, outcomes, strict=True):
        last = outcome.steps[-1]
        E = TuneRequest(target, 1).target_xy()[0]
        if outcome.converged:  # met beyond the meter's noise: error + 2 sem within each
            assert len(outcome.steps) <= 5
            assert last.delta_e + 2 * last.delta_e_sem <= 0.5
            assert abs(last.e_error) + 2 * last.e_error_sem <= 0.01
            met_E.append(E)
        else:  # the meter cannot resolve the tolerance there: said, after 64 readings
            assert "the meter cannot resolve the tolerance" in outcome.reason, (target,
                                                                                 outcome.reason)
            assert last.readings == 64 and last.delta_e_sem > 0.5 / 3
            unresolved_E.append(E)
    # seeded: 43 met; the 7 the meter cannot resolve are the dimmest (13-18.3 lx), each
    # dimmer than every target met (18.9 lx and up)
    assert (len(met_E), len(unresolved_E)) == (43, 7)
    assert max(unresolved_E) < min(met_E)
    with Store(lab_db) as store:
        runs = store.runs()[1:]
        assert [r.run_kind for r in runs] == ["tune"] * 50
        assert all(r.status == "completed" and r.virtual for r in runs)
        tune, meter = stored_steps(store, runs[0].run_id)
    assert len(tune) == len(outcomes[0].steps) == len(meter)


def test_an_unreachable_target_is_refused_before_any_hardware_step(lab_db, rig, tmp_path):
    record = tmp_path / "traffic"
    code, out, err = rig("tune", "--rig", "virtual-serial", "--db", lab_db,
                         "--characterization", 1, "--target", "E=5000,cct=3000",
                         "--record", record)
    assert code == 2 and out == ""
    assert "above the most the luminaire gives" in err and "nearest reachable target is" in err
    assert not record.exists()  # no device was opened: no dimmer (nor meter) traffic
    with Store(lab_db) as store:
        assert len(store.runs()) == 1  # nothing stored
    nearest = err.split("nearest reachable target is ")[1].split()[0]
    code, out, err = rig("tune", "--db", lab_db, "--characterization", 1, "--target", nearest,
                         "--max-steps", 6, "--json")
    assert code == 0, err
    code, _, err = rig("tune", "--db", lab_db, "--characterization", 1, "--target",
                       "E=10,x=0.1,y=0.1")
    assert code == 2 and "outside the luminaire's gamut" in err
    assert "nearest reachable target is E=" in err


def test_the_objective_changes_the_levels_and_ra_rf_are_colour_sciences(lab_db, rig):
    chosen = {}
    for objective in ("ra", "rf", "flux"):
        code, out, err = rig("tune", "--db", lab_db, "--characterization", 1, "--target",
                             "E=25,cct=4000", "--objective", objective, "--json")
        assert code == 0, err
        result = json.loads(out)
        assert result["converged"] and result["target"]["objective"] == objective
        final = result["final"]
        levels = tuple(final["levels"][c] for c in "RGBY")
        spectrum = tune_model(lab_db, TuneRequest("E=25,cct=4000", 1)).spectra([levels])[0]
        sd = spectrum_to_sd(spectrum)
        assert np.isclose(final["ra"], colour.colour_rendering_index(sd), atol=1e-9)
        assert np.isclose(final["rf"], colour.colour_fidelity_index(
            sd, method="ANSI/IES TM-30-18"), atol=1e-9)
        chosen[objective] = (tuple(result["steps"][0]["levels"].values()), final)
    assert len({levels for levels, _ in chosen.values()}) == 3
    model = tune_model(lab_db, TuneRequest("E=25,cct=4000", 1))
    steps = {o: model_step(model.tables, model.spectra, 25, *TuneRequest(
        "E=25,cct=4000", 1).target_xy()[1:], objective=o) for o in ("ra", "rf", "flux")}
    spectra = {o: model.spectra([s.levels])[0] for o, s in steps.items()}
    flux = {o: s.sum() for o, s in spectra.items()}
    assert flux["flux"] <= min(flux.values())  # each objective wins at its own game
    assert steps["ra"].score >= colour.colour_rendering_index(spectrum_to_sd(spectra["flux"]))
    assert steps["rf"].score >= colour.colour_fidelity_index(
        spectrum_to_sd(spectra["flux"]), method="ANSI/IES TM-30-18")


def test_runs_lists_a_tune_run(lab_db, rig):
    assert rig("tune", "--db", lab_db, "--characterization", 1, "--target",
               "E=20,x=0.38,y=0.38")[0] == 0
    code, out, _ = rig("runs", "--db", lab_db)
    assert code == 0 and "run 2: tune E=20,x=0.38,y=0.38 (tune)  completed" in out
    code, out, _ = rig("runs", "--db", lab_db, "--json")
    assert json.loads(out)[1]["kind"] == "tune"
    code, out, err = rig("export", "--db", lab_db, "--run", 2, "--stream", "tune", "--format",
                         "csv", "--out", lab_db.with_name("tune.csv"))
    assert code == 0, err
    steps = lab_db.with_name("tune.csv").read_text().splitlines()
    assert "delta_e" in steps[0] and "measured_X" in steps[0] and len(steps) >= 2
    assert rig("export", "--db", lab_db, "--run", 2, "--format", "csv")[0] == 2  # two streams


def test_report_of_a_tune_run_shows_its_convergence_and_final_pattern(lab_db, rig, tmp_path):
    code, out, _ = rig("tune", "--db", lab_db, "--characterization", 1, "--target",
                       "E=25,cct=3200", "--warmup-s", WARM, "--json")
    tuned = json.loads(out)
    code, out, err = rig("report", "--db", lab_db, "--run", tuned["run"], "--out",
                         tmp_path / "report")
    assert code == 0, err
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert [s["levels"] for s in summary["steps"]] == [s["levels"] for s in tuned["steps"]]
    assert summary["converged"] and summary["final"]["ra"] == pytest.approx(
        tuned["final"]["ra"], abs=1e-3)
    assert len(summary["final"]["spectrum_W_m2_nm"]) == 401
    page = (tmp_path / "report" / "report.html").read_text()
    assert "VIRTUAL LAB" in page and 'id="tune-steps"' in page and "Ra " in page
    assert (tmp_path / "report" / "tune-convergence.png").stat().st_size > 1000


@pytest.mark.parametrize("args,message", [
    (("--target", "E=abc,x=0.3,y=0.3"), "expected E=LX,x=X,y=Y or E=LX,cct=K,duv=D"),
    (("--target", "E=30"), "expected E=LX,x=X,y=Y or E=LX,cct=K,duv=D"),
    (("--target", "E=30,x=0.3,y=0.3,cct=3000"), "expected E=LX,x=X,y=Y"),
    (("--target", "E=-1,x=0.3,y=0.3"), "expected an illuminance > 0"),
    (("--target", "E=30,x=0.9,y=0.5"), "is no chromaticity"),
    (("--target", "E=30,cct=300"), "expected cct 1000..25000 K"),
    (("--target", "E=30,cct=3000", "--max-steps", "0"), "--max-steps 0"),
    (("--target", "E=30,cct=3000", "--tolerance-de", "0"), "--tolerance-de 0.0"),
    (("--target", "E=30,cct=3000", "--characterization", "99"), "no run 99"),
])
def test_bad_input_is_one_line_and_status_2(lab_db, rig, args, message):
    base = ("tune", "--db", lab_db, "--characterization", 1)
    code, out, err = rig(*base, *args)
    assert code == 2 and out == "" and message in err and err.count("\n") == 1, err


def test_bench_tune_reports_steps_first_guess_and_model_step_time(rig):
    code, out, err = rig("bench", "tune", "--targets", 3, "--json")
    assert code == 0, err
    result = json.loads(out)
    # seed 19's first three targets, as the fifty above: the second (15.05 lx) unresolvable
    assert (result["targets"], result["converged"], result["unresolved"]) == (3, 2, 1)
    assert result["unresolved_E_lx"] == [15.05] and result["max_readings"] == 64
    assert result["readings"]["max"] == 64 and 16 <= result["readings"]["median"] < 64
    assert 1 <= result["steps"]["median"] <= result["steps"]["max"] <= 8
    assert result["first_guess_delta_e"]["max"] > 0
    assert set(result["model_step_ms"]) == {"ra", "rf", "flux"}
    assert all(0 < t["median"] <= t["max"] for t in result["model_step_ms"].values())



def test_bench_tune_refuses_no_targets(capsys):
    from rig.cli import main

    with pytest.raises(SystemExit) as stopped:  # argparse: usage, then one error line
        main(["bench", "tune", "--targets", "0"])
    assert stopped.value.code == 2
    assert "--targets: expected a whole number 1..100000, got 0" in capsys.readouterr().err
