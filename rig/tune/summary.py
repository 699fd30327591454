"""What a tune run did, read back from the store: the ``--json`` object of ``rig tune``
(docs/tune.md) and the data of its report."""

from __future__ import annotations

import numpy as np

from rig.store.schema import LEVEL_COLUMNS
from rig.store.store import Store
from rig.tune.loop import stored_steps
from rig.tune.model import tune_model
from rig.tune.request import TuneRequest, request_from_toml
from sim.colour.quality import spectrum_quality, xy_to_CCT_Duv


def _step_json(row: dict) -> dict:
    return {"levels": {c: int(row[col]) for c, col in zip("RGBY", LEVEL_COLUMNS, strict=True)},
            "predicted": {c: row[f"predicted_{c}"] for c in "XYZ"},
            "measured": {c: row[f"measured_{c}"] for c in "XYZ"},
            "delta_e": row["delta_e"], "e_error": row["e_error"], "phase": row["phase"]}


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
        rows, _ = stored_steps(store, run_id)
    E, x, y = request.target_xy()
    steps = [_step_json(r) for r in rows]
    met = bool(steps) and steps[-1]["delta_e"] <= request.tolerance_de and \
        abs(steps[-1]["e_error"]) <= request.tolerance_e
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
                 "delta_e": last["delta_e"], "e_error": last["e_error"],
                 "spectrum_W_m2_nm": [float(v) for v in spectrum]}
    return {"run": run_id, "status": record.status, "virtual": record.virtual,
            "measured_by": record.measured_by,
            "target": {"text": request.target, "E_lx": E, "x": x, "y": y,
                       "objective": request.objective, "tolerance_de": request.tolerance_de,
                       "tolerance_e": request.tolerance_e, "max_steps": request.max_steps,
                       "readings": request.readings,
                       "characterization": request.characterization,
                       "scene": request.scene, "sensor": request.sensor},
            "steps": steps, "converged": met, "reason": record.stop_reason, "final": final}
