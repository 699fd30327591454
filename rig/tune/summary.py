"""What a tune run did, read back from the store: the ``--json`` object of ``rig tune``
(docs/tune.md) and the data of its report."""

from __future__ import annotations

import numpy as np

from rig.store.store import Store
from rig.tune.loop import request_tolerances, stored_step, stored_steps
from rig.tune.model import tune_model
from rig.tune.request import TuneRequest, request_from_toml
from sim.colour.quality import spectrum_quality, xy_to_CCT_Duv
from sim.instruments.tuning import target_XYZ


def _none(value):
    """NaN (a standard error of one reading) as JSON null."""
    return None if isinstance(value, float) and not np.isfinite(value) else value


def _step_json(step) -> dict:
    out = step.as_json()
    out["levels"] = {c: int(v) for c, v in out["levels"].items()}
    out["measured_sem"] = {c: _none(v) for c, v in out["measured_sem"].items()}
    for key in ("delta_e_sem", "e_error_sem", "delta_uv"):
        out[key] = _none(out[key])
    return out


def tune_request(store: Store, run_id: int) -> TuneRequest:
    from rig.errors import InputError

    record = store.run(run_id)
    if record.run_kind != "tune":
        raise InputError(f"{store.path}: run {run_id} is a {record.run_kind} run, not a tune")
    return request_from_toml(record.campaign_toml, f"run {run_id} tune request")


def tune_summary(db, run_id: int, model=None) -> dict:
    """The tune run's target, steps, whether it converged and its final pattern: levels,
    Ra and Rf of its characterised spectrum (colour-science), CCT and Duv of its reading
    (Ohno 2013), and that spectrum (``spectrum_W_m2_nm``, 380-780 nm at 1 nm)."""
    with Store.existing(db, read_only=True) as store:
        request = tune_request(store, run_id)
        record = store.run(run_id)
        rows, meter = stored_steps(store, run_id)
    E, x, y = request.target_xy()
    tolerances, target = request_tolerances(request), target_XYZ(E, x, y)
    stepped = [stored_step(r, meter.get(r["step_index"], []), target, tolerances)
               for r in rows]
    steps = [_step_json(s) for s in stepped]
    # met as the loop calls it: each error plus twice its standard error within tolerance
    met = bool(stepped) and tolerances.met_surely(stepped[-1].delta_e, stepped[-1].e_error,
                                                  stepped[-1].uncertainty)
    final = None
    if steps:
        model = model or tune_model(db, request)
        last = steps[-1]
        levels = tuple(last["levels"].values())
        spectrum = model.spectra([levels])[0]
        measured = np.array(list(last["measured"].values()))
        CCT, Duv = xy_to_CCT_Duv(measured[:2] / measured.sum())
        final = {"levels": last["levels"], **spectrum_quality(spectrum), "cct": float(CCT),
                 "duv": float(Duv), "measured": last["measured"],
                 "measured_sem": last["measured_sem"], "readings": last["readings"],
                 "delta_e": last["delta_e"], "delta_e_sem": last["delta_e_sem"],
                 "e_error": last["e_error"], "e_error_sem": last["e_error_sem"],
                 "delta_uv": last["delta_uv"],
                 "resolved": tolerances.resolved(stepped[-1].uncertainty),
                 "resolvable": {"delta_e": _none(3 * stepped[-1].delta_e_sem),
                                "e_error": _none(3 * stepped[-1].e_error_sem)},
                 "spectrum_W_m2_nm": [float(v) for v in spectrum]}
    return {"run": run_id, "status": record.status, "virtual": record.virtual,
            "measured_by": record.measured_by,
            "target": {"text": request.target, "E_lx": E, "x": x, "y": y,
                       "objective": request.objective, "tolerance_de": request.tolerance_de,
                       "tolerance_e": request.tolerance_e, "max_steps": request.max_steps,
                       "readings": request.readings, "max_readings": request.max_readings,
                       "white": request.white,
                       "characterization": request.characterization,
                       "scene": request.scene, "sensor": request.sensor},
            "steps": steps, "converged": met, "reason": record.stop_reason, "final": final}
